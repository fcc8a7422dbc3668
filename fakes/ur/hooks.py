"""Client of the fake controller's test-hook channel (JSON lines over TCP on ``host:30100``).

Tests and the other fakes use it; one request, one reply line.  ``subscribe`` turns the connection
into a stream of the arm's true flange pose (see ``fakes/README.md``).
"""

from __future__ import annotations

import json
import socket
from typing import Iterator

import numpy as np

from .server import HOOK_PORT

__all__ = ["HookClient", "HookError", "flange_stream"]


class HookError(RuntimeError):
    """The fake refused a hook request (the message says why)."""


class HookClient:
    def __init__(self, host: str, port: int = HOOK_PORT, timeout: float = 5.0):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.file = self.sock.makefile("rwb")

    def call(self, op: str, **kwargs) -> dict:
        self.file.write(json.dumps({"op": op, **kwargs}).encode() + b"\n")
        self.file.flush()
        line = self.file.readline()
        if not line:
            raise HookError(f"hook {op}: the fake closed the channel")
        reply = json.loads(line)
        if not reply.get("ok"):
            raise HookError(f"hook {op}: {reply.get('error')}")
        return reply

    def state(self) -> dict:
        return self.call("state")

    def close(self) -> None:
        try:
            self.file.close()
            self.sock.close()
        except OSError:
            pass

    def __enter__(self) -> "HookClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def flange_stream(host: str, rate_hz: float = 100.0, port: int = HOOK_PORT) -> Iterator[dict]:
    """Yield ``{"controller_time", "host_time", "B_T_E" (4×4 ndarray), "q"}`` from the fake, forever."""
    sock = socket.create_connection((host, port), timeout=5.0)
    f = sock.makefile("rwb")
    f.write(json.dumps({"op": "subscribe", "rate_hz": rate_hz}).encode() + b"\n")
    f.flush()
    try:
        for line in f:
            msg = json.loads(line)
            msg["B_T_E"] = np.asarray(msg["B_T_E"])
            yield msg
    finally:
        sock.close()
