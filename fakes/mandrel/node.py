"""The simulated mandrel/clamp unit: canopen's LocalNode (object dictionary from the EDS) on a python-can
virtual channel, the physics of :mod:`fakes.mandrel.physics`, TPDO1/TPDO2 every 10 ms, heartbeat, EMCY,
all behind :class:`fakes.mandrel.socketcand.SocketcandServer` so other processes reach it over TCP.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from pathlib import Path

import canopen
from canopen.sdo import SdoAbortedError

from cellctl.foundation.geometry import pose_to_matrix

from fakes.drill.world import EndEffectorWorld

from .physics import EMCY_OVERCURRENT, MandrelParams, MandrelPhysics, SdoRefusal
from .socketcand import SocketcandServer

__all__ = ["MandrelNode"]

TICK_S = 0.002
TPDO_PERIOD_S = 0.010


class MandrelNode:
    def __init__(self, world: EndEffectorWorld, eds: str | Path, node_id: int = 0x21,
                 host: str = "127.0.0.1", port: int = 0, channel: str = "can0",
                 params: MandrelParams | None = None):
        self.world = world
        self.lock = threading.RLock()
        vchan = f"mandrel-{uuid.uuid4().hex[:8]}"
        self.server = SocketcandServer(host, port, vchan, channel)
        self.network = canopen.Network()
        self.network.connect(interface="virtual", channel=vchan, receive_own_messages=False)
        self.node = canopen.LocalNode(node_id, str(eds))
        self.network.add_node(self.node)
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.network.subscribe(0, self._on_nmt)
        self._params = params or MandrelParams()
        self._initial_B_T_E = world.tool.B_T_E
        self.physics = MandrelPhysics(self._params, self._geometry, self._emcy, now=time.monotonic())
        self.node.tpdo.read(from_od=True)
        self._tpdo = [self.node.tpdo[1], self.node.tpdo[2]]
        self._frozen = False
        self._abort_next: dict[int, int] = {}
        self._running = True
        self._thread = threading.Thread(target=self._run, name="mandrel-physics", daemon=True)
        self.counters = {"tpdo": 0, "emcy": 0, "sdo_aborts": 0}

    @property
    def address(self) -> tuple[str, int]:
        return self.server.address

    # ---- world ------------------------------------------------------------------------------------
    def _geometry(self) -> tuple[float, float, float, float]:
        wp = self.world.workpiece
        hit = self.world.tool.axis_hit(wp, "S")
        if not math.isfinite(hit.distance):
            return math.inf, math.inf, 0.0, wp.thickness
        i, e = hit.nearest_hole(wp)
        return hit.distance, e, wp.holes[i].diameter if i >= 0 else 0.0, wp.thickness / max(hit.cos_tilt, 1e-3)

    # ---- CANopen ----------------------------------------------------------------------------------
    def _emcy(self, code: int, register: int) -> None:
        self.counters["emcy"] += 1
        if self._frozen:
            return
        if code:
            self.node.emcy.send(code, register)
        else:
            self.node.emcy.reset()

    def _check_abort(self, index: int) -> None:
        code = self._abort_next.pop(index, None)
        if code is not None:
            self.counters["sdo_aborts"] += 1
            raise SdoAbortedError(code)

    def _on_read(self, index: int, subindex: int, od) -> object:
        with self.lock:
            self._check_abort(index)
            ph = self.physics
            if index == 0x6041:
                return ph.statusword()
            if index == 0x6061:
                return ph.d.mode
            if index == 0x6064:
                return int(round(ph.s.p * 1e6))
            if index == 0x2001:
                return int(round(ph.s.clamp_force * 10))
            if index == 0x2003:
                return _expansion_state(ph.s.expansion)
            if index == 0x2004:
                return int(round(ph.s.insertion_force * 10))
            if index == 0x1001:
                return ph.d.error_register
        return None

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        with self.lock:
            self._check_abort(index)
            ph = self.physics
            now = time.monotonic()
            v = od.decode_raw(data)
            try:
                if index == 0x6040:
                    ph.write_controlword(v, now)
                elif index == 0x6060:
                    ph.set_mode(v, now)
                elif index == 0x607A:
                    ph.set_target_position(v)
                elif index == 0x6081:
                    if not 0 < v <= ph.p.max_velocity * 1e6:
                        raise SdoRefusal(0x06090030, f"profile velocity {v} µm/s")
                    ph.d.velocity_limit = v * 1e-6
                elif index == 0x6083:
                    if v <= 0:
                        raise SdoRefusal(0x06090030, "profile acceleration 0")
                    ph.d.accel = v * 1e-6
                elif index == 0x2002:
                    ph.set_force_target(v, now)
                elif index == 0x2003:
                    ph.set_expansion(v)
                elif index == 0x2005:
                    if not 0 < v <= 2000:
                        raise SdoRefusal(0x06090030, f"insertion force limit {v / 10} N")
                    ph.insertion_force_limit = v * 0.1
                elif index == 0x2006:
                    if v == 0:
                        raise SdoRefusal(0x06090030, "clamp timeout 0")
                    ph.clamp_timeout = v / 1000.0
            except SdoRefusal as e:
                self.counters["sdo_aborts"] += 1
                ph._event("sdo_refused", index=index, code=e.code, why=str(e))
                raise SdoAbortedError(e.code) from None

    def _on_nmt(self, can_id: int, data: bytes, timestamp: float) -> None:
        cmd, nid = data[0], data[1]
        if nid not in (0, self.node.id) or cmd not in (0x81, 0x82):
            return
        # reset node / communication: boot-up, then PRE-OPERATIONAL (the LocalNode's NMT saw state 0)
        def boot() -> None:
            with self.lock:
                if cmd == 0x81:
                    self.physics.d.state = "SWITCH_ON_DISABLED"
                    self.physics.d.fault_code = 0
                self.node.nmt.send_command(0x81)
                self.node.nmt.send_command(0x80)
        threading.Timer(0.005, boot).start()

    # ---- life -------------------------------------------------------------------------------------
    def start(self) -> None:
        self.server.start()
        with self.lock:
            self.node.nmt.send_command(0x81)  # boot-up message
            self.node.nmt.send_command(0x80)  # pre-operational: the heartbeat starts (0x1017)
        self._thread.start()

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        self.node.nmt.stop_heartbeat()
        self.server.close()
        self.network.disconnect()

    def _run(self) -> None:
        next_tpdo = time.monotonic()
        while self._running:
            now = time.monotonic()
            with self.lock:
                if not self._frozen:
                    self.physics.step(now)
                    if now >= next_tpdo:
                        next_tpdo += TPDO_PERIOD_S
                        if next_tpdo < now:
                            next_tpdo = now + TPDO_PERIOD_S
                        if self.node.nmt.state == "OPERATIONAL":
                            self._send_tpdos()
            time.sleep(TICK_S)

    def _send_tpdos(self) -> None:
        ph = self.physics
        t1, t2 = self._tpdo
        t1["Statusword"].raw = ph.statusword()
        t1["Position actual value"].raw = int(round(ph.s.p * 1e6))
        t2["Clamp force actual"].raw = int(round(ph.s.clamp_force * 10))
        t2["Expansion"].raw = _expansion_state(ph.s.expansion)
        t2["Error register"].raw = ph.d.error_register
        t1.transmit()
        t2.transmit()
        self.counters["tpdo"] += 2

    # ---- hooks ------------------------------------------------------------------------------------
    def hooks(self) -> dict:
        def status() -> dict:
            with self.lock:
                ph = self.physics
                return {"state": ph.d.state, "mode": ph.d.mode, "statusword": ph.statusword(),
                        "position_m": ph.s.p, "clamp_force_n": ph.s.clamp_force,
                        "insertion_force_n": ph.s.insertion_force, "expansion": ph.s.expansion,
                        "fault": ph.d.fault_code, "nmt": self.node.nmt.state, "geometry": list(self._geometry()),
                        "capture_range_m": ph.capture_range(self._geometry()[2]),
                        "counters": dict(self.counters), "link": dict(self.server.counters),
                        "now": time.monotonic()}

        def events() -> list:
            with self.lock:
                return list(self.physics.s.events)

        def freeze(on: bool = True) -> None:
            """The node hangs: nothing comes from it, nothing reaches it (TCP stays up)."""
            with self.lock:
                self._frozen = bool(on)
                self.server.drop = bool(on)

        def kill_link(on: bool = True) -> float:
            """The CAN link is cut: every socketcand connection closed, new ones accepted and closed at once
            (until ``restore_link`` / ``kill_link(on=False)``).  The node itself runs on."""
            if on:
                self.server.kill()
            else:
                self.server.restore()
            return time.monotonic()

        def restore_link() -> float:
            """The link is back: socketcand serves new connections again (the old ones stay closed)."""
            self.server.restore()
            return time.monotonic()

        def stop_heartbeat() -> float:
            self.node.nmt.stop_heartbeat()
            return time.monotonic()

        def start_heartbeat(period_ms: int | None = None) -> float:
            """The heartbeat producer on again, every ``period_ms`` (default: the producer heartbeat time in
            0x1017, as the master wrote it)."""
            with self.lock:
                ms = int(period_ms) if period_ms is not None else int(self.node.sdo[0x1017].raw)
                if ms <= 0:
                    raise ValueError(f"start_heartbeat: period {ms} ms (0x1017 is 0: no heartbeat configured)")
                self.node.nmt.start_heartbeat(ms)
                return time.monotonic()

        def jam(on: bool = True) -> None:
            with self.lock:
                self.physics.s.jam_hook = bool(on)

        def lose_clamp(on: bool = True) -> float:
            with self.lock:
                self.physics.s.slip_hook = bool(on)
                return time.monotonic()

        def reboot() -> None:
            """A power glitch: the node resets (boot-up message, PRE-OPERATIONAL, 402 state lost)."""
            self._on_nmt(0, bytes([0x81, self.node.id]), time.time())

        def reset() -> None:
            """Back to the state after power-on (tests share one fake): fresh physics, hooks off, tool at its
            initial pose, boot-up and PRE-OPERATIONAL with the EDS heartbeat time (so the heartbeat runs
            again after ``stop_heartbeat``), the link restored after ``kill_link``."""
            with self.lock:
                self.physics = MandrelPhysics(self._params, self._geometry, self._emcy, now=time.monotonic())
                self._frozen = False
                self.server.drop = False
                self.server.restore()
                self._abort_next.clear()
                self.world.tool.set_flange_pose(self._initial_B_T_E)
                self.node.data_store.clear()
                self.node.nmt.send_command(0x81)
                self.node.nmt.send_command(0x80)

        def overcurrent() -> None:
            with self.lock:
                self.physics.set_fault(EMCY_OVERCURRENT, "motor overcurrent (hook)")

        def sdo_abort_next(index: int, code: int = 0x08000020) -> None:
            with self.lock:
                self._abort_next[int(index)] = int(code)

        def place_tool(hole: int = 0, offset_m: list | None = None, standoff_m: float = 0.001) -> None:
            self.world.tool.place_at_hole(self.world.workpiece, hole, tuple(offset_m or (0.0, 0.0)), standoff_m)

        def set_flange_pose(pose: list) -> None:
            self.world.tool.set_flange_pose(pose_to_matrix(pose))

        def tool_pose() -> list:
            """The flange pose B_T_E the fake uses now (4x4)."""
            return self.world.tool.B_T_E.tolist()

        return {k: v for k, v in locals().items() if callable(v)}


def _expansion_state(expansion: float) -> int:
    """0x2003 as read: 0 collapsed, 1 fully open, 2 in between (opening or closing)."""
    return 0 if expansion <= 0.001 else 1 if expansion >= 0.999 else 2
