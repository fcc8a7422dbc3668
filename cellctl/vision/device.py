"""The camera as the daemon supervises it: opened at start, re-opened on reset, drained while idle.

:class:`SupervisedCamera` wraps a fresh :class:`~cellctl.drivers.camera.DvEventCamera` per connection
(the driver's lifecycle is one open/close) behind the small device lifecycle the controller uses for
every unit (``connect()``, ``close()``, ``health``), and is itself an
:class:`~cellctl.drivers.camera.EventCamera` for scans and tracks.  Between consumers it keeps only the
newest ``keep_s`` of batches (by the events' host time), so an open camera that nobody reads costs
neither memory nor warnings; a camera fault is passed to the consumer and shows in ``health``.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from typing import AsyncIterator

from cellctl.foundation.calibration import CameraModel
from cellctl.drivers.base import DeviceHealth
from cellctl.drivers.camera import CameraFault, DvEventCamera, EventBatch

__all__ = ["SupervisedCamera"]


class SupervisedCamera:
    """Camera device of the daemon (``tools["camera"]``): supervised like the drill and the mandrel."""

    def __init__(self, config, name: str = "camera", keep_s: float = 0.25, factory=DvEventCamera) -> None:
        self.config = config
        self.name = name
        self.keep_s = keep_s
        self._factory = factory
        self.model: CameraModel = config.model
        self._cam: DvEventCamera | None = None
        self._idle = DeviceHealth(name)
        self._buf: deque[EventBatch] = deque()
        self._cond = asyncio.Condition()
        self._pump: asyncio.Task | None = None
        self._fault: BaseException | None = None
        self._ended = False
        self.dropped_idle = 0

    @property
    def health(self) -> DeviceHealth:
        return self._cam.health if self._cam is not None else self._idle

    @property
    def camera(self) -> DvEventCamera | None:
        return self._cam

    @property
    def clock_offset_s(self) -> float | None:
        return None if self._cam is None else self._cam.clock_offset_s

    @property
    def clock_drift_ppm(self) -> float:
        return 0.0 if self._cam is None else self._cam.clock_drift_ppm

    @property
    def fault(self) -> BaseException | None:
        return self._fault

    @property
    def ended(self) -> bool:
        return self._ended

    @property
    def event_rate_hz(self) -> float:
        return 0.0 if self._cam is None else self._cam.event_rate_hz

    async def connect(self) -> None:
        await self.close()
        cam = self._factory(self.config, name=self.name)
        self._fault, self._ended = None, False
        self._buf.clear()
        await cam.open()
        self._cam = cam
        self._pump = asyncio.create_task(self._run(cam), name=f"{self.name}-pump")

    async def open(self) -> None:
        await self.connect()

    async def close(self) -> None:
        if self._pump is not None:
            self._pump.cancel()
            try:
                await self._pump
            except (asyncio.CancelledError, Exception):
                pass
            self._pump = None
        if self._cam is not None:
            cam, self._cam = self._cam, None
            self._idle = DeviceHealth(self.name, connected=False, fault=cam.health.fault)
            await cam.close()

    async def _run(self, cam: DvEventCamera) -> None:
        try:
            while True:
                b = await cam.next_batch()
                async with self._cond:
                    if b is None:
                        self._ended = True
                    else:
                        self._buf.append(b)
                        newest = float(b.events["t_host"][-1])
                        while len(self._buf) > 1 and float(self._buf[0].events["t_host"][-1]) < newest - self.keep_s:
                            self.dropped_idle += len(self._buf.popleft())
                    self._cond.notify_all()
                if b is None:
                    return
        except CameraFault as exc:
            async with self._cond:
                self._fault = exc
                self._cond.notify_all()

    async def next_batch(self, timeout: float | None = None) -> EventBatch | None:
        """The oldest batch not yet taken (at most ``keep_s`` old); None at the end or after ``timeout``."""
        deadline = None if timeout is None else time.monotonic() + timeout
        async with self._cond:
            while not self._buf:
                if self._fault is not None:
                    raise self._fault
                if self._ended:
                    return None
                if self._cam is None:
                    raise CameraFault(f"{self.name}: not connected")
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                try:
                    async with asyncio.timeout(left):  # not wait_for: 3.11's can swallow a cancellation
                        await self._cond.wait()
                except asyncio.TimeoutError:
                    return None
            return self._buf.popleft()

    async def batches(self) -> AsyncIterator[EventBatch]:
        while True:
            b = await self.next_batch()
            if b is None:
                return
            yield b
