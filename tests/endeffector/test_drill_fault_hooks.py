"""The drill fake's ``blunt`` and ``no_breakthrough`` hooks, through the real driver (pymodbus on the pty) and the
fake's own event log."""

from __future__ import annotations

import re

import pytest
from pymodbus.client import AsyncModbusSerialClient

from cellctl.drivers.drill import DrillFault, ModbusDrillUnit

from .conftest import await_until

DEPTH, FEED, SPEED = 0.006, 0.005, 6000  # as tests/endeffector/test_drill.py: 4 mm al2024 plate 1 mm away


@pytest.fixture
async def unit(drill_cfg):
    u = ModbusDrillUnit(drill_cfg())
    await u.connect()
    await u.enable()
    try:
        yield u
    finally:
        await u.close()


async def test_a_blunt_drill_trips_the_units_over_current_limit_during_the_feed_without_seizing(drill_fake):
    """The unit alone (a plain Modbus client, no driver supervision): its own 50 ms over-current filter."""
    w = drill_fake.hooks("blunt", factor=1.0, rpm=SPEED, feed_m_s=FEED)["window"]
    # 5 mm/s at 6000 rpm in al2024: 7.9 A sharp, 12 A limit -> trip x1.58, the motor's 15 A torque at x2.0
    assert w["trip_factor"] == pytest.approx(1.58, abs=0.02) and w["seize_factor"] == pytest.approx(2.0, abs=0.02)
    drill_fake.hooks("blunt", factor=0.5 * (1.1 * w["trip_factor"] + 0.95 * w["seize_factor"]))
    c = AsyncModbusSerialClient(drill_fake.info["pty"], baudrate=115200, timeout=0.2, retries=1)
    assert await c.connect()
    try:
        for addr, value in ((4, 1200), (1, SPEED), (2, round(FEED * 1e5)), (3, round(DEPTH * 1e5)), (0, 1 | 2)):
            assert not (await c.write_register(addr, value, device_id=1)).isError()
        await await_until(lambda: drill_fake.hooks("status")["status"] & 2, 3.0, "SPINDLE_AT_SPEED")
        assert not (await c.write_register(0, 1 | 2 | 4, device_id=1)).isError()  # FEED_ADVANCE
        await await_until(lambda: drill_fake.hooks("status")["fault"], 5.0, "the unit's fault")
    finally:
        c.close()
    st = drill_fake.hooks("status")
    assert st["fault"] == 1 and st["status"] & 32
    ev = drill_fake.hooks("events")
    over = [e for e in ev if e["event"] == "over_current_limit"]
    fault = [e for e in ev if e["event"] == "fault"]
    assert over and len(fault) == 1 and fault[0]["code"] == 1, ev
    assert fault[0]["rpm"] >= 0.97 * SPEED, fault[0]  # the spindle kept its speed: not a seized spindle
    assert 0.001 < fault[0]["feed_pos"] < DEPTH, fault[0]  # in the cut, before the depth
    assert 0.050 - 1e-9 <= fault[0]["t"] - over[-1]["t"] < 0.3  # the unit's 50 ms filter (physics time)
    assert not any(e["event"] == "breakthrough" for e in ev)


async def test_the_driver_sees_a_blunt_drill_as_over_current_at_speed_until_the_hook_is_off(unit, drill_fake):
    """The driver polls every 10 ms and stops the cycle at the first poll at the limit (before the unit's
    own 50 ms trip): its fault names the current, with the spindle still at speed."""
    w = drill_fake.hooks("blunt", factor=1.0, rpm=SPEED, feed_m_s=FEED)["window"]
    drill_fake.hooks("blunt", factor=0.5 * (1.1 * w["trip_factor"] + 0.95 * w["seize_factor"]))
    for _ in range(2):  # still worn after a fault reset
        with pytest.raises(DrillFault, match="current") as info:
            await unit.drill(DEPTH, FEED, SPEED)
        rpm = int(re.search(r"spindle (\d+) rpm of", str(info.value)).group(1))
        assert rpm >= 0.97 * SPEED, str(info.value)
        assert unit.status().safe
        await unit.reset_fault()
        await unit.enable()
    drill_fake.hooks("blunt", factor=1.0)
    r = await unit.drill(DEPTH, FEED, SPEED)
    assert r.breakthrough and r.peak_current_a < 12.0


async def test_no_breakthrough_reaches_the_depth_with_the_thrust_still_up(unit, drill_fake):
    drill_fake.hooks("no_breakthrough", on=True)
    r = await unit.drill(DEPTH, FEED, SPEED)
    assert not r.breakthrough and r.breakthrough_depth_m is None
    assert r.depth_reached_m == pytest.approx(DEPTH, abs=2e-5)
    feeding = [row for row in r.curve if row[1] < DEPTH - 1e-4]  # (t, feed, thrust, current, rpm) before the depth
    assert feeding[-1][2] > 0.7 * r.peak_thrust_n, (feeding[-3:], r.peak_thrust_n)  # it never dropped
    assert not any(e["event"] == "breakthrough" for e in drill_fake.hooks("events"))
    assert unit.status().safe and not unit.status().fault
    drill_fake.hooks("no_breakthrough", on=False)
    assert (await unit.drill(DEPTH, FEED, SPEED)).breakthrough
