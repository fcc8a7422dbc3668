"""What every device driver shares: its health as the supervisor sees it, and its errors."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["DeviceHealth", "DeviceError", "DeviceFault", "DeviceTimeout", "CommandRefused"]


class DeviceError(Exception):
    """Base of every driver error; the message names the device and what happened."""


class DeviceFault(DeviceError):
    """The device reports a fault, or its link died (watchdog)."""


class DeviceTimeout(DeviceError):
    """The device did not answer within the configured time."""


class CommandRefused(DeviceError):
    """A command the device cannot accept in its current state (e.g. during a protective stop)."""


@dataclass
class DeviceHealth:
    """The health of one device link, as shown in the daemon's status."""

    name: str
    connected: bool = False
    fault: str | None = None
    last_data_monotonic: float | None = None
    counters: dict[str, int] = field(default_factory=dict)

    def data_age(self, now: float | None = None) -> float | None:
        if self.last_data_monotonic is None:
            return None
        return (time.monotonic() if now is None else now) - self.last_data_monotonic

    def as_dict(self) -> dict[str, object]:
        age = self.data_age()
        return {"name": self.name, "connected": self.connected, "fault": self.fault,
                "data_age_s": None if age is None else round(age, 4), "counters": dict(self.counters)}
