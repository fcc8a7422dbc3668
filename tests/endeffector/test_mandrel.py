"""The real mandrel driver (canopen over python-can's socketcand interface) against the fake node."""

from __future__ import annotations

import socket
import time

import pytest

from cellctl.config.mandrel import MandrelConfig
from cellctl.drivers.base import CommandRefused, DeviceFault, DeviceTimeout
from cellctl.drivers.mandrel import CanopenMandrel, MandrelFault

from .conftest import EDS, await_until, mandrel_config

DEPTH = 0.008  # retracted tip 1 mm before a 4 mm plate: 3 mm past the blind side


@pytest.fixture
async def mandrel(mandrel_cfg):
    m = CanopenMandrel(mandrel_cfg())
    await m.connect()
    try:
        yield m
    finally:
        await m.close()


async def test_full_cycle_extend_expand_clamp_release_retract(mandrel, mandrel_fake):
    st = mandrel.status()
    assert st.state == "OPERATION ENABLED" and st.position_m == 0
    assert mandrel_fake.hooks("status")["nmt"] == "OPERATIONAL"
    r = await mandrel.extend(DEPTH, insertion_force_limit_n=30)
    assert r.position_m == pytest.approx(DEPTH, abs=2e-5)
    assert 0 < r.peak_insertion_force_n < 30
    await mandrel.expand()
    assert mandrel.status().expanded
    force = await mandrel.clamp(400.0)
    assert force == pytest.approx(400.0, abs=10.0)
    # the expander's shoulder (2 mm behind the tip) meets the blind side at 7 mm; 400 N at 4e5 N/m → 1 mm more
    fake = mandrel_fake.hooks("status")
    assert fake["clamp_force_n"] == pytest.approx(400.0, abs=10.0)
    assert fake["position_m"] == pytest.approx(0.006, abs=5e-5)
    await mandrel.release()
    st = mandrel.status()
    assert st.clamp_force_n < 2.0 and not st.expanded and st.collapsed
    # the fake's truth: the expander is fully closed before release() returns — the old driver returned as
    # soon as it was no longer fully open and drew the pin out with it half open (the fault matrix saw it)
    # (collapsed in the fake's terms: ≤ 0.001, what its 0x2003 reads as 0; the exact 0.0 of an earlier version
    # failed on a fresh-clone CI when the status poll caught the last step of the closing ramp)
    assert mandrel_fake.hooks("status")["expansion"] <= 0.001
    r = await mandrel.retract()
    assert r.position_m == pytest.approx(0.0, abs=2e-5)
    assert mandrel.health.fault is None
    assert mandrel.health.counters["tpdo1"] > 50 and mandrel.health.counters["heartbeats"] >= 1


async def test_misaligned_mandrel_jams_with_a_clear_fault(mandrel, mandrel_fake):
    cap = mandrel_fake.hooks("status")["capture_range_m"]
    assert cap == pytest.approx(0.075e-3 + 0.3e-3)
    mandrel_fake.hooks("place_tool", offset_m=[cap + 0.1e-3, 0.0])
    with pytest.raises(MandrelFault, match="EMCY 0xFF01: jam during insertion") as e:
        await mandrel.extend(DEPTH, insertion_force_limit_n=30)
    assert e.value.emcy_code == 0xFF01
    st = await await_until(lambda: (lambda s: s if s.state == "FAULT" else None)(mandrel.status()), 0.2,
                           "FAULT in the TPDO after the EMCY")
    assert st.position_m < 0.0015  # stopped on the plate surface (1 mm away)
    # reset, back out, re-align within the capture range: the chamfer finds the hole
    await mandrel.reset_fault()
    await mandrel.retract()
    mandrel_fake.hooks("place_tool", offset_m=[cap - 0.05e-3, 0.0])
    r = await mandrel.extend(DEPTH, insertion_force_limit_n=30)
    assert r.position_m == pytest.approx(DEPTH, abs=2e-5) and r.peak_insertion_force_n > 5  # guided in
    # an obstruction in the bore jams even an aligned mandrel
    await mandrel.retract()
    mandrel_fake.hooks("place_tool", offset_m=[0.0, 0.0])
    mandrel_fake.hooks("jam", on=True)
    with pytest.raises(MandrelFault, match="EMCY 0xFF01"):
        await mandrel.extend(DEPTH)


async def test_a_node_reset_is_a_fault(mandrel, mandrel_fake):
    mandrel_fake.hooks("reboot")
    await await_until(lambda: mandrel.health.fault, 1.0, "fault after the node reset")
    assert "node left OPERATIONAL" in mandrel.health.fault
    with pytest.raises(MandrelFault, match="left OPERATIONAL"):
        await mandrel.extend(DEPTH)


async def test_heartbeat_loss_is_detected_after_three_periods(mandrel_cfg, mandrel_fake):
    mandrel = CanopenMandrel(mandrel_cfg(heartbeat_misses=3))
    await mandrel.connect()
    try:
        await _heartbeat_loss(mandrel, mandrel_fake)
    finally:
        await mandrel.close()


async def _heartbeat_loss(mandrel, mandrel_fake):
    t_stop = mandrel_fake.hooks("stop_heartbeat")
    await await_until(lambda: mandrel.health.fault, 1.0, "heartbeat fault")
    assert "heartbeat lost" in mandrel.health.fault
    dt = mandrel.fault_seen_at - t_stop
    assert dt <= 0.3 + 0.05, dt  # the last beat came up to 100 ms before the stop
    with pytest.raises(MandrelFault, match="heartbeat lost"):
        await mandrel.extend(DEPTH)


async def test_frozen_node_is_a_pdo_timeout(mandrel_cfg, mandrel_fake):
    mandrel = CanopenMandrel(mandrel_cfg(pdo_timeout_s=0.1))
    await mandrel.connect()
    try:
        mandrel_fake.hooks("freeze", on=True)
        t0 = time.monotonic()
        await await_until(lambda: mandrel.health.fault, 1.0, "fault")
        assert "no TPDO" in mandrel.health.fault
        assert mandrel.fault_seen_at - t0 <= 0.1 + 0.05
    finally:
        await mandrel.close()


async def test_lost_clamp_force_is_a_fault(mandrel, mandrel_fake):
    await mandrel.extend(DEPTH)
    await mandrel.expand()
    await mandrel.clamp(400.0)
    t_slip = mandrel_fake.hooks("lose_clamp", on=True)
    await await_until(lambda: mandrel.health.fault, 1.0, "clamp loss fault")
    assert "clamp force lost" in mandrel.health.fault
    assert mandrel.fault_seen_at - t_slip < 0.15  # two TPDOs below the ratio (20 ms) + scheduling slack


async def test_bad_sdo_answers_are_clear_errors(mandrel, mandrel_fake):
    # an abort the node answers to a write (injected)
    mandrel_fake.hooks("sdo_abort_next", index=0x2005, code=0x06040047)
    with pytest.raises(DeviceFault, match=r"SDO write 0x2005 \(insertion force limit\) = 300 aborted by the node: "
                                          r"0x06040047"):
        await mandrel.extend(DEPTH, insertion_force_limit_n=30)
    # a value the node refuses: clamp target beyond its 1000 N range
    await mandrel.extend(DEPTH)
    await mandrel.expand()
    with pytest.raises(DeviceFault, match=r"0x2002 \(clamp force target\) = 15000 .*0x06090030"):
        await mandrel.clamp(1500.0)
    # a command the node refuses in its state: the expander inside the bore
    await mandrel.release()
    await mandrel.retract()
    await mandrel.extend(0.003)  # tip 2 mm into the 4 mm bore
    with pytest.raises(CommandRefused, match=r"0x2003 \(expansion\) = 1 .*0x08000022"):
        await mandrel.expand()


async def test_clamp_without_blind_side_times_out_with_emcy(mandrel, mandrel_fake):
    """Expanded in the air (no hole under the mandrel): no force builds, the node gives up with 0xFF02."""
    mandrel_fake.hooks("place_tool", offset_m=[0.02, 0.0], standoff_m=0.02)  # over bare plate, 20 mm away
    await mandrel.extend(0.010)
    await mandrel.expand()
    with pytest.raises(MandrelFault, match="EMCY 0xFF02: clamp force not reached"):
        await mandrel.clamp(400.0)


async def test_a_silent_socketcand_server_is_a_clear_timeout():
    """A peer that accepts and never greets: python-can would wait forever; the driver gives up in time."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    try:
        cfg = MandrelConfig(interface="socketcand", host="127.0.0.1", port=srv.getsockname()[1], eds=EDS,
                            connect_timeout_s=0.3)
        m = CanopenMandrel(cfg)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout, match="did not open within 0.3 s"):
            await m.connect()
        assert time.monotonic() - t0 < 0.6
    finally:
        srv.close()


def test_socketcand_config_needs_host_and_port(tmp_path):
    with pytest.raises(ValueError, match="socketcand needs host and port"):
        MandrelConfig(interface="socketcand", eds=EDS)
    with pytest.raises(ValueError, match="for interface socketcand only"):
        MandrelConfig(interface="socketcan", host="127.0.0.1", eds=EDS)


async def test_cut_link_is_found_and_the_driver_closes_cleanly(own_mandrel_fake):
    mandrel = CanopenMandrel(mandrel_config(own_mandrel_fake, pdo_timeout_s=0.1))
    await mandrel.connect()
    try:
        t0 = time.monotonic()
        own_mandrel_fake.hooks("kill_link")
        await await_until(lambda: mandrel.health.fault, 1.0, "link fault")
        assert "no TPDO" in mandrel.health.fault and mandrel.fault_seen_at - t0 <= 0.1 + 0.05
        with pytest.raises(MandrelFault):
            await mandrel.extend(DEPTH)
    finally:
        t1 = time.monotonic()
        await mandrel.close()
        assert time.monotonic() - t1 < 2.0


async def test_a_pdo_watchdog_fault_clears_when_the_link_is_healthy_again(mandrel_cfg, mandrel_fake):
    """Issue 15: the PDO watchdog's fault is the link's; it clears by itself (and says so) once TPDOs and
    heartbeats flow again, and a reconnect never keeps the old link's fault."""
    mandrel = CanopenMandrel(mandrel_cfg(pdo_timeout_s=0.1))
    await mandrel.connect()
    try:
        mandrel_fake.hooks("freeze", on=True)
        await await_until(lambda: mandrel.health.fault, 2.0, "fault")
        assert "no TPDO" in mandrel.health.fault
        mandrel_fake.hooks("freeze", on=False)
        await await_until(lambda: mandrel.health.fault is None, 3.0, "the link fault cleared")
        assert mandrel.health.connected and any("no TPDO" in r for r in mandrel.recoveries)
        r = await mandrel.extend(DEPTH)
        assert r is not None
        await mandrel.retract()
        # a sticky fault never survives a reconnect
        mandrel_fake.hooks("freeze", on=True)
        await await_until(lambda: mandrel.health.fault, 2.0, "fault again")
        mandrel_fake.hooks("freeze", on=False)
        await mandrel.close()
        await mandrel.connect()
        assert mandrel.health.fault is None and mandrel.health.connected
    finally:
        await mandrel.close()
