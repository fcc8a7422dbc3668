"""Test hooks of a fake: a JSON-lines request/answer channel on a Unix socket.

A request is one line ``{"cmd": "stall", "args": {...}}``; the answer is one line ``{"ok": true,
"result": ...}`` or ``{"ok": false, "error": "..."}``.  :class:`HookClient` is the test side.
Shared by the camera (``fakes.davis``), drill and mandrel fakes; each prints the socket's path as
``"hooks"`` in its ready line.  (The fake UR controller has its own channel, JSON lines on TCP
``host:30100``: ``fakes.ur.hooks``.)
"""

from __future__ import annotations

import json
import os
import socket
import socketserver
import threading
from typing import Any, Callable

__all__ = ["HookServer", "HookClient"]


class HookServer:
    def __init__(self, path: str, handlers: dict[str, Callable[..., Any]]):
        self.path = path
        self.handlers = handlers
        if os.path.exists(path):
            os.unlink(path)
        outer = self

        class _Handler(socketserver.StreamRequestHandler):
            def handle(self) -> None:
                for line in self.rfile:
                    try:
                        req = json.loads(line)
                        if not isinstance(req, dict) or "cmd" not in req:
                            raise ValueError('a hook request is a JSON object {"cmd": NAME, "args": {...}}')
                        fn = outer.handlers.get(req["cmd"])
                        if fn is None:
                            raise ValueError(f"unknown hook {req['cmd']!r}; known: {sorted(outer.handlers)}")
                        ans = {"ok": True, "result": fn(**req.get("args", {}))}
                    except KeyError as e:
                        ans = {"ok": False, "error": f"missing key {e}"}
                    except Exception as e:  # noqa: BLE001 - the test sees every error
                        ans = {"ok": False, "error": f"{type(e).__name__}: {e}"}
                    self.wfile.write((json.dumps(ans) + "\n").encode())

        class _Server(socketserver.ThreadingMixIn, socketserver.UnixStreamServer):
            daemon_threads = True

        self._server = _Server(path, _Handler)
        self._thread = threading.Thread(target=self._server.serve_forever, name="hooks", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


class HookClient:
    """Blocking client of a :class:`HookServer` (tests and benchmarks)."""

    def __init__(self, path: str, timeout: float = 5.0):
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.settimeout(timeout)
        self._sock.connect(path)
        self._file = self._sock.makefile("rwb")

    def __call__(self, cmd: str, **args: Any) -> Any:
        self._file.write((json.dumps({"cmd": cmd, "args": args}) + "\n").encode())
        self._file.flush()
        line = self._file.readline()
        if not line:
            raise ConnectionError(f"hook channel closed while waiting for {cmd!r}")
        ans = json.loads(line)
        if not ans["ok"]:
            raise RuntimeError(f"hook {cmd!r} failed: {ans['error']}")
        return ans["result"]

    def close(self) -> None:
        self._file.close()
        self._sock.close()

    def __enter__(self) -> "HookClient":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
