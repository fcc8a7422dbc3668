"""Notifications to watchers (``watch``): bounded queues, so a slow watcher never slows the daemon.

A watcher whose queue is full loses the newest notifications and is told how many it missed before
the next one it gets.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Notification", "Subscription", "EventBus"]


@dataclass(frozen=True)
class Notification:
    kind: str  # state | progress | fault | job | missed
    data: dict[str, Any]
    t: float = field(default_factory=time.time)

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "t": round(self.t, 6), **self.data}


class Subscription:
    def __init__(self, bus: "EventBus", maxsize: int):
        self._bus = bus
        self.queue: asyncio.Queue[Notification] = asyncio.Queue(maxsize)
        self.missed = 0
        self.delivered = 0

    def offer(self, note: Notification) -> None:
        """Queue ``note`` without waiting; when the queue is full it is counted as missed instead."""
        if self.missed:
            if self.queue.maxsize - self.queue.qsize() < 2:
                self.missed += 1
                return
            self.queue.put_nowait(Notification("missed", {"count": self.missed}))
            self.missed = 0
        try:
            self.queue.put_nowait(note)
        except asyncio.QueueFull:
            self.missed += 1

    async def get(self) -> Notification:
        """The next notification, in order; a gap shows as a ``missed`` notification with its count."""
        if self.missed and self.queue.empty():
            n, self.missed = self.missed, 0
            return Notification("missed", {"count": n})
        note = await self.queue.get()
        self.delivered += 1
        return note

    def close(self) -> None:
        self._bus.unsubscribe(self)


class EventBus:
    def __init__(self, maxsize: int = 256):
        self.maxsize = maxsize
        self._subs: set[Subscription] = set()
        self.published = 0

    def subscribe(self, maxsize: int | None = None) -> Subscription:
        sub = Subscription(self, maxsize or self.maxsize)
        self._subs.add(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        self._subs.discard(sub)

    def publish(self, kind: str, **data: Any) -> None:
        note = Notification(kind, data)
        self.published += 1
        for sub in list(self._subs):
            sub.offer(note)

    @property
    def subscribers(self) -> int:
        return len(self._subs)
