"""The drill unit (spindle VFD + feed axis) on Modbus RTU: the interface the daemon uses and its pymodbus driver.

Register map: docs/end-effector-protocols.md (addresses from config, ``drill.registers``).  The driver
polls the unit's input registers every ``poll_period_s`` (10 ms by default, so a stall is seen within
50 ms), configures the unit's own comm timeout at connect (a dead daemon stops the spindle), and never
blocks the event loop (pymodbus' asyncio serial client).
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

from pymodbus import FramerType
from pymodbus.client import AsyncModbusSerialClient
from pymodbus.exceptions import ModbusException

from cellctl.config.drill import DrillConfig

from .base import CommandRefused, DeviceFault, DeviceHealth, DeviceTimeout

__all__ = ["DrillStatus", "DrillResult", "DrillFault", "DrillUnit", "ModbusDrillUnit", "FAULT_MESSAGES",
           "CTRL_ENABLE", "CTRL_SPINDLE_RUN", "CTRL_FEED_ADVANCE", "CTRL_FEED_RETRACT", "CTRL_FAULT_RESET"]

CTRL_ENABLE, CTRL_SPINDLE_RUN, CTRL_FEED_ADVANCE, CTRL_FEED_RETRACT, CTRL_FAULT_RESET = 1, 2, 4, 8, 16

FAULT_MESSAGES = {
    1: "stall/overcurrent: the spindle current stayed above its limit (feed too fast for the material, "
       "blunt or seized drill)",
    2: "feed following error: the feed axis could not follow its command (obstruction, or thrust beyond "
       "the axis' force)",
    3: "spindle over-temperature: let the motor cool down and check its cooling",
    4: "comm timeout: the unit heard no request within its comm_timeout and stopped itself",
    5: "emergency stop input active: release the emergency stop, then reset",
}

MODBUS_EXCEPTIONS = {1: "illegal function", 2: "illegal data address", 3: "illegal data value",
                     4: "slave device failure (the unit refuses writes while it is in fault)"}


class DrillFault(DeviceFault):
    """The unit reported a fault, the driver saw a stall, or the link died. ``code``: the unit's fault code
    (0 when the driver itself detected the problem)."""

    def __init__(self, message: str, code: int = 0):
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class DrillStatus:
    """One poll of the unit's input registers, in SI units."""

    ready: bool
    at_speed: bool
    at_depth: bool
    home: bool
    moving: bool
    fault: bool
    breakthrough: bool
    speed_rpm: int
    feed_position_m: float
    current_a: float
    thrust_n: float
    fault_code: int
    heartbeat: int
    host_time: float

    @classmethod
    def decode(cls, v: dict[str, int], host_time: float) -> "DrillStatus":
        st = v["status"]
        return cls(ready=bool(st & 1), at_speed=bool(st & 2), at_depth=bool(st & 4), home=bool(st & 8),
                   moving=bool(st & 16), fault=bool(st & 32), breakthrough=bool(st & 64),
                   speed_rpm=v["spindle_speed"], feed_position_m=v["feed_position"] * 1e-5,
                   current_a=v["spindle_current"] * 0.01, thrust_n=v["thrust"] * 0.1,
                   fault_code=v["fault_code"], heartbeat=v["heartbeat"], host_time=host_time)

    @property
    def fault_message(self) -> str | None:
        if not self.fault:
            return None
        return f"drill fault {self.fault_code}: " + FAULT_MESSAGES.get(self.fault_code, "unknown fault code")

    @property
    def safe(self) -> bool:
        """Spindle stopped and feed at home."""
        return self.speed_rpm == 0 and self.home


@dataclass(frozen=True)
class DrillResult:
    """What one drilling cycle did."""

    breakthrough: bool
    breakthrough_depth_m: float | None  # feed position when the unit first reported BREAKTHROUGH
    depth_reached_m: float
    peak_thrust_n: float
    peak_current_a: float
    duration_s: float  # whole cycle, spindle start to spindle off
    feed_s: float  # FEED_ADVANCE to FEED_AT_DEPTH
    #: the feed as polled, for the job report: (s since FEED_ADVANCE, feed position m, thrust N, current A,
    #: spindle rpm) per poll, at most CURVE_MAX rows (cellctl.report.traces thins it further)
    curve: tuple[tuple[float, float, float, float, int], ...] = ()


CURVE_MAX = 20000


@runtime_checkable
class DrillUnit(Protocol):
    """The drill unit as the daemon drives it; every method is awaitable and never blocks the loop."""

    health: DeviceHealth

    async def connect(self) -> None: ...
    async def enable(self) -> None: ...
    async def drill(self, depth_m: float, feed_rate_m_s: float, speed_rpm: float) -> DrillResult: ...
    async def stop(self) -> DrillStatus: ...
    async def reset_fault(self) -> None: ...
    def status(self) -> DrillStatus | None: ...
    async def close(self, safe: bool = True) -> None: ...


class ModbusDrillUnit:
    """:class:`DrillUnit` over Modbus RTU with pymodbus (asyncio serial client on pyserial)."""

    def __init__(self, cfg: DrillConfig, name: str = "drill"):
        self.cfg = cfg
        self.name = name
        self.health = DeviceHealth(name=name, counters={"polls": 0, "poll_errors": 0, "exceptions": 0,
                                                        "stalls_seen": 0, "faults": 0})
        self._client: AsyncModbusSerialClient | None = None
        self._lock = asyncio.Lock()
        self._status: DrillStatus | None = None
        self._tick = asyncio.Event()
        self._tasks: list[asyncio.Task] = []
        self._link_fault: str | None = None
        self._last_ok: float | None = None
        self._hb_changed: float | None = None
        self._control = 0
        self._hold = cfg.registers.holding
        inp = cfg.registers.input.model_dump()
        self._in_lo = min(inp.values())
        self._in_count = max(inp.values()) - self._in_lo + 1
        self._in_names = inp
        self._last_error = "none"
        self.fault_seen_at: float | None = None  # monotonic time the driver first knew of the last fault
        #: what the driver cleared on its own (drained and journalled by the controller)
        self.recoveries: list[str] = []
        self._cycle_active = False  # a drilling cycle runs: a fault then is the cycle's, never cleared here
        self._clearing: asyncio.Task | None = None
        self._last_clear_try = 0.0

    # ---- link -------------------------------------------------------------------------------------
    async def connect(self) -> None:
        c = self.cfg
        self._client = AsyncModbusSerialClient(
            c.port, framer=FramerType.RTU, baudrate=c.baudrate, parity=c.parity, stopbits=c.stopbits,
            timeout=c.request_timeout_s, retries=c.retries, reconnect_delay=0, name=self.name)
        try:
            if not await self._client.connect():
                raise DeviceTimeout(f"{self.name}: cannot open the serial port {c.port!r} (drill.port)")
            self._link_fault = None
            self.health.fault = None
            self._status = None
            self._hb_changed = None
            st = None
            for attempt in range(3):  # a stale frame on a fresh line costs one answer; more is a real error
                try:
                    st = await self._poll_once()
                    break
                except (DeviceTimeout, DeviceFault):
                    if attempt == 2:
                        raise
                    await asyncio.sleep(c.poll_period_s)
            if st.fault:
                await self._clear_latched_fault(st)
            await self._write({"current_limit": round(c.current_limit_a * 100), "comm_timeout": c.comm_timeout_ms})
            back = await self._read_holding(["current_limit", "comm_timeout"])
            if back != [round(c.current_limit_a * 100), c.comm_timeout_ms]:
                raise DeviceFault(f"{self.name}: current_limit/comm_timeout read back {back}, wrote "
                                  f"{[round(c.current_limit_a * 100), c.comm_timeout_ms]}")
            await self._poll_once()
        except BaseException:
            await self.close(safe=False)  # a failed connect leaves nothing open
            raise
        self.health.connected = True
        self._tasks = [asyncio.create_task(self._poll_loop(), name=f"{self.name}-poll"),
                       asyncio.create_task(self._watchdog(), name=f"{self.name}-watchdog")]

    async def _clear_latched_fault(self, st: DrillStatus) -> None:
        """A fault the unit latched while nobody drove it (after a daemon restart: fault 4, comm timeout, whose
        cause — the silent link — is gone now that we talk to it).  Its fault reaction has already stopped
        the spindle and sent the feed home; wait for that, then FAULT_RESET.  A cause still present (e-stop
        input, over-temperature) fails the connect and says which."""
        c = self.cfg
        was = st.fault_message

        async def poll_until(pred: Callable[[DrillStatus], bool], timeout: float) -> DrillStatus:
            deadline = time.monotonic() + timeout
            cur = await self._poll_once()  # no poll loop yet: this polls (and feeds the unit's comm timeout)
            while not pred(cur) and time.monotonic() < deadline:
                await asyncio.sleep(c.poll_period_s)
                cur = await self._poll_once()
            return cur

        st = await poll_until(lambda s: s.safe, c.home_timeout_s)
        await self._set_control(CTRL_FAULT_RESET | CTRL_ENABLE)
        await self._set_control(CTRL_ENABLE)
        st = await poll_until(lambda s: not s.fault, 1.0)
        if st.fault:
            raise DrillFault(f"{self.name}: the unit is in fault and its cause is still present "
                             f"({st.fault_message}); clear the cause, then reset", st.fault_code)
        self.health.counters["faults_cleared"] = self.health.counters.get("faults_cleared", 0) + 1
        self.recoveries.append(f"{self.name}: cleared the unit's latched fault at connect ({was})")

    async def close(self, safe: bool = True) -> None:
        """Close the link; ``safe``: first bring the unit to its safe state.  ``safe=False`` drops the link
        as a dead daemon would (the unit's comm timeout then stops it)."""
        if safe and self._client is not None and self._link_fault is None:
            try:
                await self.stop()
            except (DeviceFault, DeviceTimeout):
                pass
        if self._clearing is not None and not self._clearing.done():
            self._tasks.append(self._clearing)
        self._clearing = None
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):  # noqa: BLE001 - closing
                pass
        self._tasks = []
        if self._client is not None:
            self._client.close()
            self._client = None
        self.health.connected = False

    async def _poll_loop(self) -> None:
        period = self.cfg.poll_period_s
        next_t = time.monotonic()
        while True:
            next_t += period
            try:
                await self._poll_once()
            except Exception as e:  # noqa: BLE001 - counted and reported by the watchdog (link fault)
                self.health.counters["poll_errors"] += 1
                self._last_error = f"{type(e).__name__}: {e}"
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()
                delay = 0
            await asyncio.sleep(delay)

    async def _watchdog(self) -> None:
        """No valid answer, or a heartbeat that stopped counting, for ``link_timeout_s`` → link fault."""
        lt = self.cfg.link_timeout_s
        while self._link_fault is None:
            await asyncio.sleep(min(self.cfg.poll_period_s, lt / 4))
            now = time.monotonic()
            if self._last_ok is not None and now - self._last_ok > lt:
                self._set_link_fault(f"{self.name}: no valid answer from the unit for {lt * 1e3:.0f} ms "
                                     f"(drill.link_timeout_s) on {self.cfg.port}: link lost or unit dead "
                                     f"(last error: {self._last_error})")
            elif self._hb_changed is not None and now - self._hb_changed > lt:
                self._set_link_fault(f"{self.name}: the unit answers but its heartbeat register stopped "
                                     f"counting for {lt * 1e3:.0f} ms: unit firmware stuck")

    async def _clear_comm_timeout(self, st: DrillStatus) -> None:
        try:
            await self._set_control(CTRL_FAULT_RESET | CTRL_ENABLE)
            await self._set_control(CTRL_ENABLE)
        except (DeviceFault, DeviceTimeout, CommandRefused) as exc:
            self._last_error = f"clearing the comm timeout: {exc}"
            return
        self.health.counters["faults_cleared"] = self.health.counters.get("faults_cleared", 0) + 1
        self.recoveries.append(f"{self.name}: cleared the unit's comm-timeout fault, the link answers again "
                               f"({st.fault_message})")

    def _clear_link_fault(self) -> None:
        """The unit answers again with a counting heartbeat: the link fault clears by itself (no operator
        needed).  A fault the unit latched meanwhile (comm timeout) stays in its status until a reset."""
        was, self._link_fault = self._link_fault, None
        self.health.connected = True
        self._hb_changed = time.monotonic()
        self.recoveries.append(f"{self.name}: link healthy again, cleared: {was}")
        self._tasks = [t for t in self._tasks if not t.done()]
        if not any(t.get_name().endswith("-watchdog") for t in self._tasks):
            self._tasks.append(asyncio.get_running_loop().create_task(self._watchdog(), name=f"{self.name}-watchdog"))

    def _set_link_fault(self, message: str) -> None:
        if self._link_fault is None:
            self._link_fault = message
            self.fault_seen_at = time.monotonic()
            self.health.fault = message
            self.health.connected = False
            self.health.counters["faults"] += 1
            self._notify()

    def _notify(self) -> None:
        ev, self._tick = self._tick, asyncio.Event()
        ev.set()

    async def _poll_once(self) -> DrillStatus:
        regs = await self._request(self._client.read_input_registers, self._in_lo, count=self._in_count,
                                   what=f"input registers {self._in_lo}..{self._in_lo + self._in_count - 1}")
        now = time.monotonic()
        if len(regs.registers) < self._in_count:
            raise DeviceTimeout(f"{self.name}: a short answer to the input registers ({len(regs.registers)} of "
                                f"{self._in_count}): a stale or mismatched frame")
        values = {name: regs.registers[addr - self._in_lo] for name, addr in self._in_names.items()}
        st = DrillStatus.decode(values, now)
        prev = self._status
        if prev is None or st.heartbeat != prev.heartbeat:
            self._hb_changed = now
        if st.fault and (prev is None or not prev.fault):
            self.fault_seen_at = now
            self.health.counters["faults"] += 1
        self._status = st
        self._last_ok = now
        if self._link_fault is not None and prev is not None and st.heartbeat != prev.heartbeat \
                and self._tasks:
            self._clear_link_fault()
        if st.fault and st.fault_code == 4 and self._link_fault is None and not self._cycle_active and self._tasks \
                and (self._clearing is None or self._clearing.done()) and now - self._last_clear_try > 1.0:
            # comm timeout: its cause (no request) is gone, since this poll was answered; nothing runs
            self._last_clear_try = now
            self._clearing = asyncio.get_running_loop().create_task(self._clear_comm_timeout(st),
                                                                     name=f"{self.name}-clear-fault")
        self.health.last_data_monotonic = now
        self.health.counters["polls"] += 1
        self.health.fault = self._link_fault or st.fault_message
        self._notify()
        return st

    async def _request(self, fn: Callable, *args, what: str, **kw):
        if self._client is None:
            raise DeviceFault(f"{self.name}: not connected")
        async with self._lock:
            try:
                rr = await fn(*args, device_id=self.cfg.slave_id, **kw)
            except ModbusException as e:
                raise DeviceTimeout(f"{self.name}: no valid answer to {what} on {self.cfg.port} within "
                                    f"{self.cfg.request_timeout_s * 1e3:.0f} ms × {self.cfg.retries + 1} "
                                    f"tries ({e})") from None
        if rr.isError():
            self.health.counters["exceptions"] += 1
            code = getattr(rr, "exception_code", None)
            text = f"{self.name}: Modbus exception {code} ({MODBUS_EXCEPTIONS.get(code, 'unknown')}) on {what}"
            if code == 4:
                raise CommandRefused(text)
            raise DeviceFault(text)
        return rr

    async def _write(self, values: dict[str, int]) -> None:
        """Write holding registers by name; one 0x10 request when their addresses are contiguous."""
        items = sorted((getattr(self._hold, k), k, v) for k, v in values.items())
        for name, v in values.items():
            if not 0 <= v <= 0xFFFF:
                raise ValueError(f"{self.name}: {name} = {v} does not fit a 16-bit register")
        addrs = [a for a, _, _ in items]
        what = "holding " + ", ".join(f"{k}@{a}={v}" for a, k, v in items)
        if len(items) > 1 and addrs == list(range(addrs[0], addrs[0] + len(addrs))):
            await self._request(self._client.write_registers, addrs[0], [v for _, _, v in items], what=what)
        else:
            for a, k, v in items:
                await self._request(self._client.write_register, a, v, what=f"holding {k}@{a}={v}")

    async def _read_holding(self, names: list[str]) -> list[int]:
        out = []
        for n in names:
            a = getattr(self._hold, n)
            rr = await self._request(self._client.read_holding_registers, a, count=1, what=f"holding {n}@{a}")
            out.append(rr.registers[0])
        return out

    async def _set_control(self, bits: int) -> None:
        await self._write({"control": bits})
        self._control = bits

    # ---- waiting ----------------------------------------------------------------------------------
    def status(self) -> DrillStatus | None:
        return self._status

    async def _next_status(self, deadline: float) -> DrillStatus:
        ev = self._tick
        remaining = deadline - time.monotonic()
        if remaining > 0:
            try:
                async with asyncio.timeout(remaining):  # not wait_for: 3.11's can swallow a cancellation
                    await ev.wait()
            except asyncio.TimeoutError:
                pass
        return self._status

    def _check(self, st: DrillStatus) -> None:
        if self._link_fault:
            raise DrillFault(self._link_fault)
        if st.fault:
            raise DrillFault(st.fault_message, st.fault_code)

    async def _wait(self, pred: Callable[[DrillStatus], bool], timeout: float, what: str,
                    watch: Callable[[DrillStatus], None] | None = None, faults: bool = True) -> DrillStatus:
        deadline = time.monotonic() + timeout
        st = self._status
        while True:
            if faults:
                self._check(st)
            elif self._link_fault:
                raise DrillFault(self._link_fault)
            if watch is not None:
                watch(st)
            if pred(st):
                return st
            if time.monotonic() >= deadline:
                raise DeviceTimeout(f"{self.name}: {what} not reached within {timeout:.2f} s (status: "
                                    f"speed {st.speed_rpm} rpm, feed {st.feed_position_m * 1e3:.2f} mm, "
                                    f"fault {st.fault_code})")
            st = await self._next_status(deadline)

    # ---- commands ---------------------------------------------------------------------------------
    async def enable(self) -> None:
        self._require_link()
        await self._set_control(CTRL_ENABLE)
        await self._wait(lambda s: s.ready, 1.0, "READY")

    async def reset_fault(self) -> None:
        """FAULT_RESET rising edge; raises :class:`DrillFault` if the cause is still there."""
        self._require_link()
        await self._set_control(CTRL_FAULT_RESET | CTRL_ENABLE)
        await self._set_control(CTRL_ENABLE)
        # two fresh polls: the reset has been processed by the unit
        deadline = time.monotonic() + 1.0
        st = await self._next_status(deadline)
        st = await self._next_status(deadline)
        if st.fault:
            raise DrillFault(f"{self.name}: reset refused, the cause is still present: {st.fault_message}",
                             st.fault_code)

    def _require_link(self) -> None:
        if self._client is None:
            raise DeviceFault(f"{self.name}: not connected")
        if self._link_fault:
            raise DrillFault(self._link_fault)

    async def stop(self) -> DrillStatus:
        """The safe state: spindle off and feed home (from any state, also after a fault: the unit's fault
        reaction does the same and writes are then refused)."""
        self._require_link()
        st = self._status
        if st is None or not st.fault:
            try:
                await self._set_control(CTRL_ENABLE | CTRL_FEED_RETRACT)
            except CommandRefused:
                pass  # faulted meanwhile: the unit stops and retracts on its own
        c = self.cfg
        return await self._wait(lambda s: s.safe, c.home_timeout_s, "safe state (spindle stopped, feed home)",
                                faults=False)

    async def drill(self, depth_m: float, feed_rate_m_s: float, speed_rpm: float) -> DrillResult:
        """One full drilling cycle (docs/end-effector-protocols.md): spindle up to speed, feed to
        ``depth_m`` from home at ``feed_rate_m_s``, feed home, spindle off.

        A fault or a stall on the way brings the unit to its safe state, then raises :class:`DrillFault`.
        """
        interlock = getattr(self, "interlock", None)  # cellctl.drivers.interlock.ToolInterlock, set by the daemon
        if interlock is not None:
            interlock.check_spindle()  # the spindle never runs unless the cell is clamped
        for name, v, hi in (("depth_m", depth_m, 0.65535), ("feed_rate_m_s", feed_rate_m_s, 0.65535),
                            ("speed_rpm", speed_rpm, 65535)):
            if not 0 < v <= hi:
                raise ValueError(f"{self.name}.drill: {name} = {v} outside (0, {hi}]")
        self._require_link()
        st = self._status
        if st.fault:
            raise CommandRefused(f"{self.name}: cannot drill, the unit is in fault: {st.fault_message}")
        c = self.cfg
        t0 = time.monotonic()
        speed = round(speed_rpm)
        peaks = {"thrust": 0.0, "current": 0.0, "bt": None, "feeding": False, "since": math.inf}
        curve: list[tuple[float, float, float, float, int]] = []
        t_feed = t0

        def watch(s: DrillStatus) -> None:
            if peaks["feeding"] and s.host_time >= peaks["since"]:
                peaks["thrust"] = max(peaks["thrust"], s.thrust_n)
                peaks["current"] = max(peaks["current"], s.current_a)
                if s.breakthrough and peaks["bt"] is None:
                    peaks["bt"] = s.feed_position_m
                if len(curve) < CURVE_MAX:
                    curve.append((s.host_time - t_feed, s.feed_position_m, s.thrust_n, s.current_a, s.speed_rpm))
                stalled = s.speed_rpm < c.stall_speed_ratio * speed or s.current_a >= c.current_limit_a
                if stalled:
                    self.health.counters["stalls_seen"] += 1
                    self.fault_seen_at = time.monotonic()
                    raise _Stall(f"{self.name}: stall at feed {s.feed_position_m * 1e3:.2f} mm: spindle "
                                 f"{s.speed_rpm} rpm of {speed}, current {s.current_a:.2f} A (limit "
                                 f"{c.current_limit_a:.2f} A); feed too fast for the material or a blunt drill")

        self._cycle_active = True
        try:
            await self._write({"spindle_speed_sp": speed, "feed_rate_sp": round(feed_rate_m_s * 1e5),
                               "depth_sp": round(depth_m * 1e5)})
            await self._set_control(CTRL_ENABLE | CTRL_SPINDLE_RUN)
            await self._wait(lambda s: s.at_speed, c.spin_up_timeout_s, "SPINDLE_AT_SPEED")
            t_feed = time.monotonic()
            await self._set_control(CTRL_ENABLE | CTRL_SPINDLE_RUN | CTRL_FEED_ADVANCE)
            # watched from the first status polled after FEED_ADVANCE reached the unit (polls and writes
            # share the link's lock): an older one still shows the last cycle's latched BREAKTHROUGH, which
            # read as a breakthrough at 0.0 mm on every hole after the first
            peaks["since"] = time.monotonic()
            peaks["feeding"] = True
            st = await self._wait(lambda s: s.at_depth and s.feed_position_m >= depth_m - 2e-5,
                                  depth_m / feed_rate_m_s + c.feed_timeout_margin_s, "FEED_AT_DEPTH", watch)
            feed_s = time.monotonic() - t_feed
            peaks["feeding"] = False
            depth = st.feed_position_m
            await self._set_control(CTRL_ENABLE | CTRL_SPINDLE_RUN | CTRL_FEED_RETRACT)
            await self._wait(lambda s: s.home, c.home_timeout_s, "FEED_HOME")
            await self._set_control(CTRL_ENABLE)
            await self._wait(lambda s: s.speed_rpm == 0, c.spin_up_timeout_s, "spindle stopped")
        except _Stall as e:
            await self._safe_after_fault()
            raise DrillFault(str(e)) from None
        except (DrillFault, DeviceTimeout, CommandRefused):
            await self._safe_after_fault()
            raise
        except asyncio.CancelledError:
            await asyncio.shield(self._safe_after_fault())
            raise
        finally:
            self._cycle_active = False
        return DrillResult(breakthrough=peaks["bt"] is not None, breakthrough_depth_m=peaks["bt"],
                           depth_reached_m=depth, peak_thrust_n=peaks["thrust"], peak_current_a=peaks["current"],
                           duration_s=time.monotonic() - t0, feed_s=feed_s, curve=tuple(curve))

    async def _safe_after_fault(self) -> None:
        if self._link_fault:
            return  # nothing reaches the unit; its comm timeout stops it
        try:
            await self.stop()
        except (DeviceFault, DeviceTimeout):
            pass


class _Stall(Exception):
    pass
