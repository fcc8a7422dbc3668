"""The cell controller: binds the statechart to the devices, the journal and the watchers.

It is the chart's model: python-statemachine calls its per-state callbacks (``on_enter_<state>``,
``on_exit_<state>``; each exit is that state's safe exit, :data:`cellctl.fsm.chart.SAFE_EXITS`) and its
guards.  Each step of a job is an object of its kind's step class (:mod:`cellctl.fsm.steps`), created
when its state is entered, run in a task, and made safe by its own ``safe_exit`` when the state is left
for any reason.  Device faults reach the chart as typed events from the supervisor
(:class:`cellctl.fsm.supervisor.DeviceFaulted`).  Devices are used only through their interfaces.

The journal is supervised as device ``journal``: a write it cannot commit
(:class:`cellctl.journal.JournalUnwritable`, its record kept in the journal's backlog) faults the cell
like a device fault — the running step left through its safe exit, the job failed, the tool unwound —
and the controller's own writes (transitions, faults, outcomes) never raise out of a callback.  A step
whose start cannot be journalled is not run.  ``start`` is refused while the journal cannot write,
``reset`` until its backlog is written (probed at each supervision period).
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Any, Callable

from cellctl.drivers.arm import Arm, ProtectiveStop
from cellctl.drivers.base import DeviceError
from cellctl.fsm.chart import HOLE_STATES, CellChart
from cellctl.fsm.events import EventBus
from cellctl.fsm.job import JobError, JobPlan, RunningJob, load_job, parse_job
from cellctl.fsm.steps import MOTION_STEPS, HomeStep, StepBehaviour, StepContext, StepKinds
from cellctl.fsm.supervisor import DeviceFaulted, DeviceSupervisor, describe_failure, safety_stop_reason
from cellctl.journal import Journal, JournalUnwritable
from cellctl.foundation.logging import bind_context, get_logger, unbind_context

__all__ = ["CellController", "ControllerSettings", "Refused", "InvalidParams", "arm_stop_reason"]

#: RTDE safety decoding lives in the supervisor; this name is kept for the controller's callers
arm_stop_reason = safety_stop_reason


class Refused(Exception):
    """A command the cell cannot accept now; says the state, what is allowed in it, and why."""

    def __init__(self, method: str, state: str, allowed: list[str], reason: str):
        self.method, self.state, self.allowed, self.reason = method, state, allowed, reason
        super().__init__(f"{method} refused in state {state}: {reason} (allowed now: {', '.join(allowed) or 'none'})")


class InvalidParams(Exception):
    """Bad command parameters: ``field`` names which one, the message says why."""

    def __init__(self, field: str, message: str, issues: list[str] | None = None):
        self.field, self.issues = field, issues or []
        super().__init__(message)


@dataclass(frozen=True)
class ControllerSettings:
    home_q: tuple[float, ...]
    connect_timeout_s: float = 5.0
    first_state_timeout_s: float = 2.0
    safe_stop_s: float = 5.0
    stale_after_s: float = 1.0  # backstop: no arm state for this long while connected is a fault
    supervision_period_s: float = 0.05
    home_speed: float = 0.5  # rad/s
    home_acceleration: float = 1.0
    tool_connect_timeout_s: float = 5.0  # the drill and mandrel units (their drivers bound it too)


def _event_name(event: Any) -> str | None:
    if event is None:
        return None
    return str(getattr(event, "id", event)) or None


#: which device a step's exception came from, when the supervisor sees no fault on any (by driver module)
_DEVICE_OF_MODULE = {"cellctl.drivers.arm": "arm", "cellctl.drivers.ur_arm": "arm", "cellctl.drivers.drill": "drill",
                     "cellctl.drivers.mandrel": "mandrel", "cellctl.drivers.interlock": "interlock",
                     "cellctl.journal": "journal"}


class CellController:
    """The cell: devices + statechart + journal + notifications."""

    def __init__(self, arm: Arm, journal: Journal, settings: ControllerSettings, *, profile: Any = None,
                 kinematics_factory: Callable[[], Any] | None = None, bus: EventBus | None = None,
                 on_state: Callable[[str, str | None], None] | None = None,
                 unsupported_devices: list[str] | None = None, tools: dict[str, Any] | None = None,
                 step_kinds: StepKinds | None = None, job_planners: dict[str, Any] | None = None,
                 extras: dict[str, Any] | None = None, interlock: Any = None):
        tools = dict(tools or {})
        timeouts = {"arm": settings.connect_timeout_s, **{n: settings.tool_connect_timeout_s for n in tools}}
        self.supervisor = DeviceSupervisor({"arm": arm, **tools}, timeouts, settings.first_state_timeout_s,
                                           settings.stale_after_s, journal=journal)
        self.journal = journal
        self.settings = settings
        self.profile = profile
        self.kinds = step_kinds or MOTION_STEPS
        self.job_planners: dict[str, Any] = dict(job_planners or {})
        self.extras = dict(extras or {})
        self.interlock = interlock
        self._kinematics_factory = kinematics_factory
        self._kinematics: Any = None
        self.bus = bus or EventBus()
        self._on_state = on_state
        self.unsupported_devices = list(unsupported_devices or [])
        self.log = get_logger("cellctl.fsm")
        self.chart: CellChart | None = None
        self.chart_configuration: Any = None  # python-statemachine keeps the chart's configuration here
        self.started_at = time.monotonic()
        self.reason: str | None = None  # why the cell is paused / in fault / idle after an interruption
        self.fault_device: str | None = None
        # the job
        self.running: RunningJob | None = None
        self.job_outcome: tuple[str, str | None] | None = None
        self._hold = False
        self._stop = False
        self.last_job: dict[str, Any] | None = None
        self.recovered: list[dict[str, Any]] = []
        # tasks
        self._tasks: set[asyncio.Task[Any]] = set()
        self._behaviour: StepBehaviour | None = None
        self._step_task: asyncio.Task[Any] | None = None
        self._step_row: int | None = None
        self._step_token = 0
        self._connect_task: asyncio.Task[Any] | None = None
        self._stopping_task: asyncio.Task[Any] | None = None
        self._state_watch: asyncio.Task[Any] | None = None
        self._supervisor_task: asyncio.Task[Any] | None = None
        self._arm_stop: str | None = None
        self._arm_ready = False
        self._closing = False
        self._ended_job_id: int | None = None
        self._started_job_id: int | None = None
        self._last_leaf: str | None = None  # the atomic state before the current one
        self._fault_in_idle = False  # the current fault was raised in idle (no job, nothing moving)
        self._clear_since: float | None = None
        self.auto_resets = 0
        self._journal_outage = False  # a journal write failed since the last reset
        self._journal_fault_sent = False  # its fault was raised (once until the cell leaves fault)

    # == devices ========================================================================================

    @property
    def arm(self) -> Any:
        return self.supervisor.arm

    @property
    def tools(self) -> dict[str, Any]:
        return self.supervisor.tools()

    @property
    def plan(self) -> JobPlan | None:
        return None if self.running is None else self.running.plan

    @property
    def job_id(self) -> int | None:
        return None if self.running is None else self.running.job_id

    @property
    def cursor(self) -> int:
        return 0 if self.running is None else self.running.cursor

    def _context(self) -> StepContext:
        return StepContext(arm=self.arm, tools=self.tools, settings=self.settings, log=self.log, job=self.running,
                           kinematics=self._get_kinematics if self._kinematics_factory else None,
                           extras={**self.extras, "journal": self.journal, "interlock": self.interlock,
                                   "bus": self.bus})

    # == life cycle =====================================================================================

    async def start(self) -> None:
        """Recover the journal, build the chart (enters ``starting``: devices connect in the background)."""
        for rec in self.journal.recover():
            info = {"job_id": rec.job_id, "name": rec.name, "last_finished_step": rec.last_finished_step,
                    "interrupted_step": rec.interrupted_step}
            self.recovered.append(info)
            self.log.warning("job interrupted by a restart", **info)
        jobs = self.journal.jobs(limit=1)
        self.last_job = jobs[0] if jobs else None
        self.chart = CellChart(self)
        await self.chart.activate_initial_state()
        self._announce(self.chart.leaf, None)
        self._supervisor_task = self._spawn(self._supervise(), "supervisor")

    async def close(self, timeout: float = 5.0) -> None:
        """Safe stop of whatever runs (abort a job, stop a homing), then disconnect the devices."""
        self._closing = True
        chart = self.chart
        if chart is not None:
            leaf = chart.leaf
            try:
                if "abort" in chart.accepts():
                    async with asyncio.timeout(timeout):  # not wait_for (gh-86296)
                        await chart.send("abort", reason="daemon shutting down")
                deadline = time.monotonic() + timeout
                while chart.leaf == "stopping" and time.monotonic() < deadline:
                    await asyncio.sleep(0.01)
            except (asyncio.TimeoutError, Exception) as exc:  # noqa: BLE001 — shutdown must go on
                self.log.error("safe stop at shutdown did not finish", state=leaf, error=repr(exc))
                await self._context().stop_arm("shutdown")
        for task in list(self._tasks):
            task.cancel()
        if self._tasks:
            await asyncio.wait(list(self._tasks), timeout=timeout)
        for name, why in (await self.supervisor.close_all(timeout)).items():
            self.log.warning("device close failed", device=name, error=why)

    def _spawn(self, coro: Any, name: str, done: Callable[[asyncio.Task[Any]], None] | None = None) -> asyncio.Task[Any]:
        task = asyncio.get_running_loop().create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        if done is not None:
            task.add_done_callback(done)
        task.add_done_callback(self._log_task_crash)
        return task

    def _log_task_crash(self, task: asyncio.Task[Any]) -> None:
        if not task.cancelled() and task.exception() is not None and task.get_name() in ("supervisor", "arm-states"):
            self.log.error("supervision task crashed", task=task.get_name(), error=repr(task.exception()))

    def send(self, event: str, **kwargs: Any) -> None:
        """Queue an event for the chart from a callback or a task (never awaits)."""
        if self.chart is None:
            return
        self._spawn(self.chart.send(event, **kwargs), f"send-{event}")

    def send_fault(self, fault: DeviceFaulted) -> None:
        self.send("fault_detected", device=fault.device, reason=fault.reason)

    # == reading ========================================================================================

    @property
    def state(self) -> str:
        return self.chart.leaf if self.chart is not None else "(not started)"

    def status(self) -> dict[str, Any]:
        chart = self.chart
        arm_state = self.arm.state
        arm = self.arm.health.as_dict()
        arm["safety_stop"] = safety_stop_reason(arm_state)
        if arm_state is not None:
            arm["q"] = [round(float(v), 5) for v in arm_state.q]
            arm["robot_mode"] = arm_state.robot_mode
            arm["safety_mode"] = arm_state.safety_mode
        devices = {"arm": arm, **{name: dev.health.as_dict() for name, dev in self.tools.items()}}
        interlock = None if self.interlock is None else {"tool": self.interlock.tool_state()[0],
                                                         "refusals": self.interlock.refusals}
        return {
            "interlock": interlock,
            "state": self.state,
            "reason": self.reason,
            "allowed": chart.accepts() if chart is not None else [],
            "job": self.job_info(),
            "last_job": self.last_job,
            "recovered": self.recovered,
            "devices": devices,
            "unsupported_devices": self.unsupported_devices,
            "journal": self.journal.backlog_info(),
            "uptime_s": round(time.monotonic() - self.started_at, 3),
        }

    def job_info(self) -> dict[str, Any] | None:
        return None if self.running is None else self.running.info(self._stop, self.job_outcome)

    # == operator commands ==============================================================================

    async def command(self, method: str, params: dict[str, Any]) -> dict[str, Any]:
        """Run one operator command; raises :class:`Refused` or :class:`InvalidParams`."""
        chart = self.chart
        if chart is None:
            raise Refused(method, "(not started)", [], "the controller is not running")
        leaf = chart.leaf
        allowed = chart.accepts()
        if method in ("start", "home", "resume") and not self.journal.writable:
            raise Refused(method, leaf, allowed, f"{method} refused: {self.journal.unwritable_reason()}")
        if method not in allowed:
            raise Refused(method, leaf, allowed, f"{method!r} is not allowed in state {leaf}")
        kwargs: dict[str, Any] = {}
        note = None
        if method in ("start", "home") and not self.tool_safe():
            assert self.interlock is not None
            raise Refused(method, leaf, allowed, f"the tool is {self.interlock.tool_state()[0]} "
                          f"({self.interlock.tool_state()[1]}): `cellctl unwind` takes it out first (the arm "
                          "stays still)")
        if method == "start":
            # parsing, validation and IK of a job (up to 10 000 waypoints) run off the event loop
            kwargs["plan"] = await asyncio.to_thread(self._plan_from_params, params)
            leaf, allowed = chart.leaf, chart.accepts()
            if method not in allowed:  # the state changed while the job was being planned
                raise Refused(method, leaf, allowed, f"{method!r} is not allowed in state {leaf}")
            self._require_cause_cleared(method, leaf, allowed)
        elif method in ("home", "resume"):
            self._require_cause_cleared(method, leaf, allowed)
            rewind = self.extras.get("resume_tool_cycle")
            if method == "resume" and not self.tool_safe() and rewind is not None and self.running is not None:
                # paused with the tool in the hole (a robot safety stop mid-cycle): out first, arm still
                try:
                    note = await rewind(self._context(), self.running)
                except Exception as exc:  # noqa: BLE001 — the operator is told; the job stays paused
                    raise Refused(method, leaf, allowed, f"the tool could not be taken out of the hole before "
                                  f"resuming: {exc}; `cellctl abort`, then `cellctl unwind`") from None
                self.log.info("resume with the tool in the hole", what=note)
        elif method == "reset":
            # bring the devices back first (reconnect, clear unit faults whose cause is gone): "accepted"
            # only for a reset that can succeed, otherwise the refusal says what is still wrong
            problems = await self._recover_devices()
            leaf, allowed = chart.leaf, chart.accepts()
            if method not in allowed:
                raise Refused(method, leaf, allowed, f"{method!r} is not allowed in state {leaf}")
            if problems or not self.cause_cleared():
                raise Refused(method, leaf, allowed, "; ".join(problems) or self._cause_text())
        elif method == "stop" and leaf.startswith("job"):
            note = "the job stops after its current step" + ("" if self.tool_safe() else
                                                             " and once the tool is out of the hole")
        elif method == "pause" and not self.at_safe_point():
            note = "not a safe point (the tool is in the hole): the job pauses at the next safe point"
        elif method == "abort":
            kwargs["reason"] = params.get("reason") or "operator abort"
        self._started_job_id = None
        await chart.send(method, **kwargs)
        result: dict[str, Any] = {"accepted": True, "state": chart.leaf}
        if method == "start" and self._started_job_id is not None:
            result["job_id"] = self._started_job_id
        if note:
            result["note"] = note
        if self.job_id is not None:
            result["job"] = self.job_info()
        return result

    def hole_decision(self, action: str, hole_id: int, reason: str | None = None) -> dict[str, Any]:
        """The operator's decision on a hole that waits for one (``cellctl hole inspect|skip|redo ID``):
        ``inspect`` — inspected and good: drilled; ``skip`` — never to be drilled (with the reason);
        ``redo`` — drill it again at the next job on this workpiece.  Refused while a job runs."""
        actions = {"inspect": "drilled", "skip": "skipped", "redo": "planned"}
        if action not in actions:
            raise InvalidParams("action", f"action must be one of {', '.join(actions)}, not {action!r}")
        row = self.journal.hole_by_id(hole_id)
        if row is None:
            raise InvalidParams("id", f"no hole {hole_id} in the journal")
        leaf = self.state
        if self.running is not None or leaf.startswith("job") or leaf in ("paused", "stopping"):
            raise Refused(f"hole {action}", leaf, [], "a job is running: decide on holes between jobs")
        allowed_from = {"inspect": ("needs_inspection",), "redo": ("needs_inspection",),
                        "skip": ("needs_inspection", "planned")}[action]
        if row["state"] not in allowed_from:
            raise Refused(f"hole {action}", leaf, [], f"hole {hole_id} is {row['state']}; {action} applies to a hole "
                          f"that is {' or '.join(allowed_from)}")
        why = reason or {"inspect": "inspected by the operator: accepted as drilled",
                         "skip": "skipped by the operator", "redo": "to be drilled again (operator)"}[action]
        if not self.journal.writable:
            raise Refused(f"hole {action}", leaf, [], f"hole decisions wait: {self.journal.unwritable_reason()}")
        try:
            self.journal.set_hole_state_by_id(hole_id, actions[action], why)
        except JournalUnwritable as exc:
            self.journal_failed(exc)
            if not exc.kept:
                raise Refused(f"hole {action}", leaf, [], str(exc)) from None
            self.log.info("hole decision (waits in the journal's backlog)", hole=hole_id, action=action, reason=why)
            return {**row, "state": actions[action], "reason": why, "journal_pending": True}
        self.log.info("hole decision", hole=hole_id, action=action, reason=why)
        return self.journal.hole_by_id(hole_id) or {}

    async def unwind(self) -> dict[str, Any]:
        """The operator's ``cellctl unwind``: take the tool out of the hole it was left in (a crash, a power
        loss, a fault whose automatic unwinding failed) — drill stopped, clamp released, mandrel retracted,
        in that order — while the arm stays where it is.  Only between jobs, with the arm at rest; refused
        with the reason otherwise.  Journalled like every command."""
        leaf = self.state
        if self.running is not None or leaf.startswith("job") or leaf in ("paused", "stopping", "homing"):
            raise Refused("unwind", leaf, [], "a job or a motion is running: stop or abort it first")
        if self.interlock is None:
            raise Refused("unwind", leaf, [], "this cell has no mandrel unit: there is no tool to unwind")
        tool, why = self.interlock.tool_state()
        if tool == "free":
            raise Refused("unwind", leaf, [], f"the tool is free ({why}): nothing to unwind")
        st = self.arm.state
        if st is None or float(max(abs(v) for v in st.qd)) > 1e-3:
            raise Refused("unwind", leaf, [], "the arm is moving or its state is unknown: the tool is unwound "
                          "only with the arm at rest")
        unwind = self.extras.get("unwind_tool")
        if unwind is None:
            raise Refused("unwind", leaf, [], "this cell's jobs define no way to unwind the tool")
        self.log.warning("operator unwind", tool=tool, why=why)
        try:
            await unwind(self._context(), "operator unwind")
        except Exception as exc:  # noqa: BLE001 — said to the operator, with what is left
            after = self.interlock.tool_state()
            raise Refused("unwind", self.state, [], f"the tool could not be unwound: {exc}; the tool is now "
                          f"{after[0]} ({after[1]}): release it at the unit") from None
        after, why_after = self.interlock.tool_state()
        return {"tool_before": tool, "tool": after, "why": why_after, "state": self.state}

    def _plan_from_params(self, params: dict[str, Any]) -> JobPlan:
        if "job" not in params:
            raise InvalidParams("job", "start needs 'job': a job file path (string) or an inline job (object)")
        spec = params["job"]
        try:
            if isinstance(spec, str):
                job = load_job(spec)
                source: str | None = spec
            elif isinstance(spec, dict):
                source = params.get("source") if isinstance(params.get("source"), str) else None
                job = parse_job(spec, source or "<inline job>")
            else:
                raise InvalidParams("job", f"'job' must be a path (string) or a job (object), not {type(spec).__name__}")
            state = self.arm.state
            if state is None:
                raise InvalidParams("job", "no arm state yet: cannot plan the job")
            planner = self.job_planners.get(job.kind)
            if planner is None:
                if job.kind != "motion":
                    raise InvalidParams("job.kind", f"this cell cannot run {job.kind!r} jobs (it has: "
                                        f"{', '.join(['motion', *self.job_planners])})")
                from cellctl.fsm.job import plan_motion_job

                needs_ik = any(w.pose is not None for w in job.waypoints)
                kin = self._get_kinematics() if needs_ik else None
                return plan_motion_job(job, self.profile, state.q, kin, source)
            return planner(job, self, source)
        except JobError as exc:
            issues = [str(i) for i in exc.issues]
            first = exc.issues[0]
            raise InvalidParams(f"job.{first.path}" if first.path else "job", "; ".join(issues), issues) from None

    def _get_kinematics(self) -> Any:
        if self._kinematics is None:
            if self._kinematics_factory is None:
                raise InvalidParams("job", "Cartesian waypoints need the robot kinematics, which this cell lacks")
            self._kinematics = self._kinematics_factory()
        return self._kinematics

    def _require_cause_cleared(self, method: str, leaf: str, allowed: list[str]) -> None:
        if not self.cause_cleared():
            raise Refused(method, leaf, allowed, self._cause_text())

    def _cause_text(self) -> str:
        return self.supervisor.cause() or "the cause is gone"

    # == recovery (issue 15) ==============================================================================

    async def _recover_devices(self) -> list[str]:
        """Bring every device back to ready: reconnect a lost link, clear a unit fault whose cause is gone.
        Returns what could not be recovered (device: why); the arm's own reconnect loop is left to run."""
        problems: list[str] = []
        if self._journal_outage or not self.journal.writable:
            problems += await self._recover_journal()
        t = self.settings.tool_connect_timeout_s
        for name, dev in self.tools.items():
            try:
                if not dev.health.connected:
                    await self.supervisor.connect(name)
                elif dev.health.fault and hasattr(dev, "reset_fault"):
                    async with asyncio.timeout(t):  # not wait_for (gh-86296)
                        await dev.reset_fault()
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # noqa: BLE001 — reported to the operator as the reason
                problems.append(f"{name}: {exc if isinstance(exc, DeviceError) else describe_failure(exc)}")
        h = self.arm.health
        if not h.connected:
            if getattr(self.arm, "reconnecting", False):
                problems.append(f"arm: not connected, its driver is reconnecting ({h.fault or 'link lost'})")
            else:
                try:
                    await self.supervisor.connect("arm")
                    if self._state_watch is None or self._state_watch.done():
                        self._state_watch = self._spawn(self._watch_arm_states(), "arm-states")
                except asyncio.CancelledError:
                    raise
                except Exception as exc:  # noqa: BLE001
                    problems.append(f"arm: cannot connect ({describe_failure(exc)})")
        self._journal_recoveries()
        return problems

    async def _recover_journal(self) -> list[str]:
        """``reset`` after the journal could not write: its backlog written (a probe write that succeeds),
        then every hole left ``drilling`` made ``needs_inspection`` (a drill step the journal failed in may
        have left its row so; never drilled again without the operator).  What is still wrong, if anything."""
        pending = self.journal.backlog_info()["pending"]
        while not self.journal.flush():  # a batch per transaction, the loop free between them
            if self.journal.probe_failed:
                return [str(self.journal.unwritable_reason())]
            await asyncio.sleep(0)
        if pending:
            self.log.info("journal writes again: its backlog is written", records=pending)
        self._jot(self.journal.holes_left_drilling, "drilling was under way when the journal could not write: "
                  "inspect it (cellctl hole inspect|skip|redo)")
        if not self.journal.writable:
            return [str(self.journal.unwritable_reason())]
        self._journal_outage = False
        return []

    def _jot(self, write: Callable[..., Any], *args: Any) -> Any:
        """One of the controller's own journal writes (a transition, a fault, a job's outcome, a step's
        record): one that cannot be committed waits in the journal's backlog and faults the cell (device
        ``journal``); it never raises out of a chart callback.  Returns the write's result (a row id), or
        the id the waiting record will have."""
        try:
            return write(*args)
        except JournalUnwritable as exc:
            self.journal_failed(exc)
            return exc.row_id

    def journal_failed(self, exc: JournalUnwritable) -> None:
        """A journal write failed: logged, and the cell faults (device ``journal``), once until it leaves fault."""
        if not exc.kept:
            self.log.error("journal record not kept: the backlog is full", error=str(exc))
        elif not self._journal_outage:
            self.log.error("journal cannot write", error=str(exc), pending=exc.pending)
        self._journal_outage = True
        if not self._journal_fault_sent and not self._closing and self.state != "fault":
            self._journal_fault_sent = True
            self.send("fault_detected", device="journal", reason=str(exc))  # it names the journal's file

    def _journal_recoveries(self) -> None:
        """What the drivers cleared on their own (``recoveries``) goes to the journal and the log."""
        for name, dev in [("arm", self.arm), *self.tools.items()]:
            rec = getattr(dev, "recoveries", None)
            while rec:
                text = rec.pop(0)
                self.log.info("device recovered", device=name, what=text)
                self._jot(self.journal.record_command, "device_recovery", {"device": name}, None, text)

    def _auto_recovery_due(self, now: float) -> bool:
        """A fault raised while idle whose cause has cleared by itself (links back, nothing faulted) for a
        second: the cell returns to idle without an operator (docs/daemon.md lists these faults)."""
        if not self._fault_in_idle or self._closing:
            return False
        if not self.cause_cleared():
            self._clear_since = None
            return False
        if self._clear_since is None:
            self._clear_since = now
        return now - self._clear_since >= 1.0

    # == chart guards ===================================================================================

    def next_step_state(self) -> str | None:
        r = self.running
        if r is None or r.cursor >= len(r.steps):
            return None
        return self.kinds.state_of(r.steps[r.cursor].kind)

    def next_step_in_hole(self) -> bool:
        """The step at the cursor belongs to the hole being worked on."""
        r = self.running
        if r is None or r.cursor >= len(r.steps):
            return False
        step = r.steps[r.cursor]
        return self.kinds.state_of(step.kind) in HOLE_STATES and step.hole == r.current_hole

    def hold_requested(self) -> bool:
        return self._hold and not self._stop

    def stop_requested(self) -> bool:
        return self._stop

    def tool_safe(self) -> bool:
        """The tool lets the arm move (the mandrel out of any hole, nothing clamped); no tool: True."""
        return self.interlock is None or not self.interlock.engaged()

    def at_safe_point(self) -> bool:
        b = self._behaviour
        return (b is None or b.safe_point) and self.tool_safe()

    def step_is_current(self, token: int | None = None) -> bool:
        return token is not None and token == self._step_token

    def fault_is_current(self, token: int | None = None) -> bool:
        return token is None or token == self._step_token

    def cause_cleared(self) -> bool:
        return self.supervisor.cause() is None

    def needs_reconnect(self) -> bool:
        return self.supervisor.needs_reconnect()

    # == chart actions ==================================================================================

    def begin_job(self, kwargs: dict[str, Any]) -> None:
        plan: JobPlan = kwargs["plan"]
        self._hold = self._stop = False
        self.job_outcome = None
        self.reason = None
        # a job whose record waits in the backlog runs no step (its first step's record waits too): the fault ends it
        job_id = self._jot(self.journal.create_job, plan.job.name, plan.job.kind, plan.spec, len(plan.steps),
                           plan.source)
        if job_id is None:  # not kept, the backlog full (start is refused long before): error.execution → fault
            raise JournalUnwritable(self.journal.path, "backlog full", kept=False,
                                    pending=self.journal.backlog_info()["pending"])
        self.running = RunningJob(plan, job_id, list(plan.steps))
        self._started_job_id = job_id
        bind_context(job=job_id)
        self.log.info("job started", name=plan.job.name, steps=len(plan.steps), source=plan.source)
        self.bus.publish("job", job_id=job_id, name=plan.job.name, status="running")

    def step_finished(self, kwargs: dict[str, Any]) -> None:
        measured = kwargs.get("measured")
        if self._step_row is not None:
            self._jot(self.journal.finish_step, self._step_row, "done", measured)
            self._step_row = None
        r = self.running
        if r is not None:
            step = r.steps[r.cursor]
            self.log.info("step done", step=step.index, kind=step.kind, **{k: v for k, v in (measured or {}).items()
                                                                           if not isinstance(v, (list, dict))})
            r.cursor += 1
            if r.cursor >= len(r.steps):
                self._publish_progress()  # 100 %; otherwise the next step's start reports the progress

    def request_stop(self) -> None:
        self._stop = True
        self.log.info("stop requested: the job ends after its current step")

    def request_hold(self) -> None:
        self._hold = True
        self.log.info("pause requested: taken at the next safe point")

    def set_outcome(self, outcome: str, reason: str | None) -> None:
        if self.job_id is None or self.job_outcome is not None:
            return
        self.job_outcome = (outcome, reason)
        self._jot(self.journal.set_job_status, self.job_id, outcome, reason)
        self.log.info("job ended", outcome=outcome, reason=reason, cursor=self.cursor)
        self.bus.publish("job", job_id=self.job_id, status=outcome, reason=reason, cursor=self.cursor)

    def transition_taken(self, source: str, target: str, event: str | None, kwargs: dict[str, Any], leaf: str) -> None:
        reason = kwargs.get("reason")
        err = kwargs.get("error")
        if reason is None and err is not None:
            reason = f"{type(err).__name__}: {err}"
        job_id = self.job_id if self.job_id is not None else self._ended_job_id
        self._ended_job_id = None
        self._jot(self.journal.record_transition, source, target, event, reason, job_id)
        self._announce(leaf, event)

    # == per-state callbacks (python-statemachine calls them by name); each on_exit_ is the safe exit ===

    def on_enter_starting(self) -> None:
        self._arm_ready = False
        self._connect_task = self._spawn(self._connect_devices(), "connect", self._connect_done)

    async def on_exit_starting(self) -> None:
        task = self._connect_task
        if task is not None and not task.done() and task is not asyncio.current_task():
            task.cancel()

    def on_enter_idle(self, event: Any = None, reason: str | None = None) -> None:
        self._end_job_context()
        name = _event_name(event)
        self.reason = reason if name == "protective_stop" else None
        if name == "reset":
            self._arm_ready = True
            self._journal_outage = self._journal_outage and not self.journal.writable

    async def on_exit_idle(self) -> None:
        return None  # nothing moves in idle

    def on_enter_homing(self) -> None:
        self.reason = None
        self._begin_behaviour(HomeStep(None, self._context()), "homed", journal=False)

    async def on_exit_homing(self, event: Any = None) -> None:
        await self._leave_behaviour(_event_name(event))

    def on_enter_job(self, event: Any = None) -> None:
        if _event_name(event) == "resume":
            self.reason = None
            if self.job_id is not None:
                self._jot(self.journal.set_job_status, self.job_id, "running")

    async def on_exit_job(self, event: Any = None) -> None:
        await self._close_step(_event_name(event))

    async def on_exit_next_step(self) -> None:
        return None  # nothing runs at the checkpoint

    def on_enter_hole(self) -> None:
        r = self.running
        if r is not None and r.cursor < len(r.steps):
            r.current_hole = r.steps[r.cursor].hole

    async def on_exit_hole(self) -> None:
        return None  # each hole step's own safe exit has run

    async def on_exit_hole_next(self) -> None:
        return None

    async def on_exit_hole_done(self) -> None:
        return None

    async def on_exit_completed(self) -> None:
        return None

    def _enter_step(self) -> None:
        r = self.running
        assert r is not None
        step = r.steps[r.cursor]
        try:
            self._step_row = self.journal.start_step(r.job_id, step.index, step.kind, step.params())
        except JournalUnwritable as exc:  # not journalled as started: not run (the fault closes its record)
            self._step_row = exc.row_id
            self.log.error("step not started: the journal cannot write", step=step.index, kind=step.kind)
            self.journal_failed(exc)
            return
        self._begin_behaviour(self.kinds.create(step, self._context()), "step_done", journal=True)
        self._publish_progress()

    async def _exit_step(self, event: Any = None) -> None:
        await self._leave_behaviour(_event_name(event))
        await self._close_step(_event_name(event))

    # every step state: its step class runs it and makes it safe
    on_enter_moving = on_enter_dwelling = on_enter_scanning = on_enter_planning = on_enter_returning = _enter_step
    on_enter_approaching = on_enter_aligning = on_enter_inserting = on_enter_clamping = _enter_step
    on_enter_drilling = on_enter_releasing = on_enter_extracting = on_enter_rotating = _enter_step
    on_enter_retracting = _enter_step
    on_exit_moving = on_exit_dwelling = on_exit_scanning = on_exit_planning = on_exit_returning = _exit_step
    on_exit_approaching = on_exit_aligning = on_exit_inserting = on_exit_clamping = _exit_step
    on_exit_drilling = on_exit_releasing = on_exit_extracting = on_exit_rotating = _exit_step
    on_exit_retracting = _exit_step

    def on_enter_paused(self, event: Any = None, reason: str | None = None) -> None:
        name = _event_name(event)
        self.reason = reason or ("operator pause" if name in ("pause", None) or self._hold else f"paused ({name})")
        if self._arm_stop is not None and self.reason.startswith("robot stop:"):
            self.reason = self._arm_stop  # the state stream has already said which stop it is
        self._hold = False
        if self.job_id is not None:
            self._jot(self.journal.set_job_status, self.job_id, "paused", self.reason)
        self.bus.publish("job", job_id=self.job_id, status="paused", reason=self.reason)

    async def on_exit_paused(self) -> None:
        return None  # nothing moves while paused

    def on_enter_stopping(self) -> None:
        self._stopping_task = self._spawn(self._stopping(), "stopping")

    async def on_exit_stopping(self) -> None:
        task = self._stopping_task
        if task is not None and not task.done() and task is not asyncio.current_task():
            await asyncio.wait([task], timeout=self.settings.safe_stop_s)

    def on_enter_fault(self, event: Any = None, reason: str | None = None, device: str | None = None,
                       error: BaseException | None = None) -> None:
        name = _event_name(event)
        reason = reason or (f"{type(error).__name__}: {error}" if error is not None else f"fault ({name})")
        if isinstance(error, JournalUnwritable):  # a callback's journal write: the journal's fault
            device = "journal"
            self._journal_outage = True
        device = device or ("controller" if error is not None else "cell")
        if name in ("fault_detected", "error.execution", "error_execution") or self.reason is None:
            self.reason = reason
            self.fault_device = device
        self._jot(self.journal.record_fault, device, reason, self.state, self.job_id)
        if name in ("fault_detected", "error.execution", "error_execution"):
            self._fault_in_idle = self._last_leaf == "idle" and self.job_id is None and device != "controller"
            self._clear_since = None
        self.log.error("fault", device=device, reason=reason, trigger=name)
        self.bus.publish("fault", device=device, reason=reason)
        if self.job_id is not None:
            self.set_outcome("failed", reason)
            self._end_job_context()
        if not self.tool_safe():
            self._spawn(self._unwind_tool("fault"), "unwind-tool")

    async def on_exit_fault(self) -> None:
        self._journal_fault_sent = False  # a journal failure after this is a new fault
        return None  # nothing moves in fault

    # == the steps' lifecycle ===========================================================================

    def _begin_behaviour(self, behaviour: StepBehaviour, done_event: str, journal: bool) -> None:
        self._step_token += 1
        token = self._step_token
        self._behaviour = behaviour
        self._step_task = self._spawn(behaviour.execute(), f"step-{behaviour.kind}",
                                      lambda t: self._step_done(t, token, done_event, behaviour))

    async def _leave_behaviour(self, event: str | None) -> None:
        """The safe exit of the state being left: stop the step's work, then its own ``safe_exit``."""
        b, task = self._behaviour, self._step_task
        self._behaviour = None
        # a step that raised did not finish either: its safe exit runs as for an interrupted one (a drill
        # cycle that faulted must leave its hole needs_inspection, never "drilling", never drilled again)
        interrupted = task is not None and (not task.done() or task.cancelled() or task.exception() is not None)
        if interrupted and task is not asyncio.current_task():
            assert task is not None
            self._step_token += 1  # what the cancelled step still raises is stale (see _step_done)
            task.cancel()
            await asyncio.wait([task], timeout=self.settings.safe_stop_s)
        if b is None:
            return
        try:
            await b.safe_exit(interrupted)
        except JournalUnwritable as exc:  # its devices are safe (each exit acts first, journals last): record waits
            self.journal_failed(exc)
        except Exception as exc:  # noqa: BLE001 — a failing safe exit is logged and journalled, never hidden
            self.log.error("safe exit failed", state=b.state, error=repr(exc))
            self._jot(self.journal.record_fault, "controller", f"safe exit of {b.state} failed: {exc!r}", b.state,
                      self.job_id)

    async def _close_step(self, event: str | None) -> None:
        if self._step_row is None or event == "step_done":
            return  # a completed step is closed by step_finished, in the transition's own action
        outcome = {"abort": "aborted", "fault_detected": "failed", "error_execution": "failed",
                   "error.execution": "failed"}.get(event or "", "interrupted")
        measured = {"event": event}
        self._jot(self.journal.finish_step, self._step_row, outcome, measured)
        self._step_row = None
        self._step_token += 1  # a completion still in flight is now stale

    def _step_done(self, task: asyncio.Task[Any], token: int, event: str, behaviour: StepBehaviour) -> None:
        if task.cancelled() or self._closing:
            return
        exc = task.exception()
        if exc is None:
            self.send(event, token=token, measured=task.result())
        elif token != self._step_token and not isinstance(exc, JournalUnwritable):
            # the step's state was already left (a pause, a safety stop): the error came from its cancellation
            # (a move refused by a controller that had just stopped the arm) and is not a fault of the state the
            # cell is in now; a device really in fault is reported by the supervision
            self.log.warning("a step left already ended with an error", step=behaviour.kind,
                             error=f"{type(exc).__name__}: {exc}")
        elif isinstance(exc, ProtectiveStop):
            self.send("protective_stop", reason=safety_stop_reason(self.arm.state) or f"robot stop: {exc}")  # refined by the state stream
        elif isinstance(exc, JournalUnwritable):  # the step's own record (a hole's state before it acts)
            self.journal_failed(exc)
        elif isinstance(exc, DeviceError):
            fault = self.supervisor.check()
            if fault is not None:  # a device really in fault: whatever the state
                self.send_fault(fault)
            else:
                self.send("fault_detected", device=_DEVICE_OF_MODULE.get(type(exc).__module__, behaviour.kind),
                          reason=str(exc), token=token)
        else:
            self.send("fault_detected", device="controller",
                      reason=f"step {behaviour.kind} failed: {type(exc).__name__}: {exc}", token=token)

    async def _stopping(self) -> None:
        if not self.tool_safe():
            await self._unwind_tool("stopping")
        await self._context().stop_arm("stopping")
        deadline = time.monotonic() + self.settings.safe_stop_s
        while time.monotonic() < deadline:
            st = self.arm.state
            if st is None or float(max(abs(v) for v in st.qd)) < 1e-3:
                break
            await asyncio.sleep(0.01)
        self.send("stopped")  # spawned: on_exit_stopping waits for this task

    async def _unwind_tool(self, why: str) -> None:
        """Drill stopped, clamp released, mandrel out — in that order — so the arm may move again."""
        unwind = self.extras.get("unwind_tool")
        if unwind is None:
            return
        try:
            await unwind(self._context(), why)
        except Exception as exc:  # noqa: BLE001 — the operator is told what is left
            self.log.error("tool not made safe", why=why, error=repr(exc))
            self._jot(self.journal.record_fault, "tool", f"could not take the tool out of the hole ({why}): {exc}; "
                      "an operator must release it at the unit", self.state, self.job_id)

    def _end_job_context(self) -> None:
        if self.job_id is not None:
            self._ended_job_id = self.job_id  # the transition that ended the job still belongs to it
            jobs = self.journal.jobs(limit=1)
            self.last_job = jobs[0] if jobs else None
            if self.job_outcome is not None and not self.journal.writable:  # its end waits in the backlog
                self.last_job = {**(self.last_job if self.last_job and self.last_job["id"] == self.job_id else
                                    {"id": self.job_id, "name": self.running.plan.job.name if self.running else None}),
                                 "status": self.job_outcome[0], "reason": self.job_outcome[1], "journal_pending": True}
            unbind_context("job")
        self.running = None
        self._stop = self._hold = False

    def _publish_progress(self) -> None:
        info = self.job_info()
        if info is not None:
            self.bus.publish("progress", **info)

    def _announce(self, path: str, event: str | None) -> None:
        self._last_leaf = path.rsplit(".", 1)[-1]
        self.log.info("state", state=path, trigger=event, reason=self.reason)
        self.bus.publish("state", state=path, event=event, reason=self.reason)
        if self._on_state is not None:
            self._on_state(path, self.reason)

    # == devices and supervision ========================================================================

    async def _connect_devices(self) -> list[DeviceFaulted]:
        failed = await self.supervisor.connect_all()
        if not failed and (self._state_watch is None or self._state_watch.done()):
            self._state_watch = self._spawn(self._watch_arm_states(), "arm-states")
        return failed

    def _connect_done(self, task: asyncio.Task[Any]) -> None:
        if task.cancelled() or self._closing:
            return
        exc = task.exception()
        failed = [DeviceFaulted("controller", describe_failure(exc))] if exc is not None else task.result()
        if not failed:
            self._arm_ready = True
            self.send("devices_ready")
        else:
            self.send("fault_detected", device=",".join(f.device for f in failed),
                      reason="; ".join(f.reason for f in failed))

    async def _watch_arm_states(self) -> None:
        """The arm's state stream: a safety stop seen here suspends what runs (never cleared here)."""
        async for st in self.arm.states():
            stop = safety_stop_reason(st)
            if stop and self._arm_stop is None:
                self._arm_stop = stop
                self.log.warning("robot safety stop", reason=stop)
                self.bus.publish("fault", device="arm", reason=stop)
                if self.state == "paused" and (self.reason or "").startswith("robot stop:"):
                    self.reason = stop  # the step saw the refusal first; the state stream says which stop
                    self._announce(self.state, "protective_stop")
                self.send("protective_stop", reason=stop)
            elif stop is None and self._arm_stop is not None:
                self.log.info("robot safety stop cleared at the robot", was=self._arm_stop)
                self.bus.publish("state", state=self.state, event="safety_stop_cleared", reason=None)
                self._arm_stop = None

    async def _supervise(self) -> None:
        """Device health: a fault, a lost link or stale data → ``fault_detected`` (once per fault)."""
        period = self.settings.supervision_period_s
        while True:
            await asyncio.sleep(period)
            if self.chart is None:
                continue
            self._journal_recoveries()
            leaf = self.chart.leaf
            if not self.journal.writable:  # the probe: the oldest waiting records, one transaction
                pending = self.journal.backlog_info()["pending"]
                if self.journal.flush():
                    self.log.info("journal writes again: its backlog is written", records=pending)
                elif leaf not in ("fault", "starting") and not self._closing and not self._journal_fault_sent:
                    fault = self.supervisor.journal_fault()  # a write that failed where no one raised it
                    if fault is not None:
                        self._journal_outage = self._journal_fault_sent = True
                        await self.chart.send("fault_detected", device=fault.device, reason=fault.reason)
                        continue
            if leaf == "fault" and self._auto_recovery_due(time.monotonic()) and "reset" in self.chart.accepts():
                self._fault_in_idle = False
                self.auto_resets += 1
                self.log.info("fault cleared by itself while idle: back to idle", was=self.reason)
                self._jot(self.journal.record_command, "reset", {"automatic": True}, None,
                          f"ok: cleared by itself ({self.reason})")
                await self.chart.send("reset")
                continue
            if not self._arm_ready or leaf in ("fault", "starting"):
                continue
            fault = self.supervisor.check()
            if fault is not None:
                self._arm_ready = False
                await self.chart.send("fault_detected", device=fault.device, reason=fault.reason)
