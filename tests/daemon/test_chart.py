"""The statechart's behaviour and safe exits, with a fake Arm object (unit tests of the state machine)."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from cellctl.drivers.arm import ArmFault
from cellctl.fsm.chart import SAFE_EXITS, CellChart
from cellctl.fsm.controller import CellController, InvalidParams, Refused
from cellctl.journal import Journal

from .conftest import HOME, motion_job, until
from .fake_arm import FakeArm


def steps(ctl: CellController, job_id: int) -> list[tuple[str, str]]:
    return [(s["kind"], s["outcome"]) for s in ctl.journal.job(job_id)["steps"]]


async def test_every_state_declares_a_safe_exit(cell):
    ctl = await cell()
    assert ctl.chart is not None
    for sid in ctl.chart.states_map:
        assert sid in SAFE_EXITS, f"state {sid} has no SAFE_EXITS entry"
        assert callable(getattr(ctl, f"on_exit_{sid}", None)), f"controller lacks on_exit_{sid} (its safe exit)"


async def test_motion_job_runs_to_the_end_and_is_journalled(cell):
    ctl = await cell()
    res = await ctl.command("start", {"job": motion_job(3)})
    job_id = res["job_id"]
    await until(lambda: ctl.state == "idle", 5.0, "job end")
    rec = ctl.journal.job(job_id)
    assert rec["status"] == "completed"
    assert steps(ctl, job_id) == [("move", "done"), ("dwell", "done")] * 3
    assert rec["last_finished_step"] == 5
    last_target = rec["steps"][-2]["params"]["q"]
    np.testing.assert_allclose(ctl.arm.state.q, last_target, atol=1e-9)
    assert rec["steps"][0]["measured"]["joint_error_rad"] < 1e-6
    def journalled() -> set[tuple[str, str]]:
        return {(t["source"], t["target"]) for t in ctl.journal.transitions() if t["job_id"] == job_id}

    # the state reads idle as soon as it is entered; the transition's journal row follows in the same step
    await until(lambda: ("job", "idle") in journalled(), 2.0, "the job's last transition in the journal")
    assert {("idle", "job"), ("next_step", "moving"), ("moving", "next_step"), ("next_step", "completed")} <= journalled()


async def test_pause_holds_now_and_resume_redoes_the_interrupted_move(cell):
    arm = FakeArm(HOME, speed=0.5)
    ctl = await cell(arm=arm)
    job_id = (await ctl.command("start", {"job": motion_job(1, delta=0.2)}))["job_id"]
    await until(lambda: arm.moving, 2.0, "motion")
    res = await ctl.command("pause", {})
    assert res["state"] == "paused"
    assert not arm.moving and arm.stops >= 1  # the safe exit of 'moving' ran before pause returned
    q_held = arm.q.copy()
    await asyncio.sleep(0.05)
    np.testing.assert_array_equal(arm.q, q_held)
    assert ctl.journal.job(job_id)["status"] == "paused"
    await ctl.command("resume", {})
    await until(lambda: ctl.state == "idle", 5.0, "job end")
    assert steps(ctl, job_id) == [("move", "interrupted"), ("move", "done"), ("dwell", "done")]
    assert ctl.journal.job(job_id)["status"] == "completed"


async def test_stop_finishes_the_current_step_then_ends_stopped(cell):
    arm = FakeArm(HOME, speed=1.0)
    ctl = await cell(arm=arm)
    job_id = (await ctl.command("start", {"job": motion_job(3, delta=0.1)}))["job_id"]
    await until(lambda: arm.moving, 2.0, "motion")
    res = await ctl.command("stop", {})
    assert res["state"].startswith("job") and "note" in res
    await until(lambda: ctl.state == "idle", 5.0, "stopped")
    rec = ctl.journal.job(job_id)
    assert rec["status"] == "stopped"
    assert steps(ctl, job_id) == [("move", "done")]  # the move finished, nothing after it started
    np.testing.assert_allclose(arm.q, rec["steps"][0]["params"]["q"], atol=1e-9)


async def test_abort_stops_the_arm_now(cell):
    arm = FakeArm(HOME, speed=0.5)
    ctl = await cell(arm=arm)
    job_id = (await ctl.command("start", {"job": motion_job(2, delta=0.3)}))["job_id"]
    await until(lambda: arm.moving, 2.0, "motion")
    await ctl.command("abort", {})
    assert not arm.moving and arm.stops >= 1
    await until(lambda: ctl.state == "idle", 3.0, "idle")
    assert ctl.journal.job(job_id)["status"] == "aborted"
    assert steps(ctl, job_id) == [("move", "aborted")]


async def test_protective_stop_suspends_and_resume_waits_until_it_is_cleared(cell):
    arm = FakeArm(HOME, speed=0.5)
    ctl = await cell(arm=arm)
    job_id = (await ctl.command("start", {"job": motion_job(1, delta=0.2)}))["job_id"]
    await until(lambda: arm.moving, 2.0, "motion")
    arm.protective_stop(True)
    await until(lambda: ctl.state == "paused", 2.0, "paused by the protective stop")
    assert "protective stop" in ctl.status()["reason"]
    with pytest.raises(Refused) as exc:
        await ctl.command("resume", {})
    assert "protective stop" in exc.value.reason and exc.value.state == "paused"
    await asyncio.sleep(0.1)
    assert ctl.state == "paused" and arm.safety_status_bits  # the daemon never cleared it itself
    arm.protective_stop(False)
    await until(lambda: ctl.cause_cleared(), 2.0, "cause cleared")
    await ctl.command("resume", {})
    await until(lambda: ctl.state == "idle", 5.0, "job end")
    assert ctl.journal.job(job_id)["status"] == "completed"


async def test_device_fault_mid_job_runs_the_safe_exit_and_reset_waits_for_the_cause(cell):
    arm = FakeArm(HOME, speed=0.5)
    ctl = await cell(arm=arm)
    job_id = (await ctl.command("start", {"job": motion_job(1, delta=0.3)}))["job_id"]
    await until(lambda: arm.moving, 2.0, "motion")
    arm.link_fault("RTDE: no state for 0.1 s")
    await until(lambda: ctl.state == "fault", 2.0, "fault")
    assert "no state" in ctl.status()["reason"]
    assert not arm.moving
    rec = ctl.journal.job(job_id)
    assert rec["status"] == "failed" and rec["faults"]
    assert steps(ctl, job_id) == [("move", "failed")]
    with pytest.raises(Refused):
        await ctl.command("reset", {})
    arm.health.fault = None
    await ctl.command("reset", {})
    assert ctl.state == "idle"


async def test_a_crash_in_a_callback_becomes_a_fault(cell, monkeypatch):
    arm = FakeArm(HOME, speed=0.5)
    ctl = await cell(arm=arm)

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(ctl.journal, "start_step", broken)
    await ctl.command("start", {"job": motion_job(1)})
    await until(lambda: ctl.state == "fault", 2.0, "fault")
    assert "disk full" in ctl.status()["reason"]
    assert not arm.moving


async def test_missing_device_leaves_fault_with_reason_and_reset_reconnects(cell):
    arm = FakeArm(HOME)
    arm.connect_error = ArmFault("arm: connection refused by 127.0.0.2:30004")
    ctl = await cell(arm=arm, wait_idle=False)
    await until(lambda: ctl.state == "fault", 2.0, "fault")
    assert "connection refused" in ctl.status()["reason"]
    assert ctl.status()["allowed"] == ["reset"]
    arm.connect_error = None
    await ctl.command("reset", {})
    await until(lambda: ctl.state == "idle", 2.0, "idle after reconnect")


async def test_hanging_connect_times_out_into_fault(cell):
    arm = FakeArm(HOME)
    arm.connect_hangs = True
    ctl = await cell(arm=arm, wait_idle=False, connect_timeout_s=0.2)
    await until(lambda: ctl.state == "fault", 4.0, "fault")
    assert "timed out" in ctl.status()["reason"]


async def test_commands_refused_outside_their_states_say_what_is_allowed(cell):
    ctl = await cell()
    with pytest.raises(Refused) as exc:
        await ctl.command("resume", {})
    assert exc.value.state == "idle" and "start" in exc.value.allowed and "resume" not in exc.value.allowed


async def test_bad_job_is_invalid_params_with_the_field(cell):
    ctl = await cell()
    job = motion_job(2)
    job["waypoints"][1]["joints"][2] = 9.0
    with pytest.raises(InvalidParams) as exc:
        await ctl.command("start", {"job": job})
    assert exc.value.field == "job.waypoints[1].joints[2]"
    with pytest.raises(InvalidParams) as exc:
        await ctl.command("start", {"job": {"name": "x", "waypoints": [{"joints": [0, 0]}]}})
    assert "waypoints[0].joints" in exc.value.field
    assert ctl.state == "idle"


async def test_home_moves_to_home_and_abort_interrupts_it(cell):
    q0 = list(HOME)
    q0[0] = 0.5
    arm = FakeArm(q0, speed=1.0)
    ctl = await cell(arm=arm)
    await ctl.command("home", {})
    await until(lambda: ctl.state == "idle", 3.0, "homed")
    np.testing.assert_allclose(arm.q, HOME, atol=1e-9)
    arm.q = np.array(q0)
    await ctl.command("home", {})
    await until(lambda: arm.moving, 2.0, "homing motion")
    await ctl.command("abort", {})
    assert not arm.moving
    await until(lambda: ctl.state == "idle", 3.0, "idle")


async def test_restart_after_a_crash_marks_the_job_interrupted_and_does_not_move(tmp_path, cell):
    j = Journal(tmp_path / "crash.sqlite")
    job_id = j.create_job("left running", "motion", {"name": "left running"}, 4)
    s0 = j.start_step(job_id, 0, "move", {"waypoint": 0})
    j.finish_step(s0, "done", {})
    j.start_step(job_id, 1, "dwell", {"waypoint": 0})
    arm = FakeArm(HOME)
    ctl = await cell(arm=arm, journal=j)
    rec = j.job(job_id)
    assert rec["status"] == "interrupted" and rec["last_finished_step"] == 0
    assert [s["outcome"] for s in rec["steps"]] == ["done", "interrupted"]
    assert ctl.status()["recovered"][0]["job_id"] == job_id
    assert ctl.state == "idle" and "servo_to" not in arm.calls and "move_joints" not in arm.calls


def test_the_chart_can_be_drawn():
    from statemachine.contrib.diagram import MermaidGraphMachine

    text = MermaidGraphMachine(CellChart)()
    assert "state \"Job\" as job {" in text and "paused --> job : Resume [cause_cleared]" in text


def test_cartesian_waypoints_are_solved_from_the_previous_joints(robot_profile):
    from cellctl.fsm.job import JobError, load_job, plan_motion_job
    from cellctl.foundation.kinematics import UrKinematics

    from .conftest import REPO

    kin = UrKinematics(robot_profile)
    job = load_job(REPO / "config" / "jobs" / "commissioning.yaml")
    plan = plan_motion_job(job, robot_profile, np.array(HOME), kin)
    moves = [s for s in plan.steps if s.kind == "move"]
    assert len(moves) == len(job.waypoints)
    np.testing.assert_allclose(kin.fk(moves[2].q), job.waypoints[2].pose.matrix, atol=1e-6)
    far = job.model_copy(update={"waypoints": [job.waypoints[0].model_copy(
        update={"joints": None, "pose": job.waypoints[2].pose.model_copy(update={"translation": [3.0, 0.0, 0.5]})})]})
    with pytest.raises(JobError) as exc:
        plan_motion_job(far, robot_profile, np.array(HOME), kin)
    assert exc.value.issues[0].path == "waypoints[0].pose"


def test_the_diagram_in_the_docs_is_the_current_chart():
    from cellctl.fsm.diagram import chart_mermaid

    from .conftest import REPO

    doc = (REPO / "docs" / "daemon.md").read_text()
    assert chart_mermaid().strip() in doc, "docs/daemon.md: regenerate with python -m cellctl.fsm.diagram"


@pytest.mark.parametrize("bits, mode, words", [
    (0, 1, None), (0, 2, None),  # normal, reduced
    (1 << 2, 3, "protective stop"), (1 << 7, 7, "emergency stop"), (1 << 8, 6, "emergency stop"),
    (0, 5, "safeguard stop"), (0, 9, "safety fault"),
])
def test_safety_stops_seen_on_the_state_stream(bits, mode, words):
    from cellctl.drivers.arm import ArmState
    from cellctl.fsm.controller import arm_stop_reason

    st = ArmState(q=np.zeros(6), qd=np.zeros(6), B_T_E=np.eye(4), tcp_force=np.zeros(6), robot_mode=7,
                  safety_mode=mode, safety_status_bits=bits, program_running=True, controller_time=0.0, host_time=0.0)
    reason = arm_stop_reason(st)
    assert (reason is None) if words is None else (words in reason)


async def test_an_emergency_stop_suspends_the_job_too(cell):
    arm = FakeArm(HOME, speed=0.5)
    ctl = await cell(arm=arm)
    await ctl.command("start", {"job": motion_job(1, delta=0.2)})
    await until(lambda: arm.moving, 2.0, "motion")
    arm.safety_status_bits, arm.safety_mode = 1 << 7, 7
    await until(lambda: ctl.state == "paused", 2.0, "paused")
    # the step's refused command may pause the job before the state stream shows which stop it was
    await until(lambda: "emergency stop" in (ctl.status()["reason"] or ""), 2.0, "the stop named")
    assert not arm.moving


class _StoppedByItsController(FakeArm):
    """A controller that stopped the arm by itself: only the state stream shows the stop, and the move under
    way, cancelled by the pause, ends with the controller's refusal (the fault matrix's homing × e-stop)."""

    def _check(self) -> None:
        if self.health.fault:
            raise ArmFault(self.health.fault)

    def protective_stop(self, on: bool = True) -> None:
        self.safety_status_bits, self.safety_mode = ((1 << 2), 3) if on else (0, 1)

    async def _move(self, target, speed) -> None:
        try:
            await super()._move(target, speed)
        except asyncio.CancelledError:
            raise ArmFault("arm: move_joints was not accepted by the controller") from None


async def test_a_step_that_raises_while_a_safety_stop_cancels_it_leaves_the_job_paused(cell):
    arm = _StoppedByItsController(HOME, speed=0.5)
    ctl = await cell(arm=arm)
    job_id = (await ctl.command("start", {"job": motion_job(1, delta=0.2)}))["job_id"]
    await until(lambda: arm.moving, 2.0, "motion")
    task = ctl._step_task
    arm.protective_stop(True)
    await until(lambda: ctl.state == "paused", 2.0, "paused by the state stream")
    await until(lambda: task is not None and task.done(), 2.0, "the cancelled step ended")
    assert isinstance(task.exception(), ArmFault)  # what it raised on its way out
    await asyncio.sleep(0)  # its done-callback has run
    assert ctl.state == "paused", ctl.status()["reason"]
    assert not ctl.journal.job(job_id)["faults"]
    arm.protective_stop(False)
    await until(lambda: ctl.cause_cleared(), 2.0, "cause cleared")
    await ctl.command("resume", {})
    await until(lambda: ctl.state == "idle", 5.0, "job end")
    assert ctl.journal.job(job_id)["status"] == "completed"


async def test_a_steps_failure_queued_behind_a_safety_stop_is_stale_but_a_device_fault_is_not(cell):
    """The order the matrix's homing × e-stop found: the state stream's stop and the step's refused move are
    sent in the same instant; the chart takes the stop first (paused), then the step's failure, whose state
    was left — ignored.  A fault of the supervision (no step token) still faults the paused cell."""
    arm = FakeArm(HOME, speed=0.5)
    ctl = await cell(arm=arm)
    job_id = (await ctl.command("start", {"job": motion_job(1, delta=0.2)}))["job_id"]
    await until(lambda: arm.moving, 2.0, "motion")
    token = ctl._step_token
    ctl.send("protective_stop", reason="robot emergency stop (safety_mode 7)")
    ctl.send("fault_detected", device="arm", reason="arm: move_joints was not accepted", token=token)
    await until(lambda: ctl.state == "paused", 2.0, "paused")
    await until(lambda: not [t for t in ctl._tasks if t.get_name().startswith("send-")], 2.0, "events taken")
    assert ctl.state == "paused" and not ctl.journal.job(job_id)["faults"]
    ctl.send("fault_detected", device="arm", reason="RTDE link: no state for 3 s")
    await until(lambda: ctl.state == "fault", 2.0, "a device fault while paused")


# -- the drilling job's hole sub-machine: safe points and safe exits, with fake step classes -----------------

class _Tool:
    """A fake tool state read by the controller's interlock guard (engaged = the mandrel in the hole)."""

    def __init__(self):
        self.is_engaged = False
        self.calls: list[str] = []
        self.refusals = 0

    def engaged(self) -> bool:
        return self.is_engaged

    def tool_state(self):
        return ("extended" if self.is_engaged else "free"), ""


def _hole_kinds(tool: _Tool, gate: asyncio.Event):
    from cellctl.fsm.steps import MOTION_STEPS, StepBehaviour, StepKinds

    def make(kind_: str, state_: str, safe: bool, engage: bool | None, wait: bool = False):
        class FakeStep(StepBehaviour):
            kind, state, safe_point = kind_, state_, safe

            async def run(self) -> None:
                tool.calls.append(f"run {kind_}")
                if wait:
                    await gate.wait()
                await asyncio.sleep(0.02)
                if engage is not None:
                    tool.is_engaged = engage
                self.measured = {"fake": kind_}

            async def safe_exit(self, interrupted: bool) -> None:
                if interrupted:
                    tool.calls.append(f"safe exit {kind_}")

        return FakeStep

    return MOTION_STEPS.merged(StepKinds([
        make("approach", "approaching", True, None), make("insert", "inserting", False, True),
        make("clamp", "clamping", False, None, wait=True), make("drill", "drilling", False, None, wait=True),
        make("release", "releasing", False, None), make("extract", "extracting", False, False),
        make("retract", "retracting", True, None)]))


def _fake_drill_plan(job, controller, source):
    from cellctl.fsm.job import JobPlan, Step

    kinds = ["approach", "insert", "clamp", "drill", "release", "extract", "retract"]
    return JobPlan(job, tuple(Step(i, k, hole=0) for i, k in enumerate(kinds)), source, {})


async def _hole_cell(tmp_path, robot_profile, tool, gate, unwind=None):
    from cellctl.fsm.controller import ControllerSettings

    arm = FakeArm(HOME)
    extras = {"unwind_tool": unwind} if unwind else {}
    ctl = CellController(arm, Journal(tmp_path / "j.sqlite"), ControllerSettings(home_q=tuple(HOME), safe_stop_s=1.0),
                         profile=robot_profile, step_kinds=_hole_kinds(tool, gate),
                         job_planners={"drill": _fake_drill_plan}, interlock=tool, extras=extras)
    await ctl.start()
    await until(lambda: ctl.state == "idle", 3.0, "idle")
    return ctl


DRILL_SPEC = {"name": "unit drill", "kind": "drill", "workpiece": "w1", "scan": {"method": "nominal"},
              "nominal": {"B_T_W": {"translation": [0, 0, 0], "rotation": [0, 0, 0]}, "holes": [{"x": 0, "y": 0}]}}


async def test_pause_in_a_hole_is_taken_only_once_the_tool_is_out(tmp_path, robot_profile):
    tool, gate = _Tool(), asyncio.Event()
    ctl = await _hole_cell(tmp_path, robot_profile, tool, gate)
    try:
        job_id = (await ctl.command("start", {"job": DRILL_SPEC}))["job_id"]
        await until(lambda: ctl.state == "job.hole.clamping", 3.0, "clamping")
        res = await ctl.command("pause", {})
        assert "not a safe point" in res["note"] and res["state"] == "job.hole.clamping"  # deferred, not taken
        gate.set()
        await until(lambda: ctl.state == "paused", 5.0, "paused at the next safe point")
        done = [s["kind"] for s in ctl.journal.job(job_id)["steps"] if s["outcome"] == "done"]
        assert done == ["approach", "insert", "clamp", "drill", "release", "extract"]  # out of the hole first
        assert not tool.is_engaged and not any(c.startswith("safe exit") for c in tool.calls)
        await ctl.command("resume", {})
        await until(lambda: ctl.state == "idle", 5.0, "job end")
        assert ctl.journal.job(job_id)["status"] == "completed"
    finally:
        await ctl.close(timeout=2.0)
        ctl.journal.close()


async def test_abort_while_drilling_runs_the_drill_exit_then_takes_the_tool_out_before_the_arm(tmp_path, robot_profile):
    tool, gate = _Tool(), asyncio.Event()

    async def unwind(ctx, why):
        tool.calls.append(f"unwind ({why})")
        tool.is_engaged = False

    ctl = await _hole_cell(tmp_path, robot_profile, tool, gate, unwind)
    try:
        job_id = (await ctl.command("start", {"job": DRILL_SPEC}))["job_id"]
        await until(lambda: ctl.state == "job.hole.clamping", 3.0, "clamping")
        gate.set()
        await until(lambda: ctl.state == "job.hole.drilling", 3.0, "drilling")
        gate.clear()
        await until(lambda: "run drill" in tool.calls, 3.0, "the drill step runs")
        stops_before = ctl.arm.stops
        await ctl.command("abort", {"reason": "unit test"})
        await until(lambda: ctl.state == "idle", 5.0, "idle after the abort")
        i_exit, i_unwind = tool.calls.index("safe exit drill"), tool.calls.index("unwind (stopping)")
        assert i_exit < i_unwind  # the spindle/feed exit first, then release and extract
        assert ctl.arm.stops > stops_before  # and only then the arm is stopped (it stood still in the hole)
        rec = ctl.journal.job(job_id)
        assert rec["status"] == "aborted" and rec["steps"][-1]["kind"] == "drill" and rec["steps"][-1]["outcome"] == "aborted"
    finally:
        await ctl.close(timeout=2.0)
        ctl.journal.close()
