"""A fake driver object implementing the Arm protocol, for the statechart's unit tests only.

It integrates joint motion at a fixed speed on the event loop and publishes states at ``rate_hz``;
tests inject a protective stop, a link fault, or a hanging connect.  (The daemon's subprocess tests use
the real UrArm against the fake UR controller instead.)
"""

from __future__ import annotations

import asyncio
import time
from typing import AsyncIterator

import numpy as np

from cellctl.drivers.arm import ArmFault, ArmState, ProtectiveStop
from cellctl.drivers.base import DeviceHealth


class FakeArm:
    def __init__(self, q0: list[float] | None = None, speed: float = 2.0, rate_hz: float = 200.0):
        self.health = DeviceHealth("arm")
        self.q = np.array(q0 if q0 is not None else [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
        self.qd = np.zeros(6)
        self.speed = speed
        self.period = 1.0 / rate_hz
        self.safety_status_bits = 0
        self.safety_mode = 1
        self._state: ArmState | None = None
        self._ticker: asyncio.Task | None = None
        self._target: np.ndarray | None = None
        self._waiters: list[asyncio.Queue[ArmState]] = []
        self.calls: list[str] = []
        self.connect_error: Exception | None = None
        self.connect_hangs = False
        self.stops = 0

    # -- Arm protocol ----------------------------------------------------------------------------
    async def connect(self, timeout: float) -> None:
        self.calls.append("connect")
        if self.connect_hangs:
            await asyncio.sleep(3600)
        if self.connect_error is not None:
            raise self.connect_error
        self.health.connected = True
        self.health.fault = None
        self._ticker = asyncio.get_running_loop().create_task(self._tick())

    async def close(self) -> None:
        self.calls.append("close")
        if self._ticker is not None:
            self._ticker.cancel()
            self._ticker = None
        self.health.connected = False

    @property
    def state(self) -> ArmState | None:
        return self._state

    async def states(self) -> AsyncIterator[ArmState]:
        q: asyncio.Queue[ArmState] = asyncio.Queue(maxsize=1)
        self._waiters.append(q)
        try:
            while True:
                st = await q.get()
                yield st
        finally:
            self._waiters.remove(q)

    async def servo_to(self, q: np.ndarray, velocity_scale: float = 1.0) -> None:
        self.calls.append("servo_to")
        await self._move(np.asarray(q, float), self.speed * velocity_scale)

    async def move_joints(self, q: np.ndarray, speed: float = 1.05, acceleration: float = 1.4) -> None:
        self.calls.append("move_joints")
        await self._move(np.asarray(q, float), speed)

    async def servo_velocity(self, qd: np.ndarray) -> None:
        raise NotImplementedError

    async def move_linear(self, B_T_E: np.ndarray, speed: float = 0.25, acceleration: float = 1.2) -> None:
        raise NotImplementedError

    async def speed_linear(self, twist: np.ndarray, frame: str = "base", acceleration: float = 0.5) -> None:
        raise NotImplementedError

    async def move_until_contact(self, twist: np.ndarray, force_n: float) -> ArmState:
        raise NotImplementedError

    async def zero_force_sensor(self) -> None:
        return None

    async def stop(self, deceleration: float = 2.0) -> None:
        self.calls.append("stop")
        self.stops += 1
        self._target = None
        self.qd = np.zeros(6)

    # -- test controls ---------------------------------------------------------------------------
    def protective_stop(self, on: bool = True) -> None:
        self.safety_status_bits = (1 << 2) if on else 0
        self.safety_mode = 3 if on else 1
        if on:
            self._target = None
            self.qd = np.zeros(6)

    def link_fault(self, text: str = "RTDE link: no state for 0.1 s") -> None:
        self.health.fault = text

    @property
    def moving(self) -> bool:
        return self._target is not None

    # -- internals -------------------------------------------------------------------------------
    async def _move(self, target: np.ndarray, speed: float) -> None:
        self._check()
        self._target = target
        self._speed_now = speed
        try:
            while True:
                self._check()
                if self._target is None:
                    raise ArmFault("arm: motion interrupted (stopped)")
                if np.max(np.abs(self.q - target)) < 1e-9:
                    return
                await asyncio.sleep(self.period)
        except asyncio.CancelledError:
            await self.stop()
            raise
        finally:
            if self._target is target:
                self._target = None
                self.qd = np.zeros(6)

    def _check(self) -> None:
        if self.safety_status_bits:
            raise ProtectiveStop("arm: protective stop: commands refused")
        if self.health.fault:
            raise ArmFault(self.health.fault)

    async def _tick(self) -> None:
        while True:
            if self._target is not None:
                step = self._speed_now * self.period
                delta = np.clip(self._target - self.q, -step, step)
                self.q = self.q + delta
                self.qd = delta / self.period
            now = time.monotonic()
            if not self.health.fault:
                self._state = ArmState(q=self.q.copy(), qd=self.qd.copy(), B_T_E=np.eye(4), tcp_force=np.zeros(6),
                                       robot_mode=7, safety_mode=self.safety_mode,
                                       safety_status_bits=self.safety_status_bits, program_running=True,
                                       controller_time=now, host_time=now)
                self.health.last_data_monotonic = now
                for w in self._waiters:
                    if w.full():
                        w.get_nowait()
                    w.put_nowait(self._state)
            await asyncio.sleep(self.period)
