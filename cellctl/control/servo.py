"""Jerk-limited joint servo streaming: an online ruckig trajectory, re-targetable while it runs.

:class:`JointServo` is stepped once per controller cycle (8 ms CB3, 2 ms e-Series) and yields the next
joint setpoint for ``servoJ``.  It has two modes:

* position target (PBVS approach, paper sec. 6.1): a time-optimal jerk-limited trajectory to ``q``; a new
  target while moving continues from the current position, velocity and acceleration, so the change is
  smooth (no jump in acceleration) and time-optimal;
* velocity target (IBVS alignment, paper sec. 6.2, and jogging): ruckig's velocity interface reaches the
  commanded joint velocities with bounded acceleration and jerk.

ruckig's community edition ignores position limits, so they are checked here: a position target outside
the limits is refused, in velocity mode every joint's velocity target is cut to zero when its jerk-limited
braking (ruckig, from the current state) would end beyond a limit, and every emitted setpoint is verified (:class:`JointLimitError`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, Synchronization, Trajectory

from cellctl.config.robot import JointLimits

__all__ = ["ServoLimits", "ServoSample", "JointServo", "JointLimitError"]

Array = NDArray[np.float64]


class JointLimitError(ValueError):
    """A target or a setpoint outside the joint position limits."""


@dataclass(frozen=True)
class ServoLimits:
    """Position, velocity, acceleration and jerk limits per joint (SI), with a safety margin on positions."""

    position_min: Array
    position_max: Array
    velocity: Array
    acceleration: Array
    jerk: Array
    margin: float = 0.01  # rad kept free inside each position limit

    @classmethod
    def from_profile(cls, limits: JointLimits, scale: float = 1.0, margin: float = 0.01) -> "ServoLimits":
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"servo limit scale must be in (0, 1], got {scale}")
        return cls(np.array(limits.position_min), np.array(limits.position_max),
                   np.array(limits.velocity) * scale, np.array(limits.acceleration) * scale,
                   np.array(limits.jerk) * scale, margin)

    def check(self, q: ArrayLike, what: str = "target") -> Array:
        qv = np.asarray(q, dtype=float).reshape(-1)
        if qv.shape != (6,):
            raise JointLimitError(f"{what}: expected 6 joint values, got {qv.shape[0]}")
        if not np.all(np.isfinite(qv)):
            raise JointLimitError(f"{what}: joint values must be finite, got {qv.tolist()}")
        lo, hi = self.position_min + self.margin, self.position_max - self.margin
        bad = np.flatnonzero((qv < lo) | (qv > hi))
        if bad.size:
            j = int(bad[0])
            raise JointLimitError(f"{what}: joint {j} = {qv[j]:.4f} rad is outside its limits "
                                  f"[{lo[j]:.4f}, {hi[j]:.4f}] (margin {self.margin} rad)")
        return qv


@dataclass(frozen=True)
class ServoSample:
    q: Array
    qd: Array
    qdd: Array
    finished: bool  # the position target is reached (always False in velocity mode)


class JointServo:
    """An online jerk-limited trajectory generator for six joints, stepped at the controller's rate."""

    def __init__(self, limits: ServoLimits, dt: float):
        if dt <= 0:
            raise ValueError(f"servo period must be > 0, got {dt}")
        self.limits = limits
        self.dt = dt
        self.otg = Ruckig(6, dt)
        self.inp = InputParameter(6)
        self.out = OutputParameter(6)
        self.mode: str = "idle"
        self._scale = 1.0
        self._q = np.zeros(6)
        self._qd = np.zeros(6)
        self._qdd = np.zeros(6)
        self._velocity_target = np.zeros(6)
        self._apply_limits(1.0, None)
        self._brake_otg = Ruckig(6)
        self._brake_traj = Trajectory(6)
        self._brake_inp = InputParameter(6)
        self._brake_inp.control_interface = ControlInterface.Velocity
        self._brake_inp.synchronization = Synchronization.No  # each joint brakes as fast as it can
        self._brake_inp.target_velocity = [0.0] * 6
        self._brake_inp.target_acceleration = [0.0] * 6

    # -- setup ------------------------------------------------------------------------------------------------
    def reset(self, q: ArrayLike, qd: ArrayLike | None = None, qdd: ArrayLike | None = None) -> None:
        """Start from the arm's current state (at rest unless velocities are given)."""
        self._q = np.asarray(q, dtype=float).copy()
        self._qd = np.zeros(6) if qd is None else np.asarray(qd, dtype=float).copy()
        self._qdd = np.zeros(6) if qdd is None else np.asarray(qdd, dtype=float).copy()
        self.inp.current_position = self._q.tolist()
        self.inp.current_velocity = self._qd.tolist()
        self.inp.current_acceleration = self._qdd.tolist()
        self.mode = "idle"

    def _apply_limits(self, scale: float, deceleration: float | None) -> None:
        lim = self.limits
        self.inp.max_velocity = (lim.velocity * scale).tolist()
        acc = lim.acceleration * scale if deceleration is None else np.minimum(lim.acceleration, deceleration)
        self.inp.max_acceleration = acc.tolist()
        self.inp.max_jerk = (lim.jerk * max(scale, 0.05) if deceleration is None else lim.jerk).tolist()

    @property
    def position(self) -> Array:
        return self._q.copy()

    @property
    def velocity(self) -> Array:
        return self._qd.copy()

    # -- targets ----------------------------------------------------------------------------------------------
    def set_position_target(self, q: ArrayLike, velocity_scale: float = 1.0) -> None:
        """Go to ``q`` (re-targets smoothly when called while moving)."""
        if not 0.0 < velocity_scale <= 1.0:
            raise ValueError(f"velocity_scale must be in (0, 1], got {velocity_scale}")
        target = self.limits.check(q, "servo target")
        self.inp.control_interface = ControlInterface.Position
        self.inp.target_position = target.tolist()
        self.inp.target_velocity = [0.0] * 6
        self.inp.target_acceleration = [0.0] * 6
        self._scale = velocity_scale
        self._apply_limits(velocity_scale, None)
        self.mode = "position"

    def set_velocity_target(self, qd: ArrayLike) -> None:
        """Track joint velocities ``qd`` (clipped to the velocity limits)."""
        v = np.asarray(qd, dtype=float).reshape(-1)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise ValueError(f"velocity target must be 6 finite values, got {np.asarray(qd).tolist()}")
        self._velocity_target = np.clip(v, -self.limits.velocity, self.limits.velocity)
        self.inp.control_interface = ControlInterface.Velocity
        self._apply_limits(1.0, None)
        self.mode = "velocity"

    def stop(self, deceleration: float | None = None) -> None:
        """Decelerate every joint to rest (at most ``deceleration`` rad/s²)."""
        self._velocity_target = np.zeros(6)
        self.inp.control_interface = ControlInterface.Velocity
        self._apply_limits(1.0, deceleration)
        self.mode = "stopping"

    # -- the cycle -------------------------------------------------------------------------------------------
    def _guard_velocity(self) -> Array:
        """Velocity targets cut to zero for joints whose jerk-limited braking (computed by ruckig from the
        current state, one period late) would end beyond a position limit."""
        v = self._velocity_target.copy()
        b = self._brake_inp
        b.current_position = (self._q + self._qd * self.dt).tolist()
        b.current_velocity = self._qd.tolist()
        b.current_acceleration = self._qdd.tolist()
        b.max_velocity = self.inp.max_velocity
        b.max_acceleration = self.inp.max_acceleration
        b.max_jerk = self.inp.max_jerk
        self._brake_otg.calculate(b, self._brake_traj)
        stop = np.array(self._brake_traj.at_time(self._brake_traj.duration)[0])
        lo = self.limits.position_min + self.limits.margin
        hi = self.limits.position_max - self.limits.margin
        slack = np.abs(self._qd) * self.dt + 1e-4  # the target acts one period later than predicted
        over = ((v > 0) | (self._qd > 0)) & (stop >= hi - slack) | ((v < 0) | (self._qd < 0)) & (stop <= lo + slack)
        v[over] = 0.0
        return v

    def step(self) -> ServoSample:
        """The next setpoint (one controller period ahead)."""
        if self.mode == "idle":
            return ServoSample(self._q.copy(), np.zeros(6), np.zeros(6), True)
        if self.mode in ("velocity", "stopping"):
            self.inp.target_velocity = self._guard_velocity().tolist()
            self.inp.target_acceleration = [0.0] * 6
        result = self.otg.update(self.inp, self.out)
        if result not in (Result.Working, Result.Finished):
            raise RuntimeError(f"ruckig failed with {result} (mode {self.mode})")
        q = np.array(self.out.new_position)
        self.limits.check(q, "servo setpoint")
        self._q = q
        self._qd = np.array(self.out.new_velocity)
        self._qdd = np.array(self.out.new_acceleration)
        self.out.pass_to_input(self.inp)
        finished = result == Result.Finished and self.mode == "position"
        if self.mode == "stopping" and result == Result.Finished:
            finished = True
        return ServoSample(q, self._qd.copy(), self._qdd.copy(), finished)
