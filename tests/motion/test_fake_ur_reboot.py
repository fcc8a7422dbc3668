"""The fake controller's ``reboot`` hook: connections closed, ports refusing, boot state, ports back; the fake
process and its hook port stay up.  Through the unmodified ur_rtde clients and the cellctl UrArm driver."""

from __future__ import annotations

import asyncio
import socket
import time

import numpy as np
import pytest

from cellctl.drivers.ur_arm import UrArm
from fakes.ur.hooks import HookError
from fakes.ur.server import DASHBOARD_PORT, RTDE_PORT, SCRIPT_PORT

from .conftest import robot_config

pytestmark = pytest.mark.timeout(90)


def _refused(host: str, port: int) -> bool:
    try:
        socket.create_connection((host, port), timeout=1.0).close()
    except ConnectionRefusedError:
        return True
    return False


def _wait(pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_reboot_closes_refuses_and_comes_back_in_the_boot_state(fake_ur):
    import dashboard_client
    import rtde_control
    import rtde_receive

    host, hooks = fake_ur.host, fake_ur.hooks
    r = rtde_receive.RTDEReceiveInterface(host)
    c = rtde_control.RTDEControlInterface(host)
    assert c.isProgramRunning()
    t_before = r.getTimestamp()
    hooks.call("set_q", q=[0.3, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
    hooks.call("latency", seconds=0.05)
    hooks.call("freeze", on=True)
    with pytest.raises(HookError, match="power must be 'on'"):
        hooks.call("reboot", down_s=1.0, power="maybe")
    reply = hooks.call("reboot", down_s=2.5)
    # down: the hook port answers, every controller port refuses (nothing listens), the process lives
    st = hooks.state()
    assert all(_refused(host, p) for p in (RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT))
    assert st["rebooting"] and 0 < st["down_for_s"] <= 2.5 and fake_ur.proc.poll() is None
    assert st["robot_mode"] == 7 and st["runtime_state"] == 1 and st["safety_mode"] == 1  # RUNNING, STOPPED, NORMAL
    assert not st["frozen"] and st["counters"]["reboots"] == 1
    assert np.allclose(st["q"], [0.3, -1.5708, 1.5708, -1.5708, -1.5708, 0.0], atol=1e-3)  # braked where it was
    _wait(lambda: not r.isConnected(), 3.0, "the RTDE receive client to see the link closed")
    _wait(lambda: not _refused(host, RTDE_PORT), 5.0, "the RTDE port to listen again")
    assert time.monotonic() >= reply["up_at"] - 0.05
    assert not hooks.state()["rebooting"]
    r2 = rtde_receive.RTDEReceiveInterface(host)
    try:
        assert r2.getTimestamp() < min(t_before, 10.0)  # the controller clock restarted with the controller
        assert r2.getRobotMode() == 7  # (a control client's script upload: the driver test below)
    finally:
        r2.disconnect()
    db = dashboard_client.DashboardClient(host)
    db.connect()
    assert "RUNNING" in db.robotmode()
    db.disconnect()
    hooks.call("reset")
    assert hooks.state()["latency_s"] == 0.0  # no world: started without latency


def test_reboot_to_power_off_needs_power_on_and_brake_release(fake_ur):
    import dashboard_client

    host, hooks = fake_ur.host, fake_ur.hooks
    hooks.call("reboot", down_s=0.3, power="off")
    assert hooks.state()["robot_mode"] == 3  # POWER_OFF
    _wait(lambda: not _refused(host, DASHBOARD_PORT), 5.0, "the dashboard port to listen again")
    db = dashboard_client.DashboardClient(host)
    db.connect()
    try:
        assert "POWER_OFF" in db.robotmode()
        db.powerOn()
        db.brakeRelease()
        assert "RUNNING" in db.robotmode()
    finally:
        db.disconnect()


def test_reset_ends_a_reboot_at_once_and_with_safety_releases_the_stops(fake_ur):
    host, hooks = fake_ur.host, fake_ur.hooks
    hooks.call("reboot", down_s=60.0)
    assert _refused(host, RTDE_PORT)
    hooks.call("reset")
    assert not _refused(host, RTDE_PORT) and not hooks.state()["rebooting"]
    for stop in ("emergency_stop", "protective_stop"):
        hooks.call(stop)
        hooks.call("reset")
        assert hooks.state()["safety_mode"] != 1  # the controller's safety state is not a hook's
        hooks.call("reset", safety=True)
        st = hooks.state()
        assert st["safety_mode"] == 1 and st["robot_mode"] == 7, (stop, st["safety_mode"], st["robot_mode"])


async def test_the_arm_driver_reconnects_after_a_reboot_by_itself(fake_ur):
    # a loaded 2-core host can take seconds to start the driver's worker and ur_rtde's three connections
    arm = UrArm(robot_config(fake_ur, reconnect_backoff_s=[0.2, 0.5], connect_timeout_s=10.0))
    await arm.connect(15.0)
    try:
        t_reboot = fake_ur.hooks.call("reboot", down_s=1.5)["t"]
        deadline = time.monotonic() + 5.0
        while arm.health.connected:
            assert time.monotonic() < deadline, "the driver never saw the reboot"
            await asyncio.sleep(0.02)
        deadline = time.monotonic() + 60.0
        while not arm.health.connected:
            assert time.monotonic() < deadline, (f"never reconnected: {arm.health.as_dict()}; the fake: rebooting "
                                                 f"{fake_ur.hooks.state()['rebooting']}, RTDE port refused "
                                                 f"{_refused(fake_ur.host, RTDE_PORT)}")
            await asyncio.sleep(0.05)
        assert arm.health.fault is None and arm.health.counters["reconnects"] >= 1
        st = await arm.wait_state(lambda s: s.robot_mode == 7 and s.program_running, 5.0)  # script uploaded again
        # states of the rebooted controller (its clock restarted at 0), none from before it listened again
        assert 1.0 <= st.controller_time <= time.monotonic() - t_reboot + 0.1, st.controller_time  # (cycles may lag)
        assert fake_ur.proc.poll() is None
    finally:
        await arm.close()
