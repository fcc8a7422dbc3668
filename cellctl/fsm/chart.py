"""The cell's statechart (python-statemachine 3 ``StateChart``).

``starting`` connects the devices; ``idle`` waits for the operator; ``homing`` drives the arm home;
``job`` is compound — its sub-states are the kinds of step a job is made of (``moving``, ``dwelling``
for the motion job; the drilling steps are added next), entered through the checkpoint ``next_step``
that dispatches the step at the job's cursor, holds at a requested pause or stop, or completes the job;
``paused`` holds the job (operator pause, or a protective/emergency stop seen on the arm's state
stream); ``stopping`` brings the arm to a safe stop and closes the job record; ``fault`` holds the cell
until the operator resets it after the cause is gone.

Operator commands follow Bluesky's RunEngine: ``pause`` holds at the next safe point (every motion
sub-state is one: the arm decelerates to a stop in free space), ``resume`` re-enters the job at its
cursor (the interrupted step is redone), ``stop`` finishes the current step and ends the job as
*stopped*, ``abort`` stops the arm now and ends it as *aborted*, ``reset`` clears a fault only once its
cause is gone.  Nothing here clears a robot protective stop: ``resume`` is refused while it lasts.

Every state declares its safe exit (:data:`SAFE_EXITS`); leaving a state for any reason — a command, a
fault, a crash in a callback (``error.execution``) — runs it.  The chart itself does no I/O: it calls
its controller (:class:`cellctl.fsm.controller.CellController`, or a fake one in unit tests).
"""

from __future__ import annotations

from typing import Any, Protocol

from statemachine import State, StateChart

__all__ = ["CellChart", "ChartHooks", "SAFE_EXITS", "OPERATOR_COMMANDS", "HOLE_STATES", "JOB_STATES",
           "leaf_name"]

#: What leaving each state does to make the cell safe, whatever the reason it is left for.  The step
#: states' exits are run by their step classes (:mod:`cellctl.fsm.steps`, :mod:`cellctl.fsm.drilling`).
SAFE_EXITS: dict[str, str] = {
    "starting": "cancel the pending device connections",
    "idle": "nothing moves in idle",
    "homing": "cancel the move and decelerate the arm to a stop",
    "job": "close the job's open step (its outcome is journalled)",
    "next_step": "nothing runs at the checkpoint",
    "moving": "cancel the servo stream and decelerate the arm to a stop",
    "dwelling": "cancel the dwell timer (the arm is already holding)",
    "scanning": "cancel the scan motion and decelerate the arm to a stop",
    "planning": "nothing moves while planning",
    "hole": "nothing (each hole step's own exit has run)",
    "hole_next": "nothing runs at the hole's checkpoint",
    "approaching": "cancel the PBVS motion and decelerate the arm to a stop",
    "aligning": "cancel the IBVS velocity stream and decelerate the arm to a stop",
    "inserting": "stop the mandrel axis where it is (the arm stays still: the mandrel may be in the hole)",
    "clamping": "stop the pressure-foot push (the arm stands still) and hold the mandrel where it is",
    "drilling": "stop the feed, back it out and stop the spindle, before anything else",
    "releasing": "nothing moves (the clamp force is held or released, never half-way by the arm)",
    "extracting": "stop the mandrel axis where it is",
    "rotating": "cancel the rotation and decelerate the arm to a stop",
    "retracting": "cancel the back-off and decelerate the arm to a stop",
    "hole_done": "nothing (the hole is finished)",
    "returning": "cancel the move home and decelerate the arm to a stop",
    "completed": "nothing (the job is done)",
    "paused": "nothing moves while paused",
    "stopping": "wait for the arm to stand still",
    "fault": "nothing moves in fault",
}

#: the step states of a hole, in the order of the paper's cycle (each one step kind, see the step classes)
HOLE_STATES = ("approaching", "aligning", "inserting", "clamping", "drilling", "releasing", "extracting",
               "rotating", "retracting")
#: the step states of the job outside a hole
JOB_STATES = ("moving", "dwelling", "scanning", "planning", "returning")

OPERATOR_COMMANDS = ("start", "pause", "resume", "stop", "abort", "reset", "home")


class ChartHooks(Protocol):
    """What the chart asks of its model, the controller (all quick: long work runs in the controller's
    tasks).  Entering and leaving each state is the model's per-state callback (``on_enter_<state>``,
    ``on_exit_<state>``, python-statemachine's naming); the exits are the states' safe exits."""

    def next_step_state(self) -> str | None: ...
    def next_step_in_hole(self) -> bool: ...
    def hold_requested(self) -> bool: ...  # and no stop requested
    def stop_requested(self) -> bool: ...
    def tool_safe(self) -> bool: ...
    def at_safe_point(self) -> bool: ...
    def step_is_current(self, token: int | None) -> bool: ...
    def fault_is_current(self, token: int | None = None) -> bool: ...  # no token (not a step's): True
    def cause_cleared(self) -> bool: ...
    def needs_reconnect(self) -> bool: ...
    def transition_taken(self, source: str, target: str, event: str | None, kwargs: dict[str, Any],
                      leaf: str) -> None: ...
    def begin_job(self, kwargs: dict[str, Any]) -> None: ...
    def step_finished(self, kwargs: dict[str, Any]) -> None: ...
    def request_stop(self) -> None: ...
    def request_hold(self) -> None: ...
    def set_outcome(self, outcome: str, reason: str | None) -> None: ...


class CellChart(StateChart):
    """The cell's states, events and guards; all actions are delegated to the model (``hooks``)."""

    allow_event_without_transition = True  # stale internal events (an old step's completion) are ignored
    catch_errors_as_events = True  # a crash in any callback becomes error.execution → fault

    starting = State("Starting", initial=True)
    idle = State("Idle")
    homing = State("Homing")

    class job(State.Compound):
        next_step = State("Next step", initial=True)
        moving = State("Moving")
        dwelling = State("Dwelling")
        scanning = State("Scanning")
        planning = State("Planning")
        returning = State("Returning home")
        completed = State("Completed", final=True)

        class hole(State.Compound):
            """One reference hole: the sub-machine of the paper's cycle, entered at its checkpoint."""

            hole_next = State("Next hole step", initial=True)
            approaching = State("Approaching (PBVS)")
            aligning = State("Aligning (IBVS)")
            inserting = State("Inserting")
            clamping = State("Clamping")
            drilling = State("Drilling")
            releasing = State("Releasing")
            extracting = State("Extracting")
            rotating = State("Rotating")
            retracting = State("Retracting")
            hole_done = State("Hole done", final=True)

            # the hole's checkpoint: the next hole step, unless a pause or stop is taken here (safe points only)
            hole_next.to(approaching, cond="next_is_approaching", unless="holding_here")
            hole_next.to(aligning, cond="next_is_aligning", unless="holding_here")
            hole_next.to(inserting, cond="next_is_inserting", unless="holding_here")
            hole_next.to(clamping, cond="next_is_clamping", unless="holding_here")
            hole_next.to(drilling, cond="next_is_drilling", unless="holding_here")
            hole_next.to(releasing, cond="next_is_releasing", unless="holding_here")
            hole_next.to(extracting, cond="next_is_extracting", unless="holding_here")
            hole_next.to(rotating, cond="next_is_rotating", unless="holding_here")
            hole_next.to(retracting, cond="next_is_retracting", unless="holding_here")
            hole_next.to(hole_done, cond="hole_finished", unless="holding_here")

        # the checkpoint: dispatch the step at the cursor (eventless transitions)
        next_step.to(moving, cond="next_is_moving", unless="holding")
        next_step.to(dwelling, cond="next_is_dwelling", unless="holding")
        next_step.to(scanning, cond="next_is_scanning", unless="holding")
        next_step.to(planning, cond="next_is_planning", unless="holding")
        next_step.to(returning, cond="next_is_returning", unless="holding")
        next_step.to(hole, cond="next_is_hole_step", unless="holding")
        next_step.to(completed, cond="no_steps_left", unless="holding")
        done_state_hole = hole.to(next_step)
        step_done = (moving.to(next_step, cond="step_is_current", on="finish_step")
                     | dwelling.to(next_step, cond="step_is_current", on="finish_step")
                     | scanning.to(next_step, cond="step_is_current", on="finish_step")
                     | planning.to(next_step, cond="step_is_current", on="finish_step")
                     | returning.to(next_step, cond="step_is_current", on="finish_step")
                     | hole.approaching.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.aligning.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.inserting.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.clamping.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.drilling.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.releasing.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.extracting.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.rotating.to(hole.hole_next, cond="step_is_current", on="finish_step")
                     | hole.retracting.to(hole.hole_next, cond="step_is_current", on="finish_step"))

    paused = State("Paused")
    stopping = State("Stopping")
    fault = State("Fault")

    # a requested pause or stop is taken at a checkpoint — in a hole only where the tool is out of it
    job.next_step.to(paused, cond="hold_requested")
    job.next_step.to(stopping, cond="stop_requested", on="outcome_stopped")
    job.hole.hole_next.to(paused, cond="hold_here")
    job.hole.hole_next.to(stopping, cond="stop_here", on="outcome_stopped")

    devices_ready = starting.to(idle)
    start = idle.to(job, on="start_job")
    home = idle.to(homing)
    homed = homing.to(idle)
    done_state_job = job.to(idle, on="outcome_completed")
    pause = job.to(paused, cond="at_safe_point") | job.to(None, on="hold_at_next_safe_point")
    resume = paused.to(job, cond="cause_cleared")
    stop = (job.to(None, on="stop_after_step") | paused.to(stopping, on="outcome_stopped")
            | homing.to(stopping))
    abort = (job.to(stopping, on="outcome_aborted") | paused.to(stopping, on="outcome_aborted")
             | homing.to(stopping))
    protective_stop = job.to(paused) | homing.to(idle)
    stopped = stopping.to(idle)
    reset = fault.to(idle, cond="cause_cleared") | fault.to(starting, cond="needs_reconnect")
    # a step's own failure carries its token: one that arrives after its state was left (queued behind a
    # safety stop that paused the job) is stale and ignored; supervision's faults carry none
    fault_detected = (starting.to(fault, cond="fault_is_current") | idle.to(fault, cond="fault_is_current")
                      | homing.to(fault, cond="fault_is_current") | job.to(fault, cond="fault_is_current")
                      | paused.to(fault, cond="fault_is_current") | stopping.to(fault, cond="fault_is_current")
                      | fault.to(None))
    error_execution = (starting.to(fault) | idle.to(fault) | homing.to(fault) | job.to(fault)
                       | paused.to(fault) | stopping.to(fault) | fault.to(None))

    def __init__(self, hooks: ChartHooks):
        self.hooks = hooks
        super().__init__(model=hooks, state_field="chart_configuration")

    # -- guards ----------------------------------------------------------------------------------------
    def _next(self) -> str | None:
        return self.hooks.next_step_state()

    def next_is_moving(self) -> bool:
        return self._next() == "moving"

    def next_is_dwelling(self) -> bool:
        return self._next() == "dwelling"

    def next_is_scanning(self) -> bool:
        return self._next() == "scanning"

    def next_is_planning(self) -> bool:
        return self._next() == "planning"

    def next_is_returning(self) -> bool:
        return self._next() == "returning"

    def next_is_hole_step(self) -> bool:
        return self._next() in HOLE_STATES

    def next_is_approaching(self) -> bool:
        return self._next() == "approaching"

    def next_is_aligning(self) -> bool:
        return self._next() == "aligning"

    def next_is_inserting(self) -> bool:
        return self._next() == "inserting"

    def next_is_clamping(self) -> bool:
        return self._next() == "clamping"

    def next_is_drilling(self) -> bool:
        return self._next() == "drilling"

    def next_is_releasing(self) -> bool:
        return self._next() == "releasing"

    def next_is_extracting(self) -> bool:
        return self._next() == "extracting"

    def next_is_rotating(self) -> bool:
        return self._next() == "rotating"

    def next_is_retracting(self) -> bool:
        return self._next() == "retracting"

    def hole_finished(self) -> bool:
        return not self.hooks.next_step_in_hole()

    def no_steps_left(self) -> bool:
        return self._next() is None

    def holding(self) -> bool:
        return self.hooks.hold_requested() or self.hooks.stop_requested()

    def hold_here(self) -> bool:
        return self.hooks.hold_requested() and self.hooks.tool_safe()

    def stop_here(self) -> bool:
        return self.hooks.stop_requested() and self.hooks.tool_safe()

    def holding_here(self) -> bool:
        return self.holding() and self.hooks.tool_safe()

    # -- actions ---------------------------------------------------------------------------------------
    def start_job(self, **kwargs: Any) -> None:
        self.hooks.begin_job(kwargs)

    def finish_step(self, **kwargs: Any) -> None:
        self.hooks.step_finished(kwargs)

    def stop_after_step(self) -> None:
        self.hooks.request_stop()

    def hold_at_next_safe_point(self) -> None:
        self.hooks.request_hold()

    def outcome_completed(self) -> None:
        self.hooks.set_outcome("completed", None)

    def outcome_stopped(self) -> None:
        self.hooks.set_outcome("stopped", "operator stop")

    def outcome_aborted(self, reason: str | None = None) -> None:
        self.hooks.set_outcome("aborted", reason or "operator abort")

    # -- every transition (the per-state work is in the model's on_enter_/on_exit_ callbacks) ------------
    def after_transition(self, source: State, target: State | None = None, event: Any = None,
                         **kwargs: Any) -> None:
        if target is not None:
            self.hooks.transition_taken(source.id, target.id, _event_name(event), _user_kwargs(kwargs), self.leaf)

    # -- reading ---------------------------------------------------------------------------------------
    @property
    def active(self) -> list[str]:
        return [s.id for s in self.configuration]

    @property
    def leaf(self) -> str:
        return leaf_name(self.active)

    def accepts(self) -> list[str]:
        """The operator commands that have a transition from the active states (guards not evaluated)."""
        ids = {e.id for e in self.allowed_events}
        return [c for c in OPERATOR_COMMANDS if c in ids]


def leaf_name(active: list[str]) -> str:
    """``['job', 'moving']`` → ``'job.moving'``."""
    return ".".join(active) if active else "(none)"


def _event_name(event: Any) -> str | None:
    if event is None:
        return None
    return str(getattr(event, "id", event)) or None


_ENGINE_KWARGS = {"machine", "model", "transition", "state", "source", "target", "event_data", "trigger_data",
                  "error", "args", "previous_configuration", "new_configuration", "event"}


def _user_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in kwargs.items() if k not in _ENGINE_KWARGS}
    err = kwargs.get("error")
    if err is not None:
        out["error"] = err
    return out
