"""The drill unit's physics: spindle (VFD) ramps, feed axis, a cutting model, protections and faults.

Cutting model (twist drill, per material, see docs/endeffector.md):
    feed per revolution  f = v_feed / (n / 60)                     [m/rev]
    engagement           e(z): the cutting lips enter over the point length L = (D/2)/tan(half point angle)
                         and leave over L after the tip passes the far side (z = plate thickness)
    torque               M = Kc · f · D² / 8 · e_lips                 [N·m]  (specific cutting energy Kc)
    thrust               F = Kth · f · D · (0.4 · chisel + 0.6 · e_lips) [N]  (the chisel edge exits first)
    current              I = I_idle + M / k_t, capped by the drive at I_max
When M exceeds the motor's torque at I_max the spindle decelerates; f grows as n falls, so it runs away into
a stall.  Two fault hooks change the cut: a worn drill (``DrillState.blunt``, M × factor, so the current
rises) and a workpiece thicker than planned (``DrillState.no_breakthrough``: the far side is never reached).  A current above the unit's ``current_limit`` for 50 ms is fault 1 (stall/overcurrent); a thrust
above the feed axis' force makes the feed lag (fault 2, following error).  Every fault stops the spindle and
retracts the feed (the unit's own safe reaction); it is cleared by a FAULT_RESET rising edge.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Callable

from cellctl.config.drill import DrillRegisters
from fakes.substeps import MAX_SPAN_S, substeps

__all__ = ["Material", "MATERIALS", "DrillParams", "DrillModel", "ModbusError",
           "CTRL_ENABLE", "CTRL_SPINDLE_RUN", "CTRL_FEED_ADVANCE", "CTRL_FEED_RETRACT", "CTRL_FAULT_RESET"]

CTRL_ENABLE, CTRL_SPINDLE_RUN, CTRL_FEED_ADVANCE, CTRL_FEED_RETRACT, CTRL_FAULT_RESET = 1, 2, 4, 8, 16
ST_READY, ST_AT_SPEED, ST_AT_DEPTH, ST_HOME, ST_MOVING, ST_FAULT, ST_BREAKTHROUGH = 1, 2, 4, 8, 16, 32, 64


@dataclass(frozen=True)
class Material:
    name: str
    kc: float  # specific cutting energy, N/m² (= J/m³)
    kth: float  # thrust coefficient, N/m² (thrust per unit chip section)


MATERIALS = {
    "al2024": Material("al2024", kc=7.0e8, kth=8.4e8),
    "ti6al4v": Material("ti6al4v", kc=1.8e9, kth=2.2e9),
    "cfrp": Material("cfrp", kc=3.0e8, kth=4.5e8),
}


@dataclass(frozen=True)
class DrillParams:
    """Parameters of the simulated unit (defaults: a small spindle drilling 2.5 mm nutplate holes)."""

    drill_diameter: float = 0.0025  # m (#40 drill, nutplate rivet holes)
    point_half_angle_deg: float = 59.0  # 118° point
    max_rpm: int = 12000
    spindle_accel_rpm_s: float = 20000.0  # VFD ramp, up and down
    at_speed_band: float = 0.02  # SPINDLE_AT_SPEED within ±2 %
    spindle_inertia: float = 2.0e-5  # kg·m² at the spindle
    i_idle: float = 0.8  # A, no-load current
    k_t: float = 0.00385  # N·m/A at the spindle
    i_max: float = 15.0  # A, drive current limit
    feed_max_rate: float = 0.010  # m/s
    feed_retract_rate: float = 0.020  # m/s
    feed_travel: float = 0.030  # m
    feed_force_max: float = 400.0  # N: above it the feed lags
    following_error_max: float = 0.0005  # m → fault 2
    stall_filter_s: float = 0.050  # current above the limit for this long → fault 1
    breakthrough_drop: float = 0.35  # thrust below this fraction of its peak during the feed
    breakthrough_min_peak: float = 2.0  # N: a peak worth the name
    noise: float = 0.02  # relative Gaussian noise on thrust and current
    at_depth_tol: float = 0.00001  # m


class ModbusError(Exception):
    """A Modbus exception the slave answers with (code 1..4)."""

    def __init__(self, code: int, why: str):
        super().__init__(why)
        self.code = code


@dataclass
class DrillState:
    control: int = 0
    speed_sp: int = 0
    feed_rate_sp: int = 0  # 0.01 mm/s
    depth_sp: int = 0  # 0.01 mm
    current_limit: int = 1200  # 0.01 A
    comm_timeout: int = 0  # ms
    rpm: float = 0.0
    feed_pos: float = 0.0  # m from home
    feed_cmd: float = 0.0  # where the feed should be (following error)
    current: float = 0.0
    thrust: float = 0.0
    fault: int = 0
    breakthrough: bool = False
    peak_thrust: float = 0.0
    over_limit_since: float | None = None
    heartbeat_t0: float = 0.0
    last_request: float = 0.0
    stalled: bool = False  # hook: a seized spindle
    blunt: float = 1.0  # hook: a worn drill, cutting torque (and so current) x this; 1: sharp
    no_breakthrough: bool = False  # hook: the material goes on past the feed's depth (no far side)
    estop: bool = False
    overtemp: bool = False
    events: list[dict] = field(default_factory=list)


class DrillModel:
    """Registers + physics.  ``step(now)`` advances time; the RTU slave calls ``read_*``/``write``.

    ``depth_of_surface`` is a callable giving the distance (m) from the drill tip at feed home to the
    workpiece's near surface along the drill axis (``math.inf``: no workpiece there); ``on_hole`` is called
    once per feed when the tip first enters the material (ground truth recording).
    """

    def __init__(self, params: DrillParams, material: Material, thickness: float,
                 depth_of_surface: Callable[[], float], on_hole: Callable[[float], None] | None = None,
                 registers: DrillRegisters | None = None, now: float = 0.0, seed: int = 0):
        self.p = params
        self.material = material
        self.thickness = thickness
        self.depth_of_surface = depth_of_surface
        self.on_hole = on_hole
        self.regs = registers or DrillRegisters()
        self.s = DrillState(heartbeat_t0=now, last_request=now)
        self._rng = random.Random(seed)
        self._t = now
        self._prev_control = 0
        self._surface = math.inf
        self._entered = False
        self._hold = {v: k for k, v in self.regs.holding.model_dump().items()}
        self._inp = {v: k for k, v in self.regs.input.model_dump().items()}

    # ---- registers -------------------------------------------------------------------------------
    def touch(self, now: float) -> None:
        """A valid request addressed to this unit arrived (feeds the comm timeout)."""
        self.s.last_request = now

    def _status(self) -> int:
        s, p = self.s, self.p
        st = 0
        if s.fault:
            st |= ST_FAULT
        elif s.control & CTRL_ENABLE:
            st |= ST_READY
        if s.speed_sp > 0 and s.control & CTRL_SPINDLE_RUN and not s.fault and \
                abs(s.rpm - s.speed_sp) <= p.at_speed_band * s.speed_sp:
            st |= ST_AT_SPEED
        depth = s.depth_sp / 1e5
        if s.control & CTRL_FEED_ADVANCE and not s.fault and s.feed_pos >= depth - p.at_depth_tol:
            st |= ST_AT_DEPTH
        if s.feed_pos <= p.at_depth_tol:
            st |= ST_HOME
        if abs(s.feed_cmd - s.feed_pos) > p.at_depth_tol or self._feed_target_active():
            st |= ST_MOVING
        if s.breakthrough:
            st |= ST_BREAKTHROUGH
        return st

    def _feed_target_active(self) -> bool:
        s = self.s
        target = self._feed_target()
        return abs(target - s.feed_pos) > self.p.at_depth_tol

    def input_value(self, name: str, now: float) -> int:
        s = self.s
        if name == "status":
            return self._status()
        if name == "spindle_speed":
            return int(round(max(0.0, s.rpm)))
        if name == "feed_position":
            return max(0, min(65535, int(round(s.feed_pos * 1e5))))
        if name == "spindle_current":
            return max(0, min(65535, int(round(s.current * 100))))
        if name == "thrust":
            return max(0, min(65535, int(round(s.thrust * 10))))
        if name == "fault_code":
            return s.fault
        if name == "heartbeat":  # counts physics time: a hung unit's heartbeat stops
            return int((self._t - s.heartbeat_t0) / 0.01) & 0xFFFF
        raise AssertionError(name)

    def read_input(self, addr: int, count: int, now: float) -> list[int]:
        return [self.input_value(self._name(self._inp, a, "input"), now) for a in range(addr, addr + count)]

    def read_holding(self, addr: int, count: int) -> list[int]:
        out = []
        for a in range(addr, addr + count):
            out.append(getattr(self.s, _HOLD_FIELDS[self._name(self._hold, a, "holding")]))
        return out

    def _name(self, table: dict[int, str], addr: int, kind: str) -> str:
        if addr not in table:
            raise ModbusError(2, f"no {kind} register {addr}")
        return table[addr]

    def write(self, addr: int, values: list[int]) -> None:
        names = [self._name(self._hold, a, "holding") for a in range(addr, addr + len(values))]
        if self.s.fault:
            # during a fault only a FAULT_RESET (control register, alone) is accepted
            if names != ["control"] or values[0] & ~(CTRL_FAULT_RESET | CTRL_ENABLE):
                raise ModbusError(4, f"unit in fault {self.s.fault}: only FAULT_RESET is accepted")
        for name, v in zip(names, values):
            if name == "spindle_speed_sp" and v > self.p.max_rpm:
                raise ModbusError(3, f"spindle_speed_sp {v} > {self.p.max_rpm} rpm")
            if name == "feed_rate_sp" and v > self.p.feed_max_rate * 1e5:
                raise ModbusError(3, f"feed_rate_sp {v} above the axis' maximum")
            if name == "depth_sp" and v > self.p.feed_travel * 1e5:
                raise ModbusError(3, f"depth_sp {v} beyond the feed travel")
        for name, v in zip(names, values):
            if name == "control":
                self._set_control(v)
            else:
                setattr(self.s, _HOLD_FIELDS[name], v)

    def _set_control(self, v: int) -> None:
        s = self.s
        rising = v & ~self._prev_control
        self._prev_control = v
        if rising & CTRL_FAULT_RESET and s.fault:
            if s.estop or s.overtemp:
                self._event("reset_refused", cause="estop" if s.estop else "overtemp")
            else:
                self._event("fault_reset", code=s.fault)
                s.fault = 0
                s.stalled = False
        if s.fault:
            s.control = v & CTRL_ENABLE
            return
        if rising & CTRL_FEED_ADVANCE:
            s.breakthrough = False
            s.peak_thrust = 0.0
            self._entered = False
            self._surface = self.depth_of_surface()
        s.control = v

    # ---- physics ----------------------------------------------------------------------------------
    def _feed_target(self) -> float:
        s = self.s
        if s.fault or not s.control & CTRL_ENABLE:
            return 0.0
        if s.control & CTRL_FEED_RETRACT:
            return 0.0
        if s.control & CTRL_FEED_ADVANCE:
            return s.depth_sp / 1e5
        return s.feed_pos if s.feed_pos > 0 else 0.0

    def _event(self, kind: str, **kw: object) -> None:
        self.s.events.append({"t": self._t, "event": kind, **kw})

    def set_fault(self, code: int, why: str) -> None:
        if not self.s.fault:
            self.s.fault = code
            self._event("fault", code=code, why=why, rpm=self.s.rpm, feed_pos=self.s.feed_pos)

    def step(self, now: float) -> None:
        """Advance to ``now`` in substeps of at most 2 ms (a starved process keeps wall-clock time; at most
        0.2 s are simulated at once, e.g. after a freeze)."""
        self._t = max(self._t, now - MAX_SPAN_S)
        for t in substeps(self._t, now):
            self._substep(t)

    def _substep(self, now: float) -> None:
        s, p = self.s, self.p
        dt = now - self._t
        if dt <= 0:
            return
        self._t = now
        if s.comm_timeout and now - s.last_request > s.comm_timeout / 1000.0:
            self.set_fault(4, f"no request for {s.comm_timeout} ms")
        if s.estop:
            self.set_fault(5, "emergency stop input")
        if s.overtemp:
            self.set_fault(3, "over-temperature")
        # feed axis
        target = self._feed_target()
        rate = p.feed_retract_rate if target < s.feed_pos else min(s.feed_rate_sp / 1e5, p.feed_max_rate)
        step = rate * dt
        if target > s.feed_cmd:
            s.feed_cmd = min(target, s.feed_cmd + step)
        else:
            s.feed_cmd = max(target, s.feed_cmd - p.feed_retract_rate * dt)
        # cutting state at the current tip depth
        z = s.feed_pos - self._surface if math.isfinite(self._surface) else -1.0
        e_lips, chisel = self._engagement(z)
        n = max(s.rpm, 0.0)
        v_feed = max(0.0, (s.feed_cmd - s.feed_pos) / dt) if s.feed_cmd > s.feed_pos else 0.0
        v_feed = min(v_feed, rate)
        if e_lips > 0 or chisel > 0:
            if not self._entered and s.control & CTRL_FEED_ADVANCE:
                self._entered = True
                if self.on_hole is not None:
                    self.on_hole(now)
            f = v_feed / (n / 60.0) if n > 1.0 else (1e-3 if v_feed > 0 else 0.0)
            f = min(f, 1e-3)
            D = p.drill_diameter
            torque = self.material.kc * f * D * D / 8.0 * e_lips * s.blunt
            thrust = self.material.kth * f * D * (0.4 * chisel + 0.6 * e_lips)
        else:
            torque = thrust = 0.0
        # the feed moves unless the thrust exceeds what the axis can push
        if thrust > p.feed_force_max:
            thrust = p.feed_force_max
        else:
            s.feed_pos = s.feed_cmd
        if s.feed_cmd - s.feed_pos > p.following_error_max:
            self.set_fault(2, f"feed lags by {1e3 * (s.feed_cmd - s.feed_pos):.2f} mm")
        if s.feed_cmd < s.feed_pos:  # retraction is never blocked
            s.feed_pos = s.feed_cmd
        # spindle: VFD ramp towards the set-point, slowed by a load above the motor's torque
        run = s.control & CTRL_SPINDLE_RUN and s.control & CTRL_ENABLE and not s.fault
        sp = float(s.speed_sp) if run else 0.0
        m_avail = p.k_t * (p.i_max - p.i_idle)
        if s.stalled:
            torque = max(torque, 2.0 * m_avail)
        ramp = p.spindle_accel_rpm_s * dt
        if torque > m_avail and n > 0:
            decel = (torque - m_avail) / p.spindle_inertia * 60.0 / (2 * math.pi) * dt
            s.rpm = max(0.0, n - decel)
            current = p.i_max
        else:
            s.rpm = min(sp, n + ramp) if sp > n else max(sp, n - ramp)
            current = (p.i_idle + torque / p.k_t) if s.rpm > 0 or sp > 0 else 0.0
            current = min(current, p.i_max)
        if s.stalled and run:
            current = p.i_max
        noise = 1.0 + p.noise * self._rng.gauss(0.0, 1.0)
        s.current = max(0.0, current * (noise if current > 0 else 1.0))
        s.thrust = max(0.0, thrust * (1.0 + p.noise * self._rng.gauss(0.0, 1.0))) if thrust > 0 else 0.0
        # protections
        if s.current * 100 > s.current_limit and run:
            if s.over_limit_since is None:
                s.over_limit_since = now
                self._event("over_current_limit", current=s.current, rpm=s.rpm)
            elif now - s.over_limit_since >= p.stall_filter_s:
                self.set_fault(1, f"spindle current {s.current:.1f} A above {s.current_limit / 100:.2f} A "
                                  f"for {1e3 * p.stall_filter_s:.0f} ms")
        else:
            s.over_limit_since = None
        # breakthrough: the thrust dropped during the feed
        if s.control & CTRL_FEED_ADVANCE and not s.fault:
            s.peak_thrust = max(s.peak_thrust, s.thrust)
            if not s.breakthrough and v_feed > 0 and s.peak_thrust > p.breakthrough_min_peak and \
                    s.thrust < p.breakthrough_drop * s.peak_thrust and z > self.thickness * 0.5:
                s.breakthrough = True
                self._event("breakthrough", feed_pos=s.feed_pos, tip_depth=z)

    def blunt_window(self, rpm: float | None = None, feed_m_s: float | None = None) -> dict[str, float] | None:
        """The ``blunt`` factors between which the full cut's current exceeds ``current_limit`` (fault 1 after
        50 ms) while the torque stays within the motor (the spindle keeps its speed, no stall), at ``rpm`` and
        ``feed_m_s`` (default: the set-points now; None if either is 0):

            trip  = (I_limit − I_idle) · k_t / M₁,   seize = (I_max − I_idle) · k_t / M₁,
            M₁ = Kc · f · D² / 8 with f = v_feed / (n / 60)   (the torque of the sharp drill, lips engaged).

        The current carries 2 % noise and must stay above the limit for 50 ms: pick ≥ 1.1 × trip."""
        s, p = self.s, self.p
        n = float(rpm if rpm is not None else s.speed_sp)
        v = float(feed_m_s if feed_m_s is not None else s.feed_rate_sp / 1e5)
        if n <= 0 or v <= 0:
            return None
        f = min(v / (n / 60.0), 1e-3)
        m1 = self.material.kc * f * p.drill_diameter ** 2 / 8.0
        return {"trip_factor": (s.current_limit / 100.0 - p.i_idle) * p.k_t / m1,
                "seize_factor": (p.i_max - p.i_idle) * p.k_t / m1, "rpm": n, "feed_m_s": v,
                "sharp_current_a": p.i_idle + m1 / p.k_t}

    def _engagement(self, z: float) -> tuple[float, float]:
        """(lip engagement 0..1, chisel engagement 0 or 1) with the tip ``z`` past the near surface."""
        if z <= 0:
            return 0.0, 0.0
        L = (self.p.drill_diameter / 2) / math.tan(math.radians(self.p.point_half_angle_deg))
        t = math.inf if self.s.no_breakthrough else self.thickness
        entry = min(1.0, z / L)
        exit_ = 1.0 - min(1.0, max(0.0, (z - t) / L))
        return min(entry, exit_), 1.0 if z <= t else 0.0


_HOLD_FIELDS = {"control": "control", "spindle_speed_sp": "speed_sp", "feed_rate_sp": "feed_rate_sp",
                "depth_sp": "depth_sp", "current_limit": "current_limit", "comm_timeout": "comm_timeout"}
