"""The kinds of step a job is made of: each one small class with one lifecycle (after py_trees'
behaviours): ``setup()`` (check preconditions, read the journal), ``run()`` (the work; cancellable),
``safe_exit(interrupted)`` (make its devices safe whatever the reason the step is left for), plus what the
step knows about itself: ``state`` (the chart state that runs it), ``safe_point`` (may a pause interrupt
it: the interrupted step is redone on resume) and ``measured`` (what it measured, journalled with its
outcome).

Steps are registered by kind in a :class:`StepKinds` registry; the controller creates one per step of
the plan when its state is entered, and never dispatches on names.  Steps use the devices only through
their interfaces (:class:`StepContext`).
"""

from __future__ import annotations

import asyncio
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Iterable

import numpy as np

from cellctl.drivers.arm import Arm, ArmState, ProtectiveStop

__all__ = ["StepContext", "StepBehaviour", "StepTimeout", "StepKinds", "MoveStep", "DwellStep", "HomeStep", "MOTION_STEPS"]


@dataclass
class StepContext:
    """What a step may use: the devices (through their interfaces), the settings, the running job."""

    arm: Arm
    tools: dict[str, Any]
    settings: Any  # ControllerSettings
    log: Any
    job: Any = None  # the running job (cellctl.fsm.job.RunningJob), None for homing
    kinematics: Callable[[], Any] | None = None
    extras: dict[str, Any] = field(default_factory=dict)  # cell config parts (process, hand-eye, camera)

    @property
    def drill(self) -> Any:
        return self.tools.get("drill")

    @property
    def mandrel(self) -> Any:
        return self.tools.get("mandrel")

    async def stop_arm(self, why: str) -> None:
        """Decelerate the arm to a stop (bounded); a controller that stopped it itself is fine."""
        try:
            async with asyncio.timeout(self.settings.safe_stop_s):  # not wait_for (gh-86296)
                await self.arm.stop()
        except ProtectiveStop:
            pass
        except Exception as exc:  # noqa: BLE001 — a failing stop is logged; the caller goes on making safe
            self.log.error("arm stop failed", why=why, error=repr(exc))

    async def fresh_state(self, since: float, timeout: float = 1.0) -> ArmState | None:
        """The first arm state received after ``since`` (so a measured arrival error is not stale)."""
        deadline = time.monotonic() + timeout
        while True:
            st = self.arm.state
            if st is None or st.host_time >= since or time.monotonic() > deadline:
                return st
            await asyncio.sleep(0.002)


class StepTimeout(RuntimeError):
    """A step ran past its time limit (``process.timeouts``); the message names the key."""


class StepBehaviour(ABC):
    """One step's lifecycle; subclasses set ``kind``, ``state``, ``safe_point`` and implement ``run``."""

    kind: ClassVar[str]
    state: ClassVar[str]
    safe_point: ClassVar[bool] = True  # a pause may interrupt it (it is redone on resume)
    moves_arm: ClassVar[bool] = False
    #: the key of ``process.timeouts`` that bounds this kind of step (setup + run); None: unbounded here
    timeout_key: ClassVar[str | None] = None

    def __init__(self, step: Any, ctx: StepContext):
        self.step = step
        self.ctx = ctx
        self.measured: dict[str, Any] = {}
        self.started = time.monotonic()

    async def setup(self) -> None:
        """Preconditions (raise to fail the step before it acts)."""

    @abstractmethod
    async def run(self) -> None:
        """The work; records what it measured in ``self.measured``."""

    async def safe_exit(self, interrupted: bool) -> None:
        """Leave the devices safe; ``interrupted``: the step did not finish (pause, abort, fault, crash)."""
        if interrupted and self.moves_arm:
            await self.ctx.stop_arm(f"leaving {self.state}")

    def time_limit_s(self) -> float | None:
        """How long the step may take: ``process.timeouts.<timeout_key>`` of the cell (None: unbounded)."""
        process = self.ctx.extras.get("process")
        if self.timeout_key is None or process is None:
            return None
        return float(getattr(process.timeouts, self.timeout_key))

    async def execute(self) -> dict[str, Any]:
        """``setup`` then ``run``, within the step's time limit (:class:`StepTimeout` past it; the
        controller then runs the safe exit as for any failed step)."""
        t0 = time.monotonic()
        limit = self.time_limit_s()
        budget = asyncio.timeout(limit)
        try:
            async with budget:
                await self.setup()
                await self.run()
        except TimeoutError:
            if not budget.expired():
                raise  # the step's own timeout, with its own message
            raise StepTimeout(f"{self.kind} did not finish within {limit:g} s (process.timeouts."
                              f"{self.timeout_key})") from None
        self.measured.setdefault("duration_s", round(time.monotonic() - t0, 3))
        return self.measured


class StepKinds:
    """The step classes by kind (the plan's word) and by chart state."""

    def __init__(self, classes: Iterable[type[StepBehaviour]]):
        self.by_kind: dict[str, type[StepBehaviour]] = {}
        self.by_state: dict[str, type[StepBehaviour]] = {}
        for cls in classes:
            self.register(cls)

    def register(self, cls: type[StepBehaviour]) -> None:
        if cls.kind in self.by_kind or cls.state in self.by_state:
            raise ValueError(f"step kind {cls.kind!r} / state {cls.state!r} registered twice")
        self.by_kind[cls.kind] = cls
        self.by_state[cls.state] = cls

    def state_of(self, kind: str) -> str:
        try:
            return self.by_kind[kind].state
        except KeyError:
            raise ValueError(f"no step class for kind {kind!r} (known: {', '.join(sorted(self.by_kind))})") from None

    def create(self, step: Any, ctx: StepContext) -> StepBehaviour:
        return self.by_kind[step.kind](step, ctx)

    def merged(self, other: "StepKinds") -> "StepKinds":
        return StepKinds([*self.by_kind.values(), *other.by_kind.values()])


class MoveStep(StepBehaviour):
    """One waypoint through the servo stream (ruckig, jerk-limited); measures the arrival error."""

    kind = "move"
    state = "moving"
    moves_arm = True

    async def run(self) -> None:
        t0 = time.monotonic()
        target = np.asarray(self.step.q, dtype=float)
        scale = self.ctx.job.velocity_scale if self.ctx.job is not None else 0.5
        await self.ctx.arm.servo_to(target, velocity_scale=scale)
        st = await self.ctx.fresh_state(time.monotonic())
        self.measured = {"duration_s": round(time.monotonic() - t0, 4),
                         "joint_error_rad": None if st is None else float(np.max(np.abs(st.q - target))),
                         "q": None if st is None else [round(float(v), 6) for v in st.q]}


class DwellStep(StepBehaviour):
    """Hold still for a while (the arm is already holding; leaving cancels the timer)."""

    kind = "dwell"
    state = "dwelling"

    async def run(self) -> None:
        t0 = time.monotonic()
        await asyncio.sleep(self.step.seconds)
        self.measured = {"dwell_s": round(time.monotonic() - t0, 4)}


class HomeStep(StepBehaviour):
    """``move_joints`` to ``robot.home_q``; measures the arrival error (the operator's ``home``)."""

    kind = "home"
    state = "homing"
    moves_arm = True

    async def run(self) -> None:
        t0 = time.monotonic()
        s = self.ctx.settings
        target = np.asarray(s.home_q, dtype=float)
        await self.ctx.arm.move_joints(target, s.home_speed, s.home_acceleration)
        st = await self.ctx.fresh_state(time.monotonic())
        self.measured = {"duration_s": round(time.monotonic() - t0, 4),
                         "joint_error_rad": None if st is None else float(np.max(np.abs(st.q - target)))}


MOTION_STEPS = StepKinds([MoveStep, DwellStep, HomeStep])
