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

__all__ = ["CellChart", "ChartHooks", "SAFE_EXITS", "OPERATOR_COMMANDS", "leaf_name"]

#: What leaving each state does to make the cell safe, whatever the reason it is left for.
SAFE_EXITS: dict[str, str] = {
    "starting": "cancel the pending device connections",
    "idle": "nothing moves in idle",
    "homing": "cancel the move and decelerate the arm to a stop",
    "job": "close the job's open step (its outcome is journalled)",
    "next_step": "nothing runs at the checkpoint",
    "moving": "cancel the servo stream and decelerate the arm to a stop",
    "dwelling": "cancel the dwell timer (the arm is already holding)",
    "completed": "nothing (the job is done)",
    "paused": "nothing moves while paused",
    "stopping": "wait for the arm to stand still",
    "fault": "nothing moves in fault",
}

OPERATOR_COMMANDS = ("start", "pause", "resume", "stop", "abort", "reset", "home")


class ChartHooks(Protocol):
    """What the chart asks of its controller (all quick: long work runs in the controller's tasks)."""

    def next_step_kind(self) -> str | None: ...
    def hold_requested(self) -> bool: ...
    def stop_requested(self) -> bool: ...
    def step_is_current(self, token: int | None) -> bool: ...
    def cause_cleared(self) -> bool: ...
    def needs_reconnect(self) -> bool: ...
    def on_state_entered(self, state: str, event: str | None, kwargs: dict[str, Any]) -> None: ...
    async def on_state_exited(self, state: str, event: str | None) -> None: ...
    def on_transition(self, source: str, target: str, event: str | None, kwargs: dict[str, Any]) -> None: ...
    def begin_job(self, kwargs: dict[str, Any]) -> None: ...
    def step_finished(self, kwargs: dict[str, Any]) -> None: ...
    def request_stop(self) -> None: ...
    def set_outcome(self, outcome: str, reason: str | None) -> None: ...


class CellChart(StateChart):
    """The cell's states, events and guards; all actions are delegated to ``hooks``."""

    allow_event_without_transition = True  # stale internal events (an old step's completion) are ignored
    catch_errors_as_events = True  # a crash in any callback becomes error.execution → fault

    starting = State("Starting", initial=True)
    idle = State("Idle")
    homing = State("Homing")

    class job(State.Compound):
        next_step = State("Next step", initial=True)
        moving = State("Moving")
        dwelling = State("Dwelling")
        completed = State("Completed", final=True)

        # the checkpoint: dispatch the step at the cursor (eventless transitions)
        next_step.to(moving, cond="next_is_move", unless="holding")
        next_step.to(dwelling, cond="next_is_dwell", unless="holding")
        next_step.to(completed, cond="no_steps_left", unless="holding")
        step_done = (moving.to(next_step, cond="step_is_current", on="finish_step")
                     | dwelling.to(next_step, cond="step_is_current", on="finish_step"))

    paused = State("Paused")
    stopping = State("Stopping")
    fault = State("Fault")

    # a requested pause or stop is taken at the checkpoint
    job.next_step.to(paused, cond="hold_requested")
    job.next_step.to(stopping, cond="stop_requested", on="outcome_stopped")

    devices_ready = starting.to(idle)
    start = idle.to(job, on="begin_job")
    home = idle.to(homing)
    homed = homing.to(idle)
    done_state_job = job.to(idle, on="outcome_completed")
    pause = job.to(paused)
    resume = paused.to(job, cond="cause_cleared")
    stop = (job.to(None, on="request_stop") | paused.to(stopping, on="outcome_stopped")
            | homing.to(stopping))
    abort = (job.to(stopping, on="outcome_aborted") | paused.to(stopping, on="outcome_aborted")
             | homing.to(stopping))
    protective_stop = job.to(paused) | homing.to(idle)
    stopped = stopping.to(idle)
    reset = fault.to(idle, cond="cause_cleared") | fault.to(starting, cond="needs_reconnect")
    fault_detected = (starting.to(fault) | idle.to(fault) | homing.to(fault) | job.to(fault)
                      | paused.to(fault) | stopping.to(fault) | fault.to(None))
    error_execution = (starting.to(fault) | idle.to(fault) | homing.to(fault) | job.to(fault)
                       | paused.to(fault) | stopping.to(fault) | fault.to(None))

    def __init__(self, hooks: ChartHooks):
        self.hooks = hooks
        super().__init__()

    # -- guards ----------------------------------------------------------------------------------------
    def next_is_move(self) -> bool:
        return self.hooks.next_step_kind() == "move"

    def next_is_dwell(self) -> bool:
        return self.hooks.next_step_kind() == "dwell"

    def no_steps_left(self) -> bool:
        return self.hooks.next_step_kind() is None

    def hold_requested(self) -> bool:
        return self.hooks.hold_requested() and not self.hooks.stop_requested()

    def stop_requested(self) -> bool:
        return self.hooks.stop_requested()

    def holding(self) -> bool:
        return self.hooks.hold_requested() or self.hooks.stop_requested()

    def step_is_current(self, token: int | None = None) -> bool:
        return self.hooks.step_is_current(token)

    def cause_cleared(self) -> bool:
        return self.hooks.cause_cleared()

    def needs_reconnect(self) -> bool:
        return self.hooks.needs_reconnect()

    # -- actions ---------------------------------------------------------------------------------------
    def begin_job(self, **kwargs: Any) -> None:
        self.hooks.begin_job(kwargs)

    def finish_step(self, **kwargs: Any) -> None:
        self.hooks.step_finished(kwargs)

    def request_stop(self) -> None:
        self.hooks.request_stop()

    def outcome_completed(self) -> None:
        self.hooks.set_outcome("completed", None)

    def outcome_stopped(self) -> None:
        self.hooks.set_outcome("stopped", "operator stop")

    def outcome_aborted(self, reason: str | None = None) -> None:
        self.hooks.set_outcome("aborted", reason or "operator abort")

    # -- generic callbacks (every state, every transition) ---------------------------------------------
    def on_enter_state(self, state: State, event: Any = None, **kwargs: Any) -> None:
        self.hooks.on_state_entered(state.id, _event_name(event), _user_kwargs(kwargs))

    async def on_exit_state(self, state: State, event: Any = None) -> None:
        await self.hooks.on_state_exited(state.id, _event_name(event))

    def after_transition(self, source: State, target: State | None = None, event: Any = None,
                         **kwargs: Any) -> None:
        if target is not None:
            self.hooks.on_transition(source.id, target.id, _event_name(event), _user_kwargs(kwargs))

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
