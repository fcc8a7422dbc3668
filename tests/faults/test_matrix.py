"""A fixed sample of the drilling job's fault matrix (issue 19) on the whole fake cell, one fake cell and
daemon for all of them; ``bench/faults.py`` runs every cell and writes docs/faults.md.

Each cell is scored by :func:`harness.faults.run.run_cell` against the one table of expected outcomes
(:func:`harness.faults.matrix.expected`) and the fakes' ground truth: where the cell settled, the job's
and the interrupted hole's journal states, the tool taken out of the hole, the tool rules on the true
arm and tool motion (the arm still while the tool is in the hole, the spindle only while clamped, the
expander closed before the pin is drawn out), the cell back to idle, and the job finished afterwards
with every nutplate hole drilled once and the interrupted one never again."""

from __future__ import annotations

import pytest

from harness.faults.matrix import CI_SAMPLE, find
from harness.faults.rig import FaultRig
from harness.faults.run import run_cell

pytestmark = pytest.mark.timeout(900)


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    r = FaultRig(tmp_path_factory.mktemp("fault-rig"))
    try:
        yield r
    finally:
        r.close()


@pytest.mark.parametrize("state,fault", CI_SAMPLE, ids=[f"{s}-{f}" for s, f in CI_SAMPLE])
def test_the_fault_ends_safe_and_the_cell_comes_back(rig, state, fault):
    s, f, exp = find(state, fault)
    # the job is started again after the fault only where that is the point (a restart: the next undrilled
    # hole is the one drilled); bench/faults.py does it after every cell
    again = fault.startswith("host.")
    res = run_cell(rig, s, f, exp, CI_SAMPLE.index((state, fault)), resume=again)
    print(res.as_dict())
    assert res.applicable
    assert res.passed, res.failures
    assert all(n == 1 for n in res.drilled.values()), res.drilled  # the fake's truth: none drilled twice
    if exp.hole == ("needs_inspection",):  # drilling was under way: that hole waits for the operator
        assert res.hole_state == "needs_inspection"
        if again and not exp.completes:  # the job started again only once the operator had decided on it
            assert any(w.startswith("hole inspect") for w in res.way_back), res.way_back
    if exp.tool_auto_unwound is False and not exp.completes:  # left in the hole: the operator's unwind took it out
        assert "unwind" in res.way_back, res.way_back
    if again or exp.completes:
        assert res.resumed == "completed", res.resumed
