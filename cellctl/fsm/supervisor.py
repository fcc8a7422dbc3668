"""Device supervision: the cell's devices seen through their one lifecycle (``connect(timeout)``,
``close()``, ``health``), their faults turned into typed events for the statechart.

The controller never parses a device name out of an error text: a connection that fails, a driver that
reports a fault, a link that goes silent, all become :class:`DeviceFaulted` (``device``, ``why``); a robot
safety stop seen on the arm's RTDE state stream becomes :class:`SafetyStop`.  RTDE's safety codes are
decoded here and only here (:func:`safety_stop_reason`).
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any, Mapping

from cellctl.drivers.arm import ArmState
from cellctl.drivers.base import Device

__all__ = ["DeviceFaulted", "SafetyStop", "DeviceSupervisor", "safety_stop_reason", "describe_failure"]


@dataclass(frozen=True)
class DeviceFaulted:
    """A device cannot be used: its connection failed, its driver reports a fault, or its link died."""

    device: str
    why: str

    @property
    def reason(self) -> str:
        return f"{self.device}: {self.why}"


@dataclass(frozen=True)
class SafetyStop:
    """The robot controller stopped the arm on its own (protective, emergency, safeguard stop, safety fault)."""

    reason: str


def safety_stop_reason(state: ArmState | None) -> str | None:
    """Why the robot controller is stopping the arm on its own (RTDE safety bits / safety mode), or None."""
    if state is None:
        return None
    if state.emergency_stop or state.safety_mode in (6, 7):
        return f"robot emergency stop (safety_mode {state.safety_mode})"
    if state.protective_stop or state.safety_mode == 3:
        return f"robot protective stop (safety_mode {state.safety_mode})"
    if state.safety_mode == 5:
        return "robot safeguard stop (safety_mode 5)"
    if state.safety_mode in (8, 9):
        return f"robot safety fault (safety_mode {state.safety_mode})"
    return None


def describe_failure(exc: BaseException) -> str:
    if isinstance(exc, asyncio.TimeoutError):
        return "timed out"
    return f"{type(exc).__name__}: {exc}"


class DeviceSupervisor:
    """The cell's devices by name (``arm`` first); connects them in parallel and checks their health."""

    def __init__(self, devices: Mapping[str, Device], connect_timeout_s: Mapping[str, float],
                 first_state_timeout_s: float = 2.0, stale_after_s: float = 1.0, journal: Any = None):
        if "arm" not in devices:
            raise ValueError("the cell needs an 'arm' device")
        self.devices = dict(devices)
        #: the journal (:class:`cellctl.journal.Journal`) is supervised as device ``journal``: one that cannot
        #: write is a fault, and the cause that keeps the cell from running until its backlog is written
        self.journal = journal
        self.connect_timeout_s = dict(connect_timeout_s)
        self.first_state_timeout_s = first_state_timeout_s
        self.stale_after_s = stale_after_s

    @property
    def arm(self) -> Any:
        return self.devices["arm"]

    def tools(self) -> dict[str, Any]:
        return {n: d for n, d in self.devices.items() if n != "arm"}

    async def connect_all(self) -> list[DeviceFaulted]:
        """Connect every device in parallel, each within its timeout; the failures, one event per device."""
        names = list(self.devices)
        results = await asyncio.gather(*(self._connect(n) for n in names), return_exceptions=True)
        failed: list[DeviceFaulted] = []
        for name, r in zip(names, results):
            if isinstance(r, asyncio.CancelledError):
                raise r
            if isinstance(r, BaseException):
                failed.append(DeviceFaulted(name, f"cannot connect ({describe_failure(r)})"))
        return failed

    async def connect(self, name: str) -> None:
        """(Re)connect one device within its timeout (the arm: until its first state arrives)."""
        await self._connect(name)

    async def _connect(self, name: str) -> None:
        dev = self.devices[name]
        t = self.connect_timeout_s.get(name, 5.0)
        try:
            await dev.close()
        except Exception:  # noqa: BLE001 — a fresh start; nothing to close is fine
            pass
        # the driver honours its own timeout; this bound is the backstop against one that hangs
        async with asyncio.timeout(1.5 * t + 0.5):  # not wait_for: 3.11's can swallow a cancellation
            await dev.connect(t)
        if name == "arm":
            loop = asyncio.get_running_loop()
            deadline = loop.time() + self.first_state_timeout_s
            while dev.state is None:
                if loop.time() > deadline:
                    raise TimeoutError(f"connected but sent no state within {self.first_state_timeout_s} s")
                await asyncio.sleep(0.01)

    async def close_all(self, timeout: float) -> dict[str, str]:
        """Close every device (each bounded); what failed, by device."""
        failed: dict[str, str] = {}
        for name, dev in self.devices.items():
            try:
                async with asyncio.timeout(timeout):  # not wait_for (gh-86296)
                    await dev.close()
            except Exception as exc:  # noqa: BLE001 — shutdown goes on
                failed[name] = describe_failure(exc)
        return failed

    def check(self) -> DeviceFaulted | None:
        """The first device that cannot be used now (a fault, a lost link, stale arm states), or None."""
        for name, dev in self.devices.items():
            h = dev.health
            if h.fault:
                return DeviceFaulted(name, str(h.fault))
            if not h.connected:
                return DeviceFaulted(name, "link lost")
            if name == "arm":
                age = h.data_age()
                if age is not None and age > self.stale_after_s:
                    return DeviceFaulted(name, f"no state for {age:.2f} s")
        return None

    def journal_fault(self) -> DeviceFaulted | None:
        """The journal cannot write (its records wait in memory), or None.  Not part of :meth:`check`: the
        controller raises it at the write that fails and probes the journal itself (its ``flush``)."""
        if self.journal is None or self.journal.writable:
            return None
        return DeviceFaulted("journal", self.journal.unwritable_reason(named=False))

    def cause(self) -> str | None:
        """Why the cell cannot run now (the operator's words), or None when every device is ready."""
        if self.journal is not None and not self.journal.writable:
            return self.journal.unwritable_reason()
        for name, dev in self.tools().items():
            if not dev.health.connected:
                return f"the {name} unit is not connected ({dev.health.fault or 'no link'})"
            if dev.health.fault:
                return f"the {name} unit reports a fault: {dev.health.fault}"
        h = self.arm.health
        if not h.connected:
            return f"the arm is not connected ({h.fault or 'no link'})"
        if h.fault:
            return f"the arm reports a fault: {h.fault}"
        stop = safety_stop_reason(self.arm.state)
        if stop:
            return f"{stop} still active: clear it at the robot (teach pendant) first; cellctl never clears it"
        if self.arm.state is None:
            return "no state from the arm yet"
        age = h.data_age()
        if age is not None and age >= self.stale_after_s:
            return f"no state from the arm for {age:.2f} s"
        return None

    def needs_reconnect(self) -> bool:
        return any(not d.health.connected for d in self.devices.values())
