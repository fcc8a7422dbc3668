"""The drilling job end to end on the fake cell (fake UR controller over RTDE, the drill unit on a Modbus
RTU pty, the mandrel unit over CANopen/socketcand), scored with the drill fake's ground truth — where
each nutplate hole was really drilled — which the daemon never sees.

What the job used: SCAN is the configured nominal plate model (``scan.method: nominal``, labelled so in
the journal), ALIGN is not done (no camera device in the daemon yet): these figures measure the arm, the
tool and the hand-eye calibration, not the perception.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from harness.demo import LOADED_HOST, DrillCell, free_port, table3, watch_job
from fakes.ur.addresses import free_loopback_host

REPO = Path(__file__).resolve().parents[2]
JOB = REPO / "config" / "jobs" / "drill-plate.yaml"

pytestmark = pytest.mark.timeout(600)



@pytest.fixture
def drill_cell(tmp_path):
    cell = DrillCell(tmp_path, host=free_loopback_host(), can_port=free_port(), overrides=LOADED_HOST)
    try:
        cell.ready = json.loads(cell.wait_ready())
        cell.start_daemon(timeout=90.0)
        yield cell
    finally:
        cell.stop()


def test_a_full_job_drills_both_nutplate_holes_of_two_reference_holes_once(drill_cell, tmp_path):
    d = drill_cell.daemon
    log = open(tmp_path / "progress.txt", "w")
    rec = watch_job(d, JOB, out=log)
    assert rec["status"] == "completed", (rec["status"], rec["reason"], rec["faults"])
    kinds = [s["kind"] for s in rec["steps"]]
    assert kinds[:2] == ["scan", "plan"] and kinds[-1] == "return_home"
    assert kinds.count("drill") == 4 and kinds.count("rotate") == 2 and kinds.count("retract") == 2
    plan = next(s for s in rec["steps"] if s["kind"] == "plan")["measured"]
    assert plan["source"] == "nominal plate model (no perception)"  # said plainly in the journal
    approach = [s["measured"] for s in rec["steps"] if s["kind"] == "approach"]
    assert all(m["method"].startswith("PBVS") and m["position_error_m"] < 1e-3 for m in approach), approach
    align = [s["measured"] for s in rec["steps"] if s["kind"] == "align"]
    assert all(m["aligned"] is False and m["reason"] for m in align)
    # measured forces: the pressure foot from the arm's wrench, the clamp from the load cell
    for m in (s["measured"] for s in rec["steps"] if s["kind"] == "clamp"):
        # the F/T bias (up to 4 N) plus the push's stop latency: 2e4 N/m × 5 mm/s × 60 ms on a loaded host
        assert abs(m["pressure_foot_force_n"] - m["pressure_foot_target_n"]) < 10.0, m
        assert abs(m["clamp_force_n"] - 400.0) <= 10.0, m
    for m in (s["measured"] for s in rec["steps"] if s["kind"] == "drill"):
        assert m["breakthrough"] and m["peak_thrust_n"] > 20.0, m
    with d.client() as c:
        holes = c.call("holes", {"workpiece": "sim-plate-0001"})["holes"]
    by = {(h["ref"], h["side"]): h for h in holes}
    for ref in (0, 1):
        assert by[(ref, 0)]["state"] == "drilled"
        assert by[(ref, 0)]["measured"]["clamp_force_n"] > 350
        for side in (1, -1):
            assert by[(ref, side)]["state"] == "drilled", by[(ref, side)]
    # the ground truth: each of the four nutplate holes drilled once, where it was meant to be
    truth = drill_cell.ground_truth()
    assert sorted((r["ref_hole"], r["nutplate"]) for r in truth) == [(0, "+x"), (0, "-x"), (1, "+x"), (1, "-x")]
    t = table3(truth)
    print(f"drilled-hole true position error (nominal plan, no IBVS; fake arm noise on): n={t['n']} "
          f"mean {t['mean_mm']:.3f} mm max {t['max_mm']:.3f} mm σ {t['std_mm']:.3f} mm")
    assert t["max_mm"] < 0.375  # within the split pin's capture range: the insertion found the holes

    # the same job again: every nutplate hole is drilled already — nothing is drilled twice
    rec2 = watch_job(d, JOB, out=log)
    assert rec2["status"] == "completed"
    plan2 = next(s for s in rec2["steps"] if s["kind"] == "plan")["measured"]
    assert plan2["order"] == [] and {s["ref"] for s in plan2["skipped"]} == {0, 1}
    assert all("never drilled twice" in s["reason"] for s in plan2["skipped"])
    assert len(drill_cell.ground_truth()) == 4
    # the daemon wrote each job's report from the journal (docs/report.md): the drill curves of the real
    # cycles, each breakthrough where the unit saw it (never the last cycle's latched flag at 0 mm)
    report = tmp_path / "reports" / f"job-{rec['id']}" / "report.json"
    deadline = time.monotonic() + 120
    while not report.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    doc = json.loads(report.read_text())
    assert doc["job"]["status"] == "completed" and doc["scan"]["nominal"]
    cycles = [n["drill"] for h in doc["reference_holes"] for n in h["nutplates"]]
    assert len(cycles) == 4 and all(c["curve"] and c["breakthrough_depth_m"] > 0.003 for c in cycles), cycles
