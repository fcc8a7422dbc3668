"""End-effector links: Modbus RTU round trip over the pty, CANopen PDO latency and SDO round trip over
socketcand, time from a stall (and from a unit fault / an EMCY) to the driver's fault.

Each figure is measured against a baseline in the same run: pymodbus vs raw pyserial frames on the same pty;
the driver's TPDO view vs a plain python-can socketcand client on the same bus; the driver's SDO (worker
thread) vs canopen's blocking SDO in the calling thread.

    .venv/bin/python bench/endeffector.py [--quick]     (writes bench/out/endeffector.json)
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import threading
import time
from pathlib import Path

import can
import numpy as np
import serial

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cellctl.config.drill import DrillConfig  # noqa: E402
from cellctl.config.mandrel import MandrelConfig  # noqa: E402
from cellctl.drivers.drill import DrillFault, ModbusDrillUnit  # noqa: E402
from cellctl.drivers.mandrel import CanopenMandrel  # noqa: E402
from fakes.drill.rtu import with_crc  # noqa: E402
from tests.endeffector.conftest import EDS, start_fake, stop_fake  # noqa: E402

from pymodbus.client import AsyncModbusSerialClient  # noqa: E402


def stats(xs: list[float], scale: float = 1e3) -> dict:
    a = np.asarray(xs) * scale
    return {"n": len(xs), "p50": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def row(name: str, s: dict, unit: str = "ms") -> str:
    return f"  {name:<52} n={s['n']:>5}  p50 {s['p50']:8.3f} {unit}  p99 {s['p99']:8.3f} {unit}  max {s['max']:8.3f} {unit}"


async def modbus_rtt(pty: str, n: int) -> tuple[dict, dict]:
    # baseline: the same request as raw bytes with pyserial, reading the 19-byte answer
    req = with_crc(bytes([1, 4, 0, 0, 0, 7]))
    raw = []
    with serial.Serial(pty, 115200, timeout=0.5) as s:
        for _ in range(n):
            t0 = time.perf_counter()
            s.write(req)
            ans = s.read(19)
            raw.append(time.perf_counter() - t0)
            assert len(ans) == 19, ans
    c = AsyncModbusSerialClient(pty, baudrate=115200, timeout=0.2, retries=0)
    await c.connect()
    pm = []
    for _ in range(n):
        t0 = time.perf_counter()
        rr = await c.read_input_registers(0, count=7, device_id=1)
        pm.append(time.perf_counter() - t0)
        assert not rr.isError()
    c.close()
    return stats(raw), stats(pm)


async def stall_to_fault(pty: str, hooks, n: int) -> tuple[dict, dict]:
    u = ModbusDrillUnit(DrillConfig(port=pty, link_timeout_s=0.5))
    await u.connect()
    await u.enable()
    stall, unit_fault = [], []
    try:
        for _ in range(n):
            task = asyncio.create_task(u.drill(0.006, 0.005, 6000))
            while hooks("status")["feed_pos_m"] < 0.0015:
                await asyncio.sleep(0.005)
            t = hooks("stall", on=True)
            try:
                await task
                raise AssertionError("no stall fault")
            except DrillFault:
                stall.append(u.fault_seen_at - t)
            hooks("stall", on=False)
            # a fault raised by the unit itself (emergency stop input) → the driver's status
            t = time.monotonic()
            hooks("estop", on=True)
            while not (u.status() and u.status().fault):
                await asyncio.sleep(0.001)
            unit_fault.append(u.fault_seen_at - t)
            hooks("estop", on=False)
            await u.reset_fault()
            await u.enable()
    finally:
        await u.close()
    return stats(stall), stats(unit_fault)


async def poll_cadence(pty: str, seconds: float) -> dict:
    """Intervals between the driver's successive polls (10 ms nominal): the bound on seeing anything."""
    u = ModbusDrillUnit(DrillConfig(port=pty, link_timeout_s=1.0))
    await u.connect()
    ts, last = [], None
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        st = u.status()
        if st is not last:
            ts.append(st.host_time)
            last = st
        await asyncio.sleep(0.001)
    await u.close()
    return stats(list(np.diff(ts)))


async def canopen_latency(info: dict, hooks, seconds: float, n_sdo: int, n_emcy: int) -> dict:
    cfg = MandrelConfig(interface="socketcand", host=info["host"], port=info["port"], eds=EDS,
                        pdo_timeout_s=0.5, heartbeat_misses=6)
    m = CanopenMandrel(cfg)
    await m.connect()
    # baseline listener: a plain python-can socketcand client on the same bus
    raw_lat: list[float] = []
    stop = threading.Event()
    bus = can.Bus(interface="socketcand", channel="can0", host=info["host"], port=info["port"])

    def listen() -> None:
        while not stop.is_set():
            msg = bus.recv(0.1)
            if msg is not None and msg.arbitration_id == 0x1A1:
                raw_lat.append(time.time() - msg.timestamp)
    th = threading.Thread(target=listen, daemon=True)
    th.start()
    m.last_pdo_latency.clear()
    await asyncio.sleep(seconds)
    stop.set()
    th.join()
    bus.shutdown()
    drv_lat = list(m.last_pdo_latency)
    # SDO: the driver (worker thread, lock) vs canopen's blocking call in this thread
    sdo_drv, sdo_raw = [], []
    for _ in range(n_sdo):
        t0 = time.perf_counter()
        await m._sdo_read(0x6041)
        sdo_drv.append(time.perf_counter() - t0)
    for _ in range(n_sdo):
        t0 = time.perf_counter()
        m._node.sdo[0x6041].raw
        sdo_raw.append(time.perf_counter() - t0)
    # EMCY → driver fault
    emcy = []
    for _ in range(n_emcy):
        t = time.monotonic()  # before the hook request: includes the hook channel's own round trip
        hooks("overcurrent")
        while m.health.fault is None:
            await asyncio.sleep(0.0005)
        emcy.append(m.fault_seen_at - t)
        await m.reset_fault()
    await m.close()
    return {"pdo_driver": stats(drv_lat), "pdo_raw": stats(raw_lat), "sdo_driver": stats(sdo_drv),
            "sdo_raw": stats(sdo_raw), "emcy_to_fault": stats(emcy)}


async def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    n_rtt, n_stall, pdo_s, n_sdo, n_emcy = (300, 3, 2.0, 100, 5) if a.quick else (3000, 15, 10.0, 1000, 30)
    out: dict = {}
    d = start_fake("fakes.drill", [])
    try:
        raw, pm = await modbus_rtt(d.info["pty"], n_rtt)
        out["modbus_rtt_raw_pyserial"], out["modbus_rtt_pymodbus"] = raw, pm
        out["drill_poll_interval"] = await poll_cadence(d.info["pty"], pdo_s)
        s, uf = await stall_to_fault(d.info["pty"], d.hooks, n_stall)
        out["stall_to_driver_fault"], out["unit_fault_to_driver"] = s, uf
    finally:
        stop_fake(d)
    mf = start_fake("fakes.mandrel", ["--port", "0"])
    try:
        out.update(await canopen_latency(mf.info, mf.hooks, pdo_s, n_sdo, n_emcy))
    finally:
        stop_fake(mf)
    import os
    print(f"End-effector links (this machine, shared; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print("Modbus RTU over a pty, read 7 input registers (request + answer):")
    print(row("raw pyserial frame (baseline)", out["modbus_rtt_raw_pyserial"]))
    print(row("pymodbus AsyncModbusSerialClient", out["modbus_rtt_pymodbus"]))
    print(f"  ratio pymodbus / raw (p50): {out['modbus_rtt_pymodbus']['p50'] / out['modbus_rtt_raw_pyserial']['p50']:.2f}")
    print("Drill supervision (10 ms poll):")
    print(row("interval between polls (nominal 10 ms)", out["drill_poll_interval"]))
    print(row("stall (seized spindle) → driver fault", out["stall_to_driver_fault"]))
    print(row("unit fault (e-stop input) → driver status", out["unit_fault_to_driver"]))
    print("CANopen over socketcand on loopback:")
    print(row("TPDO1 node send → plain python-can client (baseline)", out["pdo_raw"]))
    print(row("TPDO1 node send → driver status (event loop)", out["pdo_driver"]))
    print(f"  ratio driver / raw (p50): {out['pdo_driver']['p50'] / out['pdo_raw']['p50']:.2f}")
    print(row("SDO upload, canopen blocking in caller (baseline)", out["sdo_raw"]))
    print(row("SDO upload, driver (worker thread + lock)", out["sdo_driver"]))
    print(f"  ratio driver / raw (p50): {out['sdo_driver']['p50'] / out['sdo_raw']['p50']:.2f}")
    print(row("EMCY (hook request) → driver fault", out["emcy_to_fault"]))
    (ROOT / "bench" / "out").mkdir(parents=True, exist_ok=True)
    (ROOT / "bench" / "out" / "endeffector.json").write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    asyncio.run(main())
