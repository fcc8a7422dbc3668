"""UrArm faults against the fake controller: protective stop, frozen controller, dropped link, second client."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from cellctl.drivers.arm import ArmFault, ProtectiveStop
from cellctl.drivers.base import CommandRefused
from cellctl.drivers.ur_arm import UrArm

from .conftest import robot_config

pytestmark = pytest.mark.timeout(90)


class LoopLag:
    """How late the event loop wakes up from 5 ms sleeps while it runs (samples in seconds).

    The bound is on the 99th percentile (≤ 20 ms) plus a hard cap on any single stall (≤ 100 ms): on this
    machine (2 cores shared by several test runs) the scheduler alone delays a process by 10–25 ms now and
    then, while a loop blocked by ur_rtde would stall for the whole hang (seconds)."""

    def __init__(self) -> None:
        self.samples: list[float] = []
        self.task = asyncio.create_task(self._run())

    async def _run(self) -> None:
        while True:
            t = time.monotonic()
            await asyncio.sleep(0.005)
            self.samples.append(time.monotonic() - t - 0.005)

    async def stop(self) -> tuple[float, float]:
        """(p99, max) lag in seconds."""
        self.task.cancel()
        try:
            await self.task
        except asyncio.CancelledError:
            pass
        lags = np.array(self.samples)
        return float(np.percentile(lags, 99)), float(lags.max())


async def test_protective_stop_mid_move_refuses_commands_until_unlocked_after_5_s(fake_ur):
    arm = UrArm(robot_config(fake_ur))
    await arm.connect(15.0)
    try:
        target = arm.state.q + np.array([1.2, 0, 0, 0, 0, 0])
        move = asyncio.create_task(arm.move_joints(target, speed=0.6, acceleration=1.0))
        await arm.wait_state(lambda s: abs(s.qd[0]) > 0.2, 5.0)
        t_stop = time.monotonic()
        fake_ur.hooks.call("protective_stop", reason="test: collision")
        with pytest.raises(ProtectiveStop, match="protective stop"):
            await move
        st = await arm.wait_state(lambda s: np.max(np.abs(s.qd)) < 1e-4, 2.0)
        assert st.protective_stop and st.safety_mode == 3
        with pytest.raises(ProtectiveStop, match="commands are refused until it is cleared"):
            await arm.move_joints(target)
        with pytest.raises(CommandRefused, match="refused by the controller"):
            await arm.unlock_protective_stop()  # within 5 s: the controller refuses
        while True:  # poll the unlock with a deadline; it must not succeed before 5 s
            try:
                await arm.unlock_protective_stop()
                break
            except CommandRefused:
                assert time.monotonic() - t_stop < 7.0
                await asyncio.sleep(0.25)
        assert time.monotonic() - t_stop >= 5.0
        assert not arm.state.protective_stop and arm.state.program_running
        await arm.move_joints(target, speed=1.0, acceleration=2.0)
        assert np.max(np.abs(arm.state.q - target)) < 1e-4
    finally:
        await arm.close()


async def test_frozen_controller_is_detected_within_the_watchdog_time_and_recovered(fake_ur):
    arm = UrArm(robot_config(fake_ur, state_timeout_s=0.1, reconnect_backoff_s=[0.2, 0.5]))
    await arm.connect(15.0)
    lag = LoopLag()
    try:
        await arm.wait_state(lambda s: True, 1.0)
        fake_ur.hooks.call("freeze", on=True)
        t0 = time.monotonic()
        while arm.health.fault is None:
            assert time.monotonic() - t0 < 1.0, "the frozen controller was not detected"
            await asyncio.sleep(0.005)
        detected = time.monotonic() - t0
        assert "no RTDE state" in arm.health.fault
        assert detected < 0.1 + 0.05  # the watchdog time plus its polling and one state period
        with pytest.raises(ArmFault, match="no RTDE state"):
            await arm.move_joints(arm.state.q)
        await asyncio.sleep(0.5)  # reconnect attempts hang against the frozen controller, the loop does not
        p99, worst = await lag.stop()
        assert p99 <= 0.020 and worst <= 0.100, f"event loop lag p99 {p99 * 1e3:.1f} ms, max {worst * 1e3:.1f} ms"
        print(f"loop lag while frozen: p99 {p99 * 1e3:.1f} ms, max {worst * 1e3:.1f} ms, detected in {detected * 1e3:.0f} ms")
        fake_ur.hooks.call("freeze", on=False)
        t1 = time.monotonic()
        while not arm.health.connected:
            assert time.monotonic() - t1 < 20.0, f"not recovered: {arm.health.as_dict()}"
            await asyncio.sleep(0.05)
        assert arm.health.fault is None and arm.health.counters["reconnects"] >= 1
        q = arm.state.q + np.array([0.1, 0, 0, 0, 0, 0])
        await arm.move_joints(q)
        assert np.max(np.abs(arm.state.q - q)) < 1e-4
    finally:
        if not lag.task.done():
            await lag.stop()
        await arm.close()


async def test_dropped_connection_is_detected_and_recovered(fake_ur):
    arm = UrArm(robot_config(fake_ur, reconnect_backoff_s=[0.2, 0.5]))
    await arm.connect(15.0)
    try:
        fake_ur.hooks.call("drop")
        t0 = time.monotonic()
        while arm.health.fault is None:
            assert time.monotonic() - t0 < 3.0, "the dropped connection was not detected"
            await asyncio.sleep(0.01)
        while not arm.health.connected:
            assert time.monotonic() - t0 < 20.0, f"not recovered: {arm.health.as_dict()}"
            await asyncio.sleep(0.05)
        q = arm.state.q + np.array([0.0, 0.1, 0, 0, 0, 0])
        await arm.move_joints(q)
        assert np.max(np.abs(arm.state.q - q)) < 1e-4
    finally:
        await arm.close()


async def test_a_second_control_client_gets_a_clear_error(fake_ur):
    first = UrArm(robot_config(fake_ur))
    await first.connect(15.0)
    try:
        second = UrArm(robot_config(fake_ur), name="arm2")
        with pytest.raises(ArmFault, match="input registers are already in use"):
            await second.connect(15.0)
        await second.close()
        assert first.health.connected and first.health.fault is None
    finally:
        await first.close()


async def test_connect_to_nothing_times_out_without_blocking_the_loop():
    from cellctl.config import load_robot_profile
    from cellctl.config.robot import RobotConfig
    from .conftest import ROOT, _free_host
    cfg = RobotConfig(profile="ur10", host=_free_host())
    cfg._spec = load_robot_profile(ROOT / "config" / "robots" / "ur10.yaml")
    arm = UrArm(cfg)
    lag = LoopLag()
    t0 = time.monotonic()
    with pytest.raises(ArmFault, match=f"cannot connect to the controller at {cfg.host}"):
        await arm.connect(3.0)
    assert time.monotonic() - t0 < 5.0
    p99, worst = await lag.stop()
    assert p99 <= 0.020 and worst <= 0.100, f"event loop lag p99 {p99 * 1e3:.1f} ms, max {worst * 1e3:.1f} ms"
    await arm.close()


async def test_a_stop_with_the_interlock_set_and_the_worker_gone_is_an_arm_fault():
    """The daemon sets the tool interlock on the arm; a stop sent after the worker died (a fault's safe
    exit) must say the arm is not connected, not fail with AttributeError on the missing pipe."""
    from cellctl.config import load_robot_profile
    from cellctl.config.robot import RobotConfig
    from cellctl.drivers.interlock import ToolInterlock
    from .conftest import ROOT, _free_host
    cfg = RobotConfig(profile="ur10", host=_free_host())
    cfg._spec = load_robot_profile(ROOT / "config" / "robots" / "ur10.yaml")
    arm = UrArm(cfg)
    arm.interlock = ToolInterlock(mandrel=None)
    with pytest.raises(ArmFault, match="is not connected"):
        await arm._request("stop", check=False)



@pytest.mark.parametrize("bits, words", [(1 << 7, "emergency stop"), (1 << 2, "protective stop")])
def test_a_refusal_waits_for_the_state_stream_to_say_it_was_a_safety_stop(bits, words):
    """The controller refuses a move at once when a safety stop comes; its state stream shows the stop a
    cycle or two later.  The worker reads fresh states before it classifies the refusal, so the move ends
    as ``Stopped`` (ProtectiveStop: the job pauses), not a "not accepted" error that faults the cell — the
    fault matrix's return home × e-stop.  The worker's job is driven cycle by cycle here, its states
    scripted (no controller)."""
    from cellctl.drivers import ur_worker

    w = ur_worker.ArmWorker.__new__(ur_worker.ArmWorker)
    w.host, w.state = "127.0.0.1", {"safety_bits": 0, "safety_mode": 1, "program_running": True}
    job = w.refused("move_joints")
    next(job)  # cycle 1: the stream still says normal
    next(job)  # cycle 2
    w.state = {"safety_bits": bits, "safety_mode": 7 if bits & ur_worker.EMERGENCY_BITS else 3,
               "program_running": False}
    with pytest.raises(StopIteration) as done:
        next(job)
    assert isinstance(done.value.value, ur_worker.Stopped) and words in str(done.value.value)


def test_a_refusal_with_no_stop_in_sight_is_said_after_the_settling_time():
    from cellctl.drivers import ur_worker

    w = ur_worker.ArmWorker.__new__(ur_worker.ArmWorker)
    w.host, w.state = "127.0.0.1", {"safety_bits": 0, "safety_mode": 1, "program_running": True}
    t0 = time.monotonic()
    err = None
    job = w.refused("move_joints")
    while err is None:
        try:
            next(job)
            time.sleep(0.002)
        except StopIteration as done:
            err = done.value
    assert time.monotonic() - t0 >= ur_worker.REFUSAL_SETTLE_S
    assert type(err) is ur_worker.WorkerError and "not accepted" in str(err)
