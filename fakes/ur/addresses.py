"""Loopback addresses for fake controllers: ur_rtde's ports are fixed, so each fake gets its own host."""

from __future__ import annotations

import os
import random
import socket
import time

__all__ = ["free_loopback_host"]

RTDE_PORT = 30004


def free_loopback_host() -> str:
    """A random 127.x.y.z address whose RTDE port is free now (parallel tests and runs each get their own)."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    for _ in range(200):
        host = f"127.{rng.randint(1, 250)}.{rng.randint(1, 250)}.{rng.randint(2, 250)}"
        with socket.socket() as s:
            try:
                s.bind((host, RTDE_PORT))
            except OSError:
                continue
        return host
    raise RuntimeError("no free loopback address for a fake controller")
