"""The fault matrix's tables (harness.faults.matrix) agree with each other; no rig, no device."""

from __future__ import annotations

import pytest

from harness.faults.matrix import CYCLE, IMMEDIATE, WATCHDOG, NotApplicable, cells, reaction
from harness.faults.truth import drill_sample


@pytest.mark.parametrize("camera", [False, True])
def test_every_applicable_cell_has_one_bound_that_agrees_with_its_expected_outcome(camera):
    n = 0
    for state, fault, exp in cells(with_camera=camera):
        if isinstance(exp, NotApplicable):
            continue
        n += 1
        kind, why = reaction(state, fault)
        assert kind in (IMMEDIATE, WATCHDOG, CYCLE) and why, (state.name, fault.name)
        if exp.hole == ("needs_inspection", "drilled") or exp.settle == ("*",):
            # the policy lets the step finish (the fault may be seen only after it) or rides the fault
            # through: not bounded by 200 ms
            assert kind != IMMEDIATE, (state.name, fault.name, exp)
        if exp.tool_auto_unwound is None:  # seen only after a watchdog's delay
            assert kind == WATCHDOG, (state.name, fault.name, exp)
    assert n > 200


@pytest.mark.parametrize("control,fault,ordered", [(3, 0, True), (2, 0, False), (1, 0, False), (3, 1, False),
                                                   (7, 0, True)])
def test_the_spindle_run_order_is_the_run_and_enable_bits_without_a_latched_fault(control, fault, ordered):
    """A faulted unit stops its spindle by itself and refuses writes: a run bit left in its control word is
    not an order (the time to safe of a stall was measured from the daemon's next write before)."""
    s = drill_sample({"now": 1.0, "rpm": 3000.0, "feed_pos_m": 0.001, "control": control, "fault": fault})
    assert s.spindle_cmd is ordered and s.t == 1.0 and s.drill_fault == fault
