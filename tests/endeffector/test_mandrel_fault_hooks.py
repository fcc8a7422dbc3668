"""Every mandrel fault hook the fault matrix uses has a way back: one fake serves many faults in a row.
Through the real driver (canopen over python-can's socketcand)."""

from __future__ import annotations

import pytest

from cellctl.drivers.base import DeviceError
from cellctl.drivers.mandrel import CanopenMandrel, MandrelFault

from .conftest import await_until

DEPTH = 0.008  # as tests/endeffector/test_mandrel.py: 3 mm past the blind side of the 4 mm plate


@pytest.fixture
async def mandrel(mandrel_cfg):
    m = CanopenMandrel(mandrel_cfg())
    await m.connect()
    try:
        yield m
    finally:
        await m.close()


async def _node_fault_in_tpdo(mandrel: CanopenMandrel) -> None:
    """The EMCY comes before the TPDO that shows FAULT: wait for that TPDO before a fault reset (the driver's
    reset_fault decides on the newest TPDO; see test_clamp_loss_switches_off_and_the_next_clamp_holds)."""
    await await_until(lambda: (s := mandrel.status()) is not None and s.state == "FAULT", 0.5, "FAULT in the TPDO")


async def test_jam_and_emcy_switch_off_and_the_next_insertion_runs(mandrel, mandrel_fake):
    # insertion jam, off: the same (aligned) insertion goes in
    mandrel_fake.hooks("jam", on=True)
    with pytest.raises(MandrelFault, match="EMCY 0xFF01"):
        await mandrel.extend(DEPTH)
    await _node_fault_in_tpdo(mandrel)
    mandrel_fake.hooks("jam", on=False)
    await mandrel.reset_fault()
    await mandrel.retract()
    assert (await mandrel.extend(DEPTH)).position_m == pytest.approx(DEPTH, abs=2e-5)
    # EMCY (motor overcurrent): a fault reset clears it
    mandrel_fake.hooks("overcurrent")
    await await_until(lambda: mandrel.health.fault, 1.0, "EMCY fault")
    assert "0x2310" in mandrel.health.fault
    await _node_fault_in_tpdo(mandrel)
    await mandrel.reset_fault()
    assert (await mandrel.retract()).position_m == pytest.approx(0.0, abs=2e-5)
    assert mandrel.health.fault is None and mandrel_fake.hooks("status")["fault"] == 0


async def test_clamp_loss_switches_off_and_the_next_clamp_holds(mandrel_cfg, mandrel_fake):
    """Clamp force lost is the driver's own fault (the node stays OPERATION ENABLED).  The safe exit runs on a
    fresh driver: CanopenMandrel.reset_fault after a driver-level fault writes controlword 0 and 0x80 (the
    drive goes to SWITCH ON DISABLED) and then trusts the newest TPDO, which may still say OPERATION ENABLED,
    so it can return with the drive disabled — a driver race for the fault matrix, not a fake hook's."""
    m = CanopenMandrel(mandrel_cfg())
    await m.connect()
    try:
        await m.extend(DEPTH)
        await m.expand()
        await m.clamp(400.0)
        mandrel_fake.hooks("lose_clamp", on=True)
        await await_until(lambda: m.health.fault, 1.0, "clamp loss fault")
        assert "clamp force lost" in m.health.fault
    finally:
        await m.close()
    m = CanopenMandrel(mandrel_cfg())
    await m.connect()
    try:
        await m.release()  # the safe exit with the expander still slipping
        await m.retract()
        mandrel_fake.hooks("lose_clamp", on=False)
        await m.extend(DEPTH)
        await m.expand()
        assert await m.clamp(400.0) == pytest.approx(400.0, abs=10.0)
        assert mandrel_fake.hooks("status")["clamp_force_n"] == pytest.approx(400.0, abs=10.0)
        assert m.health.fault is None
        await m.release()
        await m.retract()
    finally:
        await m.close()


async def test_heartbeat_back_after_stop_heartbeat_clears_the_link_fault(mandrel_cfg, mandrel_fake):
    mandrel = CanopenMandrel(mandrel_cfg(heartbeat_misses=3))
    await mandrel.connect()
    try:
        mandrel_fake.hooks("stop_heartbeat")
        await await_until(lambda: mandrel.health.fault, 1.0, "heartbeat fault")
        assert "heartbeat lost" in mandrel.health.fault
        beats = mandrel.health.counters["heartbeats"]
        mandrel_fake.hooks("start_heartbeat")  # the period the driver wrote to 0x1017
        await await_until(lambda: mandrel.health.fault is None, 2.0, "the heartbeat fault to clear")
        assert mandrel.health.counters["heartbeats"] > beats
        assert (await mandrel.extend(DEPTH)).position_m == pytest.approx(DEPTH, abs=2e-5)
        await mandrel.retract()
    finally:
        await mandrel.close()


async def test_a_cut_link_refuses_a_new_driver_until_restore_link(mandrel_cfg, mandrel_fake):
    mandrel = CanopenMandrel(mandrel_cfg(pdo_timeout_s=0.1))
    await mandrel.connect()
    try:
        mandrel_fake.hooks("kill_link")
        await await_until(lambda: mandrel.health.fault, 1.0, "link fault")
        assert "no TPDO" in mandrel.health.fault
    finally:
        await mandrel.close()
    again = CanopenMandrel(mandrel_cfg(connect_timeout_s=0.5))
    with pytest.raises((DeviceError, OSError)):
        await again.connect()
    await again.close()
    mandrel_fake.hooks("restore_link")
    back = CanopenMandrel(mandrel_cfg())
    await back.connect()
    try:
        assert back.health.fault is None and back.health.connected
        assert (await back.extend(DEPTH)).position_m == pytest.approx(DEPTH, abs=2e-5)
        await back.retract()
    finally:
        await back.close()
