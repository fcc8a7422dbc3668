"""The mandrel/clamp unit (CANopen CiA 301 + CiA 402): the interface the daemon uses and its canopen driver.

Object map: docs/end-effector-protocols.md and the EDS (``mandrel.eds`` in config).  Status comes from the
TPDOs (every 10 ms); the heartbeat is consumed (``heartbeat_misses`` missed periods → fault) and EMCYs turn
into faults with their meaning.  canopen and python-can run their own threads: their callbacks are handed to
the event loop with ``call_soon_threadsafe`` and every blocking SDO transfer runs in a worker thread
(``asyncio.to_thread``), one at a time.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol, runtime_checkable

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from cellctl.config.mandrel import MandrelConfig

from .base import CommandRefused, DeviceFault, DeviceHealth, DeviceTimeout

__all__ = ["MandrelStatus", "MoveResult", "MandrelFault", "Mandrel", "CanopenMandrel", "EMCY_MEANINGS",
           "state_402"]

EMCY_MEANINGS = {
    0x8611: "following error: the axis could not follow its set-point (blocked, or pulling against the "
            "blind side while expanded)",
    0x2310: "motor overcurrent",
    0xFF01: "jam during insertion: insertion force above its limit (mandrel not aligned with the hole, "
            "or an obstruction in it)",
    0xFF02: "clamp force not reached in time (expander not past the blind side, slipping, or target too high)",
}

OBJ_NAMES = {0x1017: "producer heartbeat time", 0x6040: "controlword", 0x6041: "statusword",
             0x6060: "modes of operation", 0x6061: "modes of operation display", 0x607A: "target position",
             0x6064: "position actual", 0x6081: "profile velocity", 0x6083: "profile acceleration",
             0x2001: "clamp force actual", 0x2002: "clamp force target", 0x2003: "expansion",
             0x2004: "insertion force actual", 0x2005: "insertion force limit", 0x2006: "clamp force timeout"}

SW_FAULT, SW_TARGET_REACHED, SW_SP_ACK = 0x0008, 0x0400, 0x1000
RELEASED_FORCE_N = 2.0  # the clamp counts as released below this (load cell noise floor)


def state_402(sw: int) -> str:
    """CiA 402 state from the statusword (bits 0-3, 5, 6)."""
    if sw & 0x4F == 0x00:
        return "NOT READY TO SWITCH ON"
    if sw & 0x4F == 0x40:
        return "SWITCH ON DISABLED"
    if sw & 0x6F == 0x21:
        return "READY TO SWITCH ON"
    if sw & 0x6F == 0x23:
        return "SWITCHED ON"
    if sw & 0x6F == 0x27:
        return "OPERATION ENABLED"
    if sw & 0x6F == 0x07:
        return "QUICK STOP ACTIVE"
    if sw & 0x4F == 0x0F:
        return "FAULT REACTION ACTIVE"
    if sw & 0x4F == 0x08:
        return "FAULT"
    return f"UNKNOWN (statusword 0x{sw:04X})"


class MandrelFault(DeviceFault):
    """EMCY, drive fault, heartbeat or PDO loss. ``emcy_code`` is the EMCY error code (0: none)."""

    def __init__(self, message: str, emcy_code: int = 0):
        super().__init__(message)
        self.emcy_code = emcy_code


@dataclass(frozen=True)
class MandrelStatus:
    """The node as its TPDOs show it (SI units)."""

    statusword: int
    position_m: float
    clamp_force_n: float
    expanded: bool  # the expander fully open (0x2003 reads 1)
    error_register: int
    host_time: float  # monotonic time of the last TPDO
    collapsed: bool = True  # the expander fully closed (0x2003 reads 0; 2 while it opens or closes)

    @property
    def state(self) -> str:
        return state_402(self.statusword)

    @property
    def target_reached(self) -> bool:
        return bool(self.statusword & SW_TARGET_REACHED)

    @property
    def fault(self) -> bool:
        return bool(self.statusword & SW_FAULT) and self.state.startswith("FAULT")


@dataclass(frozen=True)
class MoveResult:
    position_m: float
    peak_insertion_force_n: float  # 0x2004 sampled by SDO while moving (extend only)
    duration_s: float


@runtime_checkable
class Mandrel(Protocol):
    """The mandrel/clamp unit as the daemon drives it; awaitable methods that never block the loop."""

    health: DeviceHealth

    async def connect(self) -> None: ...
    async def extend(self, depth_m: float, insertion_force_limit_n: float | None = None) -> MoveResult: ...
    async def expand(self) -> None: ...
    async def clamp(self, force_n: float) -> float: ...
    async def release(self) -> None: ...
    async def retract(self) -> MoveResult: ...
    async def reset_fault(self) -> None: ...
    def status(self) -> MandrelStatus | None: ...
    async def close(self) -> None: ...


#: connection attempts when python-can's socketcand handshake meets frames in its "< ok >" read
_HANDSHAKE_TRIES = 3


class CanopenMandrel:
    """:class:`Mandrel` over CANopen with the ``canopen`` package on python-can."""

    def __init__(self, cfg: MandrelConfig, name: str = "mandrel"):
        self.cfg = cfg
        self.name = name
        self.health = DeviceHealth(name=name, counters={"tpdo1": 0, "tpdo2": 0, "heartbeats": 0, "emcy": 0,
                                                        "sdo": 0, "sdo_errors": 0})
        self._loop: asyncio.AbstractEventLoop | None = None
        self._network: canopen.Network | None = None
        self._node: canopen.RemoteNode | None = None
        self._sdo_lock = asyncio.Lock()
        self._tick = asyncio.Event()
        self._sw: int | None = None
        self._pos = 0
        self._force = 0
        self._exp = 0
        self._errreg = 0
        self._t_pdo: float | None = None
        self._t_hb: float | None = None
        self._nmt: int | None = None
        self._fault: str | None = None
        self._fault_code = 0
        self._link_fault = False  # the fault is the link's (no TPDO / no heartbeat): it clears with the link
        #: what the driver cleared on its own (drained and journalled by the controller)
        self.recoveries: list[str] = []
        self._hold_force: float | None = None
        self._below_since: float | None = None
        self._watchdog_task: asyncio.Task | None = None
        self.fault_seen_at: float | None = None
        self.last_pdo_latency: list[float] = []  # optional: server timestamp → arrival (bench)

    # ---- link -------------------------------------------------------------------------------------
    async def connect(self) -> None:
        """Open the bus, NMT the node to OPERATIONAL with our heartbeat time, then CiA 402 to OPERATION ENABLED."""
        c = self.cfg
        self._loop = asyncio.get_running_loop()
        if self._fault is not None:  # a fresh link: faults of the old one are gone with it (the node's own
            # drive fault, if any, shows again in its statusword and is reset by _enable_operation)
            self.recoveries.append(f"{self.name}: reconnected, cleared: {self._fault}")
        self._fault, self._fault_code, self._link_fault, self.health.fault = None, 0, False, None
        self._t_pdo = self._t_hb = None
        self._sw, self._nmt, self._below_since, self._hold_force = None, None, None, None
        # python-can's socketcand connect retries for 10 s and then waits for the greeting without a timeout:
        # bound it here (a stuck worker thread ends when the peer closes)
        try:
            async with asyncio.timeout(c.connect_timeout_s):  # not wait_for (gh-86296)
                await asyncio.to_thread(self._open)
        except asyncio.TimeoutError:
            raise DeviceTimeout(f"{self.name}: CAN {c.interface}/{c.channel}"
                                f"{f' at {c.host}:{c.port}' if c.host else ''} did not open within "
                                f"{c.connect_timeout_s:.1f} s (mandrel.connect_timeout_s)") from None
        try:
            await self._wait_heartbeat(c.connect_timeout_s)
            await asyncio.to_thread(setattr, self._node.nmt, "state", "PRE-OPERATIONAL")  # a bus send
            await self._sdo_write(0x1017, round(c.heartbeat_period_s * 1000))
            await self._sdo_write(0x6081, round(c.profile_velocity_m_s * 1e6))
            await self._sdo_write(0x6083, round(c.profile_acceleration_m_s2 * 1e6))
            await self._sdo_write(0x2006, round(c.clamp_timeout_s * 1000))
            await asyncio.to_thread(setattr, self._node.nmt, "state", "OPERATIONAL")
            await self._wait(lambda s: True, c.connect_timeout_s, "first TPDO", faults=False)
            self.health.connected = True
            self._watchdog_task = asyncio.create_task(self._watchdog(), name=f"{self.name}-watchdog")
            await self._enable_operation()
        except BaseException:
            await self.close()
            raise

    def _open(self) -> None:
        c = self.cfg
        net = canopen.Network()
        kw: dict[str, Any] = {"interface": c.interface, "channel": c.channel}
        if c.interface == "socketcand":
            kw.update(host=c.host, port=c.port)
        elif c.interface == "socketcan":
            kw.update(bitrate=c.bitrate)
        node = canopen.RemoteNode(c.node_id, str(c.eds))
        node.sdo.RESPONSE_TIMEOUT = c.sdo_timeout_s
        for attempt in range(_HANDSHAKE_TRIES):
            try:
                net.connect(**kw)
                break
            except (OSError, TimeoutError, Exception) as e:  # python-can raises CanError/OSError/TimeoutError
                # python-can's socketcand client compares the whole first read with "< ok >"; a server that
                # sends its first frames in the same TCP segment fails it (socketcand does; SavvyCAN#495 is
                # the same race): the handshake is tried again, a bounded number of times
                if c.interface == "socketcand" and "Expected '< ok >'" in str(e) and attempt + 1 < _HANDSHAKE_TRIES:
                    try:
                        net.disconnect()
                    except Exception:  # noqa: BLE001 — the half-open bus is dropped either way
                        pass
                    net = canopen.Network()
                    continue
                raise DeviceTimeout(f"{self.name}: cannot open CAN {c.interface}/{c.channel}"
                                    f"{f' at {c.host}:{c.port}' if c.host else ''}: {e}") from e
        net.add_node(node)
        node.tpdo.read(from_od=True)
        node.tpdo[1].add_callback(self._on_tpdo1)
        node.tpdo[2].add_callback(self._on_tpdo2)
        node.nmt.add_heartbeat_callback(self._on_heartbeat)
        node.emcy.add_callback(self._on_emcy)
        self._network, self._node = net, node

    async def close(self) -> None:
        if self._watchdog_task is not None:
            self._watchdog_task.cancel()
            try:
                await self._watchdog_task
            except (asyncio.CancelledError, Exception):  # noqa: BLE001 - closing
                pass
            self._watchdog_task = None
        if self._network is not None:
            net, self._network = self._network, None
            await asyncio.to_thread(net.disconnect)
        self.health.connected = False

    # ---- callbacks (canopen's notifier thread → the loop) ------------------------------------------
    def _post(self, fn: Callable, *args: Any) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:
                pass

    def _on_tpdo1(self, m) -> None:
        self._post(self._tpdo1, m["Statusword"].raw, m["Position actual value"].raw, time.monotonic(), m.timestamp)

    def _on_tpdo2(self, m) -> None:
        self._post(self._tpdo2, m["Clamp force actual"].raw, m["Expansion"].raw, m["Error register"].raw,
                   time.monotonic())

    def _on_heartbeat(self, state: int) -> None:
        self._post(self._heartbeat, state, time.monotonic())

    def _on_emcy(self, entry) -> None:
        self._post(self._emcy, entry.code, entry.register, time.monotonic())

    def _tpdo1(self, sw: int, pos: int, t: float, ts: float | None) -> None:
        self._sw, self._pos, self._t_pdo = sw, pos, t
        self.health.counters["tpdo1"] += 1
        self.health.last_data_monotonic = t
        if ts:
            self.last_pdo_latency.append(time.time() - ts)
            del self.last_pdo_latency[:-2000]
        if sw & SW_FAULT and state_402(sw).startswith("FAULT") and self._fault is None:
            self._set_fault(f"{self.name}: drive in {state_402(sw)}", 0)
        self._notify()

    def _tpdo2(self, force: int, exp: int, errreg: int, t: float) -> None:
        self._force, self._exp, self._errreg = force, exp, errreg
        self.health.counters["tpdo2"] += 1
        hold = self._hold_force
        if hold is not None and self._fault is None:
            if force * 0.1 < self.cfg.clamp_loss_ratio * hold:
                self._below_since = self._below_since or t
                if t - self._below_since >= 0.02:  # two TPDOs in a row
                    self._set_fault(f"{self.name}: clamp force lost: {force * 0.1:.0f} N while holding "
                                    f"{hold:.0f} N (below {self.cfg.clamp_loss_ratio:.0%})", 0)
            else:
                self._below_since = None
        self._notify()

    def _heartbeat(self, state: int, t: float) -> None:
        self._t_hb, prev, self._nmt = t, self._nmt, state
        self.health.counters["heartbeats"] += 1
        # a boot-up (state 0) once connected, or leaving OPERATIONAL after being in it: the node was reset/stopped
        if self.health.connected and (state == 0 or (prev == 5 and state != 5)) and self._fault is None:
            self._set_fault(f"{self.name}: node left OPERATIONAL (heartbeat state {state}: "
                            f"{canopen.nmt.NMT_STATES.get(state, '?')}), it was reset or stopped", 0)
        self._notify()

    def _emcy(self, code: int, register: int, t: float) -> None:
        self.health.counters["emcy"] += 1
        if code & 0xFF00 == 0:
            return  # error reset
        meaning = EMCY_MEANINGS.get(code, "unknown error code")
        self._set_fault(f"{self.name}: EMCY 0x{code:04X}: {meaning} (error register 0x{register:02X})", code,
                        replace=True, t=t)

    def _set_fault(self, message: str, code: int, replace: bool = False, t: float | None = None,
                   link: bool = False) -> None:
        if self._fault is None or (replace and self._fault_code == 0):
            self._fault, self._fault_code = message, code
            self._link_fault = link
            self.fault_seen_at = t or time.monotonic()
            self.health.fault = message
            self._hold_force = None
        self._notify()

    def _notify(self) -> None:
        ev, self._tick = self._tick, asyncio.Event()
        ev.set()

    async def _watchdog(self) -> None:
        c = self.cfg
        hb_limit = c.heartbeat_misses * c.heartbeat_period_s
        while True:
            await asyncio.sleep(min(0.01, hb_limit / 4))
            now = time.monotonic()
            if self._fault is not None:
                if self._link_fault and self._link_healthy(now):
                    self._clear_link_fault()
                continue
            if self._t_hb is not None and now - self._t_hb > hb_limit:
                self._set_fault(f"{self.name}: heartbeat lost: none for {(now - self._t_hb) * 1e3:.0f} ms "
                                f"({c.heartbeat_misses} periods of {c.heartbeat_period_s * 1e3:.0f} ms)", 0,
                                link=True)
                self.health.connected = False
            elif self._t_pdo is not None and now - self._t_pdo > c.pdo_timeout_s:
                self._set_fault(f"{self.name}: no TPDO for {(now - self._t_pdo) * 1e3:.0f} ms "
                                f"(mandrel.pdo_timeout_s {c.pdo_timeout_s * 1e3:.0f} ms)", 0, link=True)

    def _link_healthy(self, now: float) -> bool:
        """TPDOs and heartbeats arriving again, the node OPERATIONAL and its drive not in FAULT."""
        c = self.cfg
        st = self.status()
        return (self._t_pdo is not None and now - self._t_pdo < min(c.pdo_timeout_s, 0.05)
                and self._t_hb is not None and now - self._t_hb < c.heartbeat_period_s * 1.5
                and self._nmt == 5 and st is not None and not st.state.startswith("FAULT"))

    def _clear_link_fault(self) -> None:
        """A link fault clears by itself once the link is healthy again (no operator needed); said in the
        journal through :attr:`recoveries`."""
        was = self._fault
        self._fault, self._fault_code, self._link_fault, self.health.fault = None, 0, False, None
        self.health.connected = self._network is not None
        self.recoveries.append(f"{self.name}: link healthy again, cleared: {was}")

    # ---- SDO --------------------------------------------------------------------------------------
    async def _sdo(self, fn: Callable[[], Any], what: str) -> Any:
        if self._node is None:
            raise DeviceFault(f"{self.name}: not connected")
        async with self._sdo_lock:
            self.health.counters["sdo"] += 1
            try:
                return await asyncio.to_thread(fn)
            except SdoAbortedError as e:
                self.health.counters["sdo_errors"] += 1
                text = f"{self.name}: SDO {what} aborted by the node: 0x{e.code:08X} ({e})"
                if e.code in (0x08000020, 0x08000021, 0x08000022):
                    raise CommandRefused(text) from None
                raise DeviceFault(text) from None
            except SdoCommunicationError as e:
                self.health.counters["sdo_errors"] += 1
                raise DeviceTimeout(f"{self.name}: SDO {what}: no valid answer within "
                                    f"{self.cfg.sdo_timeout_s * 1e3:.0f} ms ({e})") from None

    async def _sdo_write(self, index: int, value: int) -> None:
        what = f"write 0x{index:04X} ({OBJ_NAMES.get(index, '?')}) = {value}"

        def w() -> None:
            self._node.sdo[index].raw = value
        await self._sdo(w, what)

    async def _sdo_read(self, index: int) -> int:
        return await self._sdo(lambda: self._node.sdo[index].raw,
                               f"read 0x{index:04X} ({OBJ_NAMES.get(index, '?')})")

    # ---- waiting ----------------------------------------------------------------------------------
    def status(self) -> MandrelStatus | None:
        if self._sw is None:
            return None
        return MandrelStatus(self._sw, self._pos * 1e-6, self._force * 0.1, self._exp == 1, self._errreg,
                             self._t_pdo or 0.0, collapsed=self._exp == 0)

    async def _wait_heartbeat(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self._t_hb is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DeviceTimeout(f"{self.name}: no heartbeat from node 0x{self.cfg.node_id:02X} within "
                                    f"{timeout:.1f} s (mandrel.connect_timeout_s)")
            ev = self._tick
            try:
                async with asyncio.timeout(remaining):  # not wait_for: 3.11's can swallow a cancellation
                    await ev.wait()
            except asyncio.TimeoutError:
                pass

    async def _wait(self, pred: Callable[[MandrelStatus], bool], timeout: float, what: str,
                    faults: bool = True, since: float | None = None) -> MandrelStatus:
        """The first status (TPDO) that satisfies ``pred`` — received at or after ``since`` when given, so
        that a status sent before a command is not taken for its answer."""
        deadline = time.monotonic() + timeout
        while True:
            if faults and self._fault is not None:
                raise MandrelFault(self._fault, self._fault_code)
            st = self.status()
            if st is not None and (since is None or st.host_time >= since) and pred(st):
                return st
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                desc = "no TPDO yet" if st is None else (f"{st.state}, position {st.position_m * 1e3:.3f} mm, "
                                                         f"clamp force {st.clamp_force_n:.0f} N")
                raise DeviceTimeout(f"{self.name}: {what} not reached within {timeout:.2f} s ({desc})")
            ev = self._tick
            try:
                async with asyncio.timeout(remaining):  # not wait_for: 3.11's can swallow a cancellation
                    await ev.wait()
            except asyncio.TimeoutError:
                pass

    def _require(self) -> None:
        if self._node is None:
            raise DeviceFault(f"{self.name}: not connected")
        if self._fault is not None:
            raise MandrelFault(self._fault, self._fault_code)
        st = self.status()
        if st is None or st.state != "OPERATION ENABLED":
            raise CommandRefused(f"{self.name}: drive is {st.state if st else 'silent'}, not OPERATION ENABLED")

    # ---- CiA 402 ----------------------------------------------------------------------------------
    async def _enable_operation(self) -> None:
        """402 state machine: (fault reset) → shutdown → switch on → enable operation, each confirmed by TPDO."""
        t = 1.0
        st = await self._wait(lambda s: True, t, "statusword", faults=False, since=time.monotonic())
        if st.state.startswith("FAULT"):
            await self._sdo_write(0x6040, 0x80)
            st = await self._wait(lambda s: not s.state.startswith("FAULT"), t, "fault reset", faults=False,
                                  since=time.monotonic())
        if st.state == "OPERATION ENABLED":
            return
        for word, state in ((0x06, "READY TO SWITCH ON"), (0x07, "SWITCHED ON"), (0x0F, "OPERATION ENABLED")):
            await self._sdo_write(0x6040, word)
            await self._wait(lambda s, want=state: s.state == want, t, state, faults=False, since=time.monotonic())

    async def reset_fault(self) -> None:
        """Fault reset (controlword bit 7) and back to OPERATION ENABLED; a link fault needs the heartbeat back."""
        if self._node is None:
            raise DeviceFault(f"{self.name}: not connected")
        c = self.cfg
        if self._t_hb is None or time.monotonic() - self._t_hb > c.heartbeat_misses * c.heartbeat_period_s:
            raise MandrelFault(f"{self.name}: cannot reset: still no heartbeat from the node")
        await self._sdo_write(0x6040, 0x00)
        await self._sdo_write(0x6040, 0x80)
        written = time.monotonic()
        self._fault, self._fault_code, self._link_fault, self.health.fault = None, 0, False, None
        self._below_since = None
        # decided on a status sent after the reset: the last one before it may still say OPERATION ENABLED
        # while the drive is disabled (seen by the fault matrix after a lost clamp and after an EMCY)
        await self._wait(lambda s: not s.state.startswith("FAULT"), 1.0, "fault cleared", faults=False, since=written)
        await self._enable_operation()
        self.health.connected = True

    async def _set_mode(self, mode: int) -> None:
        await self._sdo_write(0x6060, mode)

    async def _move_to(self, target_m: float, what: str, sample_insertion: bool) -> MoveResult:
        c = self.cfg
        target = round(target_m * 1e6)
        t0 = time.monotonic()
        await self._set_mode(1)
        await self._sdo_write(0x607A, target)
        await self._sdo_write(0x6040, 0x1F)  # new set-point (bit 4)
        await self._wait(lambda s: bool(s.statusword & SW_SP_ACK), 0.5, "set-point acknowledge")
        await self._sdo_write(0x6040, 0x0F)
        st = self.status()
        timeout = abs(target_m - st.position_m) / c.profile_velocity_m_s + c.motion_timeout_margin_s
        peak = 0.0
        done = lambda s: s.target_reached and abs(s.position_m - target_m) <= c.position_window_m  # noqa: E731
        deadline = time.monotonic() + timeout
        while True:
            try:
                st = await self._wait(done, 0.02 if sample_insertion else deadline - time.monotonic(), what)
                break
            except DeviceTimeout:
                if time.monotonic() >= deadline:
                    raise
            if sample_insertion:
                peak = max(peak, await self._sdo_read(0x2004) * 0.1)
        if sample_insertion:
            peak = max(peak, await self._sdo_read(0x2004) * 0.1)
        return MoveResult(st.position_m, peak, time.monotonic() - t0)

    # ---- the cycle --------------------------------------------------------------------------------
    async def extend(self, depth_m: float, insertion_force_limit_n: float | None = None) -> MoveResult:
        """Mode 1, move the mandrel to ``depth_m`` (from fully retracted) watching the insertion force; a jam
        (EMCY 0xFF01) raises :class:`MandrelFault`."""
        if not 0 < depth_m <= 0.065:
            raise ValueError(f"{self.name}.extend: depth_m = {depth_m} outside (0, 0.065]")
        self._require()
        if insertion_force_limit_n is not None:
            if not 0 < insertion_force_limit_n <= 200:
                raise ValueError(f"{self.name}.extend: insertion_force_limit_n = {insertion_force_limit_n} "
                                 f"outside (0, 200]")
            await self._sdo_write(0x2005, round(insertion_force_limit_n * 10))
        return await self._move_to(depth_m, f"extension to {depth_m * 1e3:.2f} mm", sample_insertion=True)

    async def expand(self) -> None:
        self._require()
        await self._sdo_write(0x2003, 1)
        await self._wait(lambda s: s.expanded, self.cfg.expand_timeout_s, "expansion")

    async def clamp(self, force_n: float) -> float:
        """Mode −1: pull back against the blind side until ``force_n``; returns the force reached (held)."""
        if not 0 < force_n <= 3000:
            raise ValueError(f"{self.name}.clamp: force_n = {force_n} outside (0, 3000]")
        self._require()
        st = self.status()
        if not st.expanded:
            raise CommandRefused(f"{self.name}: clamp needs the expander open (expand() first)")
        c = self.cfg
        await self._sdo_write(0x2002, round(force_n * 10))
        await self._set_mode(-1)
        st = await self._wait(lambda s: s.target_reached and abs(s.clamp_force_n - force_n) <= c.clamp_tolerance_n,
                              c.clamp_timeout_s + c.motion_timeout_margin_s, f"clamp force {force_n:.0f} N")
        self._hold_force = force_n
        self._below_since = None
        return st.clamp_force_n

    async def release(self) -> None:
        """Clamp force target 0, wait for the force to go, collapse the expander, back to mode 1."""
        self._hold_force = None
        self._require()
        c = self.cfg
        st = self.status()
        if st.clamp_force_n > c.clamp_tolerance_n or (await self._sdo_read(0x6061)) == -1:
            await self._sdo_write(0x2002, 0)
            await self._set_mode(-1)
            await self._wait(lambda s: s.clamp_force_n <= RELEASED_FORCE_N, c.clamp_timeout_s, "clamp released")
        await self._sdo_write(0x2003, 0)
        # fully closed, not merely no longer fully open: drawing the pin out with the expander half open
        # would drag it through the bore (seen by the fault matrix, harness/faults)
        await self._wait(lambda s: s.collapsed, c.expand_timeout_s, "expander collapsed")
        await self._set_mode(1)

    async def retract(self) -> MoveResult:
        self._require()
        if not self.status().collapsed:
            raise CommandRefused(f"{self.name}: retract with the expander open would pull the workpiece: "
                                 f"release() first")
        return await self._move_to(0.0, "retraction to 0", sample_insertion=False)
