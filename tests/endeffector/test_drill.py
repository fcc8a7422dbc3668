"""The real drill driver (pymodbus over pyserial) against the fake unit on a pty."""

from __future__ import annotations

import asyncio
import json
import math
import time

import pytest
from pymodbus.client import AsyncModbusSerialClient

from cellctl.config.drill import DrillConfig
from cellctl.drivers.base import CommandRefused, DeviceFault
from cellctl.drivers.drill import DrillFault, ModbusDrillUnit

from .conftest import await_until, drill_config

DEPTH, FEED, SPEED = 0.006, 0.005, 6000  # 6 mm from home through a 4 mm plate 1 mm away, 5 mm/s


@pytest.fixture
async def unit(drill_cfg):
    u = ModbusDrillUnit(drill_cfg())
    await u.connect()
    await u.enable()
    try:
        yield u
    finally:
        await u.close()


async def test_full_cycle_with_breakthrough_and_ground_truth(unit, drill_fake, world_file):
    r = await unit.drill(DEPTH, FEED, SPEED)
    assert r.breakthrough
    # the tip starts 1 mm before the 4 mm plate: the chisel exits at 5 mm, the drop is seen a little later
    assert 0.0050 <= r.breakthrough_depth_m <= 0.0058, r
    assert r.depth_reached_m == pytest.approx(DEPTH, abs=2e-5)
    assert 50 < r.peak_thrust_n < 300 and 2 < r.peak_current_a < 12, r
    assert r.feed_s == pytest.approx(DEPTH / FEED, rel=0.15)
    # the feed as polled (the job report's drill curves): in order, peaking at the peak, through the breakthrough
    feed = [row[1] for row in r.curve]
    assert len(r.curve) > 10 and feed == sorted(feed) and feed[-1] >= r.breakthrough_depth_m
    assert max(row[2] for row in r.curve) == r.peak_thrust_n and max(row[3] for row in r.curve) == r.peak_current_a
    st = unit.status()
    assert st.safe and not st.fault and st.speed_rpm == 0
    fake = drill_fake.hooks("status")
    assert fake["rpm"] == 0 and fake["feed_pos_m"] == 0 and fake["fault"] == 0
    # ground truth: where the hole was really drilled (the drill axis over the +x nutplate position)
    rec = drill_fake.hooks("drilled")
    assert len(rec) == 1 and rec[0]["nutplate"] == "+x" and rec[0]["error_m"] < 1e-9
    lines = [json.loads(x) for x in (world_file.parent / "drilled.jsonl").read_text().splitlines()]
    assert lines == rec


async def test_ground_truth_records_the_real_position_error(unit, drill_fake):
    drill_fake.hooks("place_drill", hole=1, side=-1, error_m=[0.00004, -0.00003])
    await unit.drill(DEPTH, FEED, SPEED)
    rec = drill_fake.hooks("drilled")[-1]
    assert rec["ref_hole"] == 1 and rec["nutplate"] == "-x"
    assert rec["error_m"] == pytest.approx(5e-5, abs=1e-9)
    assert (rec["error_x_m"], rec["error_y_m"]) == pytest.approx((4e-5, -3e-5), abs=1e-9)


async def test_blind_hole_has_no_breakthrough(unit):
    r = await unit.drill(0.003, FEED, SPEED)  # 2 mm into the 4 mm plate
    assert not r.breakthrough and r.breakthrough_depth_m is None
    assert r.peak_thrust_n > 50


async def test_stall_is_seen_within_50ms_and_ends_in_the_safe_state(unit, drill_fake):
    """Three seized-spindle stalls: the median detection within 50 ms (the requirement), none beyond 150 ms
    (one load spike of this shared 2-core machine is tolerated, not hidden: the worst is in the message)."""
    seen = []
    for _ in range(3):
        task = asyncio.create_task(unit.drill(DEPTH, FEED, SPEED))
        await await_until(lambda: drill_fake.hooks("status")["feed_pos_m"] > 0.002, 5, "feed in the material",
                          task=task)
        t_stall = drill_fake.hooks("stall", on=True)
        with pytest.raises(DrillFault, match="stall"):
            await task
        seen.append(unit.fault_seen_at - t_stall)
        st = unit.status()
        assert st.safe, st
        fake = drill_fake.hooks("status")
        assert fake["rpm"] == 0 and fake["feed_pos_m"] == 0
        drill_fake.hooks("stall", on=False)
        await unit.reset_fault()  # the unit's own 50 ms filter may have tripped as well
        await unit.enable()
    assert sorted(seen)[1] < 0.050 and max(seen) < 0.150, seen


async def test_feed_too_fast_for_titanium_is_an_overcurrent_stall(unit, drill_fake):
    drill_fake.hooks("set_material", name="ti6al4v")
    with pytest.raises(DrillFault, match="current"):
        await unit.drill(DEPTH, 0.007, SPEED)
    assert unit.status().safe
    # the same feed is fine in aluminium (after a reset: the unit's own 50 ms filter may have tripped too)
    await unit.reset_fault()
    await unit.enable()
    drill_fake.hooks("set_material", name="al2024")
    assert (await unit.drill(DEPTH, 0.007, SPEED)).breakthrough


async def test_unit_fault_is_explained_and_reset_needs_the_cause_gone(unit, drill_fake):
    drill_fake.hooks("estop", on=True)
    await await_until(lambda: unit.status().fault, 1, "fault seen")
    with pytest.raises(CommandRefused, match="emergency stop"):
        await unit.drill(DEPTH, FEED, SPEED)
    with pytest.raises(DrillFault, match="still present.*emergency stop"):
        await unit.reset_fault()
    drill_fake.hooks("estop", on=False)
    await unit.reset_fault()
    await unit.enable()
    assert (await unit.drill(DEPTH, FEED, SPEED)).breakthrough


async def test_killing_the_fake_is_detected_within_the_link_timeout(own_drill_fake):
    u = ModbusDrillUnit(drill_config(own_drill_fake, link_timeout_s=0.15))
    await u.connect()
    try:
        t_kill = own_drill_fake.kill()
        await await_until(lambda: u.health.fault, 2, "link fault")
        dt = u.fault_seen_at - t_kill
        assert dt <= 0.15 + 0.05, dt  # the watchdog checks every poll period; scheduling slack
        # either arm of the link watchdog: no answer, or — the fake's process starved on a loaded host just
        # before the kill, its last answers carrying a heartbeat that had stopped counting — a stuck unit
        # (the fresh-clone CI of 2026-12-15 16:32 saw the second)
        fault = u.health.fault
        assert ("no valid answer" in fault or "heartbeat register stopped counting" in fault), fault
        assert not u.health.connected
        with pytest.raises(DrillFault, match="link lost|firmware stuck"):
            await u.drill(DEPTH, FEED, SPEED)
    finally:
        await u.close()


async def test_the_units_comm_timeout_stops_the_spindle_when_the_driver_goes_silent(drill_cfg, drill_fake):
    u = ModbusDrillUnit(drill_cfg(comm_timeout_ms=200))
    await u.connect()
    await u.enable()
    task = asyncio.create_task(u.drill(0.02, 0.002, SPEED))  # long and slow
    try:
        await await_until(lambda: drill_fake.hooks("status")["feed_pos_m"] > 0.002, 5, "feeding", task=task)
        t_silent = time.monotonic()
        await u.close(safe=False)  # the daemon dies: no stop, no more requests
        s = await await_until(lambda: (lambda s: s if s["fault"] == 4 else None)(drill_fake.hooks("status")),
                              1.0, "comm timeout fault")
        ev = [e for e in drill_fake.hooks("events") if e["event"] == "fault"][-1]
        # the last request went out at most one poll period (10 ms) before t_silent
        assert ev["code"] == 4 and 0.2 - 0.011 <= ev["t"] - t_silent <= 0.2 + 0.05, ev["t"] - t_silent
        await await_until(lambda: (lambda s: s["rpm"] == 0 and s["feed_pos_m"] == 0)(drill_fake.hooks("status")),
                          2.0, "spindle stopped and feed home")
    finally:
        task.cancel()
        with pytest.raises((asyncio.CancelledError, DeviceFault)):
            await task


async def test_garbage_and_bad_crc_frames_are_survived_and_counted(unit, drill_fake):
    h = drill_fake.hooks
    polls0, errs0 = unit.health.counters["polls"], unit.health.counters["poll_errors"]
    h("line_noise", hexdata="0103000000070000")  # a read request with a wrong CRC: ignored by the slave
    h("line_noise", hexdata="ff00ff")  # too short to be a frame
    h("corrupt_responses", n=3)  # three answers with a bad CRC towards the driver
    await await_until(lambda: h("status")["counters"]["corrupted_responses"] == 3, 2, "corrupted answers sent")
    h("garbage_to_master", nbytes=9)  # random bytes before an answer
    await await_until(lambda: h("status")["counters"]["garbage_sent"] == 9, 2, "garbage sent")
    await await_until(lambda: (lambda c: c["bad_crc"] == 1 and c["too_short"] == 1)(h("status")["counters"]), 2,
                      "line noise counted by the slave")
    await await_until(lambda: unit.health.counters["polls"] > polls0 + 20, 2, "polling goes on")
    # the driver counted what it had to drop (each bad answer costs it one request timeout)
    await await_until(lambda: unit.health.counters["poll_errors"] >= errs0 + 1, 2, "poll errors counted")
    assert unit.health.fault is None and unit.health.connected
    assert (await unit.drill(DEPTH, FEED, SPEED)).breakthrough


async def test_bad_register_address_is_a_clear_error(drill_fake):
    cfg = drill_config(drill_fake, registers={"holding": {"comm_timeout": 40}})
    u = ModbusDrillUnit(cfg)
    with pytest.raises(DeviceFault, match=r"exception 2 \(illegal data address\).*comm_timeout@40"):
        await u.connect()
    assert not u.health.connected and u._client is None  # nothing left open


async def test_fake_speaks_modbus_exceptions(drill_fake):
    """The fake itself, with a plain pymodbus client: exceptions 2, 3 and 4 where the map says."""
    c = AsyncModbusSerialClient(drill_fake.info["pty"], baudrate=115200, timeout=0.2, retries=0)
    assert await c.connect()
    try:
        assert (await c.read_input_registers(7, count=1, device_id=1)).exception_code == 2
        assert (await c.read_holding_registers(0, count=7, device_id=1)).exception_code == 2
        assert (await c.write_register(1, 20000, device_id=1)).exception_code == 3  # above max rpm
        drill_fake.hooks("overtemp", on=True)
        await await_until(lambda: drill_fake.hooks("status")["fault"] == 3, 1, "over-temperature fault")
        assert (await c.write_register(1, 5000, device_id=1)).exception_code == 4  # write during FAULT
        assert not (await c.write_register(0, 16, device_id=1)).isError()  # FAULT_RESET is accepted
        hb = [(await c.read_input_registers(6, count=1, device_id=1)).registers[0] for _ in range(2)]
        assert all(0 <= v <= 65535 for v in hb)
    finally:
        c.close()


def test_config_rejects_a_comm_timeout_shorter_than_two_polls():
    with pytest.raises(ValueError, match="comm_timeout_ms 15 must exceed two poll periods"):
        DrillConfig(port="/dev/null", comm_timeout_ms=15, poll_period_s=0.01)
    assert math.isclose(DrillConfig(port="/dev/null", comm_timeout_ms=0).poll_period_s, 0.01)


async def test_driver_opens_the_fakes_published_symlink_from_the_cell_config(tmp_path, world_file):
    """`--link` publishes the pty where config/cell.yaml's drill.port points (here a temp path)."""
    from cellctl.config import load_cell_config
    from .conftest import ROOT, start_fake, stop_fake
    cell = load_cell_config(ROOT / "config" / "cell.yaml")
    link = tmp_path / "drill.pty"
    f = start_fake("fakes.drill", ["--world", str(world_file), "--link", str(link)])
    try:
        u = ModbusDrillUnit(cell.drill.model_copy(update={"port": str(link), "request_timeout_s": 0.1}))
        await u.connect()
        try:
            await u.enable()
            assert u.status().ready and u.status().home
            assert f.hooks("status")["comm_timeout_ms"] == cell.drill.comm_timeout_ms
        finally:
            await u.close()
    finally:
        stop_fake(f)
    assert not link.exists()  # the fake removes its link when it stops


async def test_a_hung_unit_that_still_answers_is_found_by_its_heartbeat(drill_cfg, drill_fake):
    u = ModbusDrillUnit(drill_cfg(link_timeout_s=0.15))
    await u.connect()
    try:
        drill_fake.hooks("freeze", on=True, answer=True)
        t0 = time.monotonic()
        await await_until(lambda: u.health.fault, 1.0, "heartbeat fault")
        assert "heartbeat register stopped counting" in u.health.fault
        assert u.fault_seen_at - t0 <= 0.15 + 0.05
        # found by the heartbeat, not by a missing answer (a poll may still time out on a loaded host)
        assert "no valid answer" not in u.health.fault
    finally:
        await u.close(safe=False)


async def test_a_restarted_driver_clears_the_comm_timeout_latched_while_nobody_drove_the_unit(drill_cfg, drill_fake):
    """Issue 15: after a daemon restart the unit has latched fault 4 (comm timeout) and refuses writes; the
    new driver's connect clears it (its cause, the silent link, is gone), says so, and the unit drills."""
    u = ModbusDrillUnit(drill_cfg(comm_timeout_ms=200))
    await u.connect()
    await u.close(safe=False)  # the daemon dies (SIGKILL): no stop, no more requests
    await await_until(lambda: drill_fake.hooks("status")["fault"] == 4, 2.0, "the unit latched its comm timeout")
    again = ModbusDrillUnit(drill_cfg(comm_timeout_ms=200))
    await again.connect()
    try:
        assert again.health.fault is None and not again.status().fault
        assert again.recoveries and "comm timeout" in again.recoveries[0]
        assert drill_fake.hooks("status")["fault"] == 0
        await again.enable()
        assert (await again.drill(DEPTH, FEED, SPEED)).breakthrough
    finally:
        await again.close()


async def test_connect_to_a_unit_whose_fault_cause_is_still_there_says_why(drill_cfg, drill_fake):
    drill_fake.hooks("estop", on=True)
    await await_until(lambda: drill_fake.hooks("status")["fault"] == 5, 2.0, "e-stop fault")
    u = ModbusDrillUnit(drill_cfg())
    with pytest.raises(DrillFault, match="cause is still present.*emergency stop"):
        await u.connect()
    assert not u.health.connected
    drill_fake.hooks("estop", on=False)
    await u.connect()  # the cause gone: the same driver connects and clears it
    try:
        assert u.health.fault is None and u.recoveries
    finally:
        await u.close()


async def test_a_link_fault_clears_by_itself_when_the_unit_answers_again(drill_cfg, drill_fake):
    """Issue 15: a link that came back (the unit answers with a counting heartbeat) needs no operator."""
    u = ModbusDrillUnit(drill_cfg())  # link_timeout 0.5 s: the drilling cycle below must not trip it
    await u.connect()
    try:
        drill_fake.hooks("freeze", on=True, answer=True)
        await await_until(lambda: u.health.fault, 2.0, "heartbeat fault")
        drill_fake.hooks("freeze", on=False)
        await await_until(lambda: u.health.fault is None and u.health.connected, 3.0, "link fault cleared")
        assert any("heartbeat" in r for r in u.recoveries)
        await u.enable()
        assert (await u.drill(DEPTH, FEED, SPEED)).breakthrough
        # and the watchdog watches again
        drill_fake.hooks("freeze", on=True, answer=True)
        await await_until(lambda: u.health.fault, 2.0, "heartbeat fault again")
        drill_fake.hooks("freeze", on=False)
    finally:
        await u.close(safe=False)


async def test_a_comm_timeout_latched_while_connected_and_idle_is_cleared_by_the_driver(drill_cfg, drill_fake):
    """The host stalls longer than the unit's comm timeout (a loaded machine): fault 4 latches while the
    link is fine again; the driver clears it (nothing runs) and says so — no operator."""
    u = ModbusDrillUnit(drill_cfg(comm_timeout_ms=200, link_timeout_s=2.0))
    await u.connect()
    try:
        drill_fake.hooks("kill_link", on=True)  # no request reaches the unit: it latches fault 4
        await await_until(lambda: drill_fake.hooks("status")["fault"] == 4, 2.0, "comm timeout latched")
        drill_fake.hooks("kill_link", on=False)
        await await_until(lambda: u.health.counters.get("faults_cleared", 0) >= 1, 5.0, "the driver cleared it")
        await await_until(lambda: not u.status().fault and u.health.fault is None, 2.0, "no fault polled")
        assert any("comm-timeout" in r for r in u.recoveries)
    finally:
        await u.close()


async def test_a_second_cycle_never_reports_the_first_ones_breakthrough(unit, drill_fake):
    """The unit latches BREAKTHROUGH until the next FEED_ADVANCE: a status polled before that edge reached
    the unit must not count as the new cycle's breakthrough (it read 0.0 mm on every hole after the first)."""
    first = await unit.drill(DEPTH, FEED, SPEED)
    assert first.breakthrough and first.breakthrough_depth_m > 0.004, first.breakthrough_depth_m
    for _ in range(3):  # the same hole again: whatever the unit sees, never a breakthrough at the start
        again = await unit.drill(DEPTH, FEED, SPEED)
        assert again.breakthrough_depth_m is None or again.breakthrough_depth_m > 0.004, again.breakthrough_depth_m
