"""``resume_tool_cycle``: a job paused with the tool in the hole (a robot safety stop mid-cycle) takes the
tool out — drill stopped, clamp released, expander closed, pin drawn out, in that order — and sets the
cursor back to the nutplate hole's INSERT, or past its EXTRACT when that hole was drilled or its drilling
interrupted.  Unit test with stand-in tool units (the cycle itself runs on the fake cell in the fault
matrix, tests/faults/)."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

import pytest

from cellctl.fsm.drill_job import hole_steps
from cellctl.fsm.drilling import resume_tool_cycle
from cellctl.fsm.job import RunningJob


class _Tool:
    def __init__(self, calls: list[str], name: str):
        self.calls, self.name = calls, name
        self.health = SimpleNamespace(connected=True, fault=None)
        self.st = SimpleNamespace(expanded=True, collapsed=False, clamp_force_n=400.0, position_m=0.006)

    async def stop(self) -> None:
        self.calls.append(f"{self.name}.stop")

    def status(self):
        return self.st

    async def release(self) -> None:
        self.calls.append("mandrel.release")
        self.st = SimpleNamespace(expanded=False, collapsed=True, clamp_force_n=0.0, position_m=0.006)

    async def retract(self) -> None:
        self.calls.append("mandrel.retract")
        self.st = SimpleNamespace(expanded=False, collapsed=True, clamp_force_n=0.0, position_m=0.0)


class _Journal:
    def __init__(self, states: dict[tuple[int, int], str]):
        self.states = states

    def hole(self, workpiece: str, ref: int, side: int):
        s = self.states.get((ref, side))
        return None if s is None else {"state": s}


def _job(kind_at: str, side: int) -> RunningJob:
    r = RunningJob(plan=SimpleNamespace(job=SimpleNamespace(workpiece="w")), job_id=1, steps=[])
    r.append("scan")
    r.append("plan")
    hole_steps(r, 1, [1, -1])
    r.cursor = next(s.index for s in r.steps if s.kind == kind_at and s.side == side)
    return r


@pytest.mark.parametrize("at,side,hole_state,goes_to", [
    ("insert", 1, "planned", ("insert", 1)),  # interrupted insertion: redone
    ("clamp", 1, "inserted", ("insert", 1)),  # clamping redone from the insertion
    ("drill", 1, "needs_inspection", ("rotate", -1)),  # drilling interrupted: never again, on to the other side
    ("release", -1, "drilled", ("retract", None)),  # the last nutplate hole drilled: on to the retract
    ("clamp", -1, "planned", ("insert", -1)),
])
def test_the_tool_comes_out_first_and_the_cycle_restarts_where_it_is_safe(at, side, hole_state, goes_to):
    calls: list[str] = []
    drill, mandrel = _Tool(calls, "drill"), _Tool(calls, "mandrel")
    ctx = SimpleNamespace(tools={"drill": drill, "mandrel": mandrel}, extras={"journal": _Journal({(1, side): hole_state})},
                          log=SimpleNamespace(info=lambda *a, **k: None))
    r = _job(at, side)
    note = asyncio.run(resume_tool_cycle(ctx, r))
    assert calls == ["drill.stop", "mandrel.release", "mandrel.retract"]  # in that order, before any move
    nxt = r.steps[r.cursor]
    assert (nxt.kind, nxt.side) == goes_to, note
    assert "tool taken out" in note
