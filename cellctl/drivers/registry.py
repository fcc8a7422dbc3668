"""One registry builds every device of the cell from its config section, picking the backend by the
section's ``kind`` key (as python-can picks its interface): ``robot.kind: ur_rtde``, ``drill.kind:
modbus_rtu``, ``mandrel.kind: canopen``.  A driver that cannot be built (a missing library, a bad setting)
becomes :class:`~cellctl.drivers.base.Unavailable` with the reason, so the cell faults naming it instead
of crashing.

Every device comes out with the one lifecycle of :class:`~cellctl.drivers.base.Device`
(``connect(timeout)``, ``close()``, ``health``): a driver whose ``connect()`` bounds itself by its own
config is given the timeout by :class:`TimedConnect`, a thin adapter that leaves the driver untouched.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from .base import Device, Unavailable

__all__ = ["Backend", "DeviceRegistry", "TimedConnect", "default_registry", "DEFAULT_KINDS"]

#: the backend of each role when its config section names none
DEFAULT_KINDS = {"arm": "ur_rtde", "drill": "modbus_rtu", "mandrel": "canopen", "camera": "dv"}


class TimedConnect:
    """The lifecycle's ``connect(timeout)`` for a driver whose ``connect()`` takes no timeout; every other
    attribute is the driver's own."""

    def __init__(self, driver: Any):
        self.driver = driver

    @property
    def health(self) -> Any:
        return self.driver.health

    async def connect(self, timeout: float | None = None) -> None:
        if timeout is None:
            await self.driver.connect()
        else:
            async with asyncio.timeout(timeout):  # not wait_for: 3.11's can swallow a cancellation
                await self.driver.connect()

    async def close(self) -> None:
        await self.driver.close()

    def __getattr__(self, name: str) -> Any:
        if name == "driver":
            raise AttributeError(name)
        return getattr(self.driver, name)

    def __repr__(self) -> str:
        return f"TimedConnect({self.driver!r})"


@dataclass(frozen=True)
class Backend:
    """One way to drive a role: ``build(section, name)`` returns the driver (imports done lazily inside)."""

    role: str
    kind: str
    build: Callable[[Any, str], Any]
    timed_connect: bool = False  # the driver's connect() has no timeout argument: wrap it


class DeviceRegistry:
    """Backends by (role, kind); :meth:`build` turns a config section into a :class:`Device`."""

    def __init__(self, backends: Iterable[Backend] = ()):
        self._backends: dict[tuple[str, str], Backend] = {}
        for b in backends:
            self.register(b)

    def register(self, backend: Backend) -> None:
        self._backends[(backend.role, backend.kind)] = backend

    def kinds(self, role: str) -> list[str]:
        return sorted(k for r, k in self._backends if r == role)

    def build(self, role: str, section: Any, name: str | None = None) -> Device:
        name = name or role
        kind = getattr(section, "kind", None) or DEFAULT_KINDS.get(role, "")
        backend = self._backends.get((role, kind))
        if backend is None:
            return Unavailable(name, f"no {role} backend of kind {kind!r} (known: {', '.join(self.kinds(role)) or 'none'})")
        try:
            driver = backend.build(section, name)
        except Exception as exc:  # noqa: BLE001 — an unbuildable driver is a device fault, not a crash
            return Unavailable(name, f"the {kind} {role} driver cannot be created: {type(exc).__name__}: {exc}")
        return TimedConnect(driver) if backend.timed_connect else driver

    def build_cell(self, cfg: Any) -> dict[str, Device]:
        """The devices a cell config names: the arm always, the drill and mandrel units when configured."""
        devices: dict[str, Device] = {"arm": self.build("arm", cfg.robot)}
        if getattr(cfg, "drill", None) is not None:
            devices["drill"] = self.build("drill", cfg.drill)
        if getattr(cfg, "mandrel", None) is not None:
            devices["mandrel"] = self.build("mandrel", cfg.mandrel)
        if getattr(cfg, "camera", None) is not None:  # opened at start, supervised like the units
            devices["camera"] = self.build("camera", cfg.camera)
        return devices


def _ur_rtde(section: Any, name: str) -> Any:
    from .ur_arm import UrArm

    return UrArm(section, name=name)


def _modbus_rtu(section: Any, name: str) -> Any:
    from .drill import ModbusDrillUnit

    return ModbusDrillUnit(section, name=name)


def _canopen(section: Any, name: str) -> Any:
    from .mandrel import CanopenMandrel

    return CanopenMandrel(section, name=name)


def _dv(section: Any, name: str) -> Any:
    from cellctl.vision.device import SupervisedCamera  # the camera driver plus what the scan and tracks read

    return SupervisedCamera(section, name=name)


def default_registry() -> DeviceRegistry:
    """The backends cellctl ships: UR arms over ur_rtde, the Modbus RTU drill unit, the CANopen mandrel."""
    return DeviceRegistry([Backend("arm", "ur_rtde", _ur_rtde),
                           Backend("drill", "modbus_rtu", _modbus_rtu, timed_connect=True),
                           Backend("mandrel", "canopen", _canopen, timed_connect=True),
                           Backend("camera", "dv", _dv, timed_connect=True)])
