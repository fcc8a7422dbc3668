"""The operator socket: JSON-RPC 2.0, one JSON object per line, over a Unix stream socket.

Methods: ``status``, ``start`` (``job``: a path or an inline job), ``pause``, ``resume``, ``stop``,
``abort``, ``reset``, ``home``, ``watch`` (then notifications ``{"method": "notify", "params": {...}}``),
``jobs``, ``job`` (``id``).  Errors: the JSON-RPC codes -32700 parse error, -32600 invalid request,
-32601 method not found, -32602 invalid params (``data.field`` and ``data.why``), -32603 internal; and
the application codes below.  A line longer than ``max_message_bytes`` is refused and the connection
closed; a line longer than 8 KiB, and a job file larger than that, are parsed and validated by the job intake's
worker process (:mod:`cellctl.service.jobintake`), never on the event loop.  The socket file gets ``socket_mode`` and ``socket_group``; every command is logged (and
journalled) with the peer's uid/gid/pid from ``SO_PEERCRED``; an optional allow-list of uids/gids
refuses other peers.  There is no network listener.
"""

from __future__ import annotations

import asyncio
import errno
import grp
import json
import os
import socket
import stat
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Awaitable, Callable

from cellctl.config.process import ApiConfig
from cellctl.fsm.controller import CellController, InvalidParams, Refused
from cellctl.fsm.job import ValidatedJob
from cellctl.service.jobintake import LOOP_PARSE_BYTES, IntakeBusy, IntakeFailed, JobIntake
from cellctl.journal import Journal, JournalUnwritable
from cellctl.foundation.logging import get_logger

__all__ = ["OperatorApi", "ApiStartError", "PARSE_ERROR", "INVALID_REQUEST", "METHOD_NOT_FOUND", "INVALID_PARAMS",
           "INTERNAL_ERROR", "REFUSED", "PERMISSION_DENIED", "NOT_FOUND", "METHODS", "encode"]

from cellctl.operator.client import BUSY, NOT_FOUND, PERMISSION_DENIED, REFUSED  # noqa: E402 — one definition

PARSE_ERROR, INVALID_REQUEST, METHOD_NOT_FOUND, INVALID_PARAMS, INTERNAL_ERROR = -32700, -32600, -32601, -32602, -32603
# REFUSED -32000: the command is not allowed in the current state (data: state, allowed, reason);
# PERMISSION_DENIED -32001: the peer is not on the allow-list; NOT_FOUND -32002: e.g. no job with that id;
# BUSY -32003: too many connections, try again later
INT64_MAX = 2**63 - 1

COMMANDS = ("start", "pause", "resume", "stop", "abort", "reset", "home")
#: method → {param: (accepted types, required)}
METHODS: dict[str, dict[str, tuple[tuple[type, ...], bool]]] = {
    "status": {"since": ((int, float), False)},
    "start": {"job": ((str, dict), True), "source": ((str,), False)},
    "pause": {}, "resume": {}, "stop": {}, "reset": {}, "home": {},
    "abort": {"reason": ((str,), False)},
    "watch": {"max_queue": ((int,), False)},
    "jobs": {"limit": ((int,), False)},
    "job": {"id": ((int,), True)},
    "holes": {"workpiece": ((str,), False), "limit": ((int,), False)},
    "hole": {"action": ((str,), True), "id": ((int,), True), "reason": ((str,), False)},
    "unwind": {},
}


class ApiStartError(Exception):
    """The operator socket cannot be set up (path in use, unknown group …)."""


class RpcError(Exception):
    def __init__(self, code: int, message: str, data: dict[str, Any] | None = None):
        self.code, self.message, self.data = code, message, data
        super().__init__(message)


@dataclass(frozen=True)
class Peer:
    pid: int
    uid: int
    gid: int
    groups: tuple[int, ...] = ()  # supplementary groups (SO_PEERGROUPS)

    def as_tuple(self) -> tuple[int, int, int]:
        return (self.uid, self.gid, self.pid)


def _default(value: Any) -> Any:
    tolist = getattr(value, "tolist", None)
    if tolist is not None:
        return tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def encode(message: dict[str, Any]) -> bytes:
    return (json.dumps(message, default=_default, separators=(",", ":")) + "\n").encode()


def _error(id_: Any, code: int, message: str, data: dict[str, Any] | None = None) -> dict[str, Any]:
    err: dict[str, Any] = {"code": code, "message": message}
    if data is not None:
        err["data"] = data
    return {"jsonrpc": "2.0", "id": id_, "error": err}


class TokenBucket:
    """``rate`` per second with bursts of ``burst``: :meth:`take` says how long to wait for the next one."""

    def __init__(self, rate: float, burst: float):
        self.rate, self.burst = rate, float(burst)
        self.tokens = float(burst)
        self.t = time.monotonic()

    def take(self) -> float:
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        self.tokens -= 1.0
        return 0.0 if self.tokens >= 0 else -self.tokens / self.rate


class LogThrottle:
    """Repeated log lines: at most one per key and ``period``; the next one says how many were suppressed."""

    def __init__(self, period: float = 10.0, max_keys: int = 256):
        self.period = period
        self.max_keys = max_keys
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def allow(self, key: str) -> int | None:
        """None: suppress this line; else the number of lines suppressed since the last one let through."""
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        if len(self._last) >= self.max_keys and key not in self._last:
            self._last.clear()
        self._last[key] = now
        return self._suppressed.pop(key, 0)


@dataclass
class _Conn:
    peer: "Peer"
    send: Callable[[dict[str, Any]], Awaitable[None]]
    requests: TokenBucket
    commands: TokenBucket
    watchers: list[asyncio.Task[Any]] = field(default_factory=list)


class OperatorApi:
    """Serves :class:`cellctl.fsm.controller.CellController` on a Unix socket."""

    def __init__(self, controller: CellController, journal: Journal, cfg: ApiConfig,
                 extra_status: Callable[[], dict[str, Any]] | None = None):
        self.controller = controller
        self.journal = journal
        self.cfg = cfg
        self.path = Path(cfg.socket_path)
        self.extra_status = extra_status
        self.log = get_logger("cellctl.service.api")
        self._server: asyncio.base_events.Server | None = None
        self._connections: set[asyncio.Task[Any]] = set()
        self.counters = {"connections": 0, "requests": 0, "errors": 0, "refused_peers": 0, "oversize": 0,
                         "refused_connections": 0, "idle_closed": 0, "delayed": 0,
                         "refusals_not_journalled": 0}
        self.throttle = LogThrottle()
        self._journal_throttle = LogThrottle(10.0, max_keys=1024)
        self._bound: tuple[int, int] | None = None  # (st_dev, st_ino) of the socket file this process bound
        self.max_connections = _connection_cap(cfg.max_connections)
        self.jobs_dir = Path(os.path.realpath(cfg.jobs_dir))
        self.intake = JobIntake()

    # -- life cycle ------------------------------------------------------------------------------------
    async def start(self) -> None:
        self.path.parent.mkdir(mode=0o750, exist_ok=True)  # its own directory only, never parents
        if self.path.exists() or self.path.is_symlink():
            if not stat.S_ISSOCK(self.path.lstat().st_mode):
                raise ApiStartError(f"api.socket_path {self.path} exists and is not a socket; refusing to replace it")
            if _is_listening(self.path):
                raise ApiStartError(f"api.socket_path {self.path}: another process is listening there "
                                    f"(is a cellctl daemon already running?)")
            self.path.unlink()  # stale socket of a dead daemon
        gid = None
        if self.cfg.socket_group is not None:
            try:
                gid = grp.getgrnam(self.cfg.socket_group).gr_gid
            except KeyError:
                raise ApiStartError(f"api.socket_group {self.cfg.socket_group!r}: no such group") from None
        old = os.umask(0o177)  # the socket appears with no access for others before chmod
        try:
            self._server = await asyncio.start_unix_server(self._serve, path=str(self.path),
                                                           limit=self.cfg.max_message_bytes + 1)
        finally:
            os.umask(old)
        st = os.lstat(self.path)
        self._bound = (st.st_dev, st.st_ino)
        os.chmod(self.path, self.cfg.socket_mode)
        if gid is not None:
            try:
                os.chown(self.path, -1, gid)
            except OSError as exc:  # EPERM: not a member; EINVAL: the group is unmapped (PrivateUsers=yes)
                hint = ("the group is not mapped in the daemon's user namespace (systemd's PrivateUsers=yes maps "
                        "only the service's own user and group)" if exc.errno == errno.EINVAL
                        else "the daemon's user must be a member")
                raise ApiStartError(f"api.socket_group {self.cfg.socket_group!r}: cannot give the socket to it "
                                    f"({exc.strerror}); {hint}") from None
        self.log.info("operator socket listening", path=str(self.path), mode=oct(self.cfg.socket_mode),
                      group=self.cfg.socket_group)

    async def close(self) -> None:
        await self.intake.close()
        if self._server is not None:
            self._server.close()
        for task in list(self._connections):
            task.cancel()
        if self._connections:
            await asyncio.wait(list(self._connections), timeout=2.0)
        if self._server is not None:
            try:
                async with asyncio.timeout(2.0):  # not wait_for: 3.11's can swallow a cancellation
                    await self._server.wait_closed()
            except asyncio.TimeoutError:
                pass
        self._unlink_own_socket()

    def _unlink_own_socket(self) -> None:
        """Remove the socket file only if it is the one this process bound (never another daemon's)."""
        if self._bound is None:
            return
        try:
            st = os.lstat(self.path)
            if (st.st_dev, st.st_ino) == self._bound:
                self.path.unlink()
        except FileNotFoundError:
            pass
        self._bound = None

    def _log_throttled(self, level: str, key: str, event: str, **kw: Any) -> None:
        n = self.throttle.allow(key)
        if n is not None:
            getattr(self.log, level)(event, **kw, **({"suppressed_since_last": n} if n else {}))

    # -- one connection --------------------------------------------------------------------------------
    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        cfg = self.cfg
        if len(self._connections) >= self.max_connections:
            self.counters["refused_connections"] += 1
            self._log_throttled("warning", "conn-cap", "connection refused: too many connections",
                                limit=self.max_connections)
            try:
                writer.write(encode(_error(None, BUSY, f"too many connections (api.max_connections "
                                           f"{self.max_connections}); try again later")))
                writer.close()
            except (ConnectionError, OSError):
                pass
            return
        self._connections.add(task)
        self.counters["connections"] += 1
        peer = _peer_of(writer)
        lock = asyncio.Lock()

        async def send(message: dict[str, Any]) -> None:
            async with lock:
                writer.write(encode(message))
                # a client that does not read holds only its own connection, and not for ever
                async with asyncio.timeout(cfg.idle_timeout_s):  # not wait_for (gh-86296)
                    await writer.drain()

        conn = _Conn(peer, send, TokenBucket(cfg.requests_per_s, cfg.request_burst),
                     TokenBucket(cfg.commands_per_s, max(1.0, cfg.commands_per_s)))
        try:
            if not self._peer_allowed(peer):
                self.counters["refused_peers"] += 1
                self._log_throttled("warning", f"peer-refused-{peer.uid}", "peer refused by the allow-list",
                                    uid=peer.uid, gid=peer.gid, pid=peer.pid)
                await send(_error(None, PERMISSION_DENIED, f"uid {peer.uid} / gid {peer.gid} is not allowed "
                                  f"on this socket (api.allowed_uids / api.allowed_gids)"))
                return
            while True:
                try:
                    # a watcher is kept alive by its notifications; any other client must send a request
                    timeout = None if conn.watchers else cfg.idle_timeout_s
                    async with asyncio.timeout(timeout):  # not wait_for (gh-86296)
                        line = await reader.readline()
                except asyncio.TimeoutError:
                    self.counters["idle_closed"] += 1
                    self._log_throttled("info", "idle", "idle connection closed", idle_s=cfg.idle_timeout_s,
                                        uid=peer.uid, pid=peer.pid)
                    return
                except (ValueError, asyncio.LimitOverrunError):
                    self.counters["oversize"] += 1
                    self._log_throttled("warning", "oversize", "message too large; closing",
                                        limit=cfg.max_message_bytes, uid=peer.uid, pid=peer.pid)
                    await send(_error(None, INVALID_REQUEST, f"message larger than {cfg.max_message_bytes} "
                                      f"bytes; the connection is closed",
                                      {"limit_bytes": cfg.max_message_bytes}))
                    return
                if not line:
                    return
                if not line.endswith(b"\n"):
                    self._log_throttled("warning", "mid-line", "client closed mid-message (no newline)",
                                        bytes=len(line), uid=peer.uid, pid=peer.pid)
                    return
                if not line.strip():
                    continue
                reply = await self._handle(line, conn)
                if reply is not None:
                    await send(reply)
                # one request at a time per connection, and the loop runs between any two: a pipelined
                # burst never holds it; beyond the rate, the connection waits (the client sees slower answers)
                delay = conn.requests.take()
                if delay > 0:
                    self.counters["delayed"] += 1
                await asyncio.sleep(delay)
        except (ConnectionError, BrokenPipeError, asyncio.TimeoutError):
            pass
        except asyncio.CancelledError:
            pass
        finally:
            for w in conn.watchers:
                w.cancel()
            writer.close()
            self._connections.discard(task)

    def _peer_allowed(self, peer: Peer) -> bool:
        uids, gids = self.cfg.allowed_uids, self.cfg.allowed_gids
        if uids is None and gids is None:
            return True
        return (uids is not None and peer.uid in uids) or \
            (gids is not None and any(g in gids for g in (peer.gid, *peer.groups)))

    async def _handle(self, line: bytes, conn: _Conn) -> dict[str, Any] | None:
        self.counters["requests"] += 1
        peer = conn.peer
        if len(line) > LOOP_PARSE_BYTES:  # decoded (and a start's job validated) by the intake's worker
            try:
                kind, msg = await self.intake.decode(line)
            except IntakeBusy as exc:
                self.counters["errors"] += 1
                return _error(None, BUSY, f"busy: {exc}; try again later")
            except IntakeFailed as exc:
                self.counters["errors"] += 1
                self._log_throttled("error", "intake-failed", "job intake failed", error=str(exc))
                return _error(None, INTERNAL_ERROR, f"internal error: {exc}")
            if kind != "ok":
                self.counters["errors"] += 1
                return _error(None, PARSE_ERROR, f"parse error: {msg}")
        else:
            try:
                msg = json.loads(line)
            except RecursionError:
                self.counters["errors"] += 1
                return _error(None, PARSE_ERROR, "parse error: JSON nested too deeply")
            except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError, an integer of > 4300 digits
                self.counters["errors"] += 1
                return _error(None, PARSE_ERROR, f"parse error: not JSON ({str(exc)[:200]})")
        if isinstance(msg, list):
            self.counters["errors"] += 1
            return _error(None, INVALID_REQUEST, "batch requests are not supported: send one JSON object per line")
        if not isinstance(msg, dict):
            self.counters["errors"] += 1
            return _error(None, INVALID_REQUEST, f"a request must be a JSON object, not {type(msg).__name__}")
        has_id = "id" in msg
        id_ = msg.get("id")
        if has_id and not (id_ is None or isinstance(id_, (str, int))) or isinstance(id_, bool) or (
                isinstance(id_, int) and abs(id_) > INT64_MAX) or (isinstance(id_, str) and len(id_) > 256):
            self.counters["errors"] += 1
            return _error(None, INVALID_REQUEST, "'id' must be a string (at most 256 characters), a 64-bit "
                          "integer or null")
        if msg.get("jsonrpc") != "2.0":
            self.counters["errors"] += 1
            return _error(id_, INVALID_REQUEST, f"'jsonrpc' must be \"2.0\", found {msg.get('jsonrpc')!r}")
        method = msg.get("method")
        if not isinstance(method, str):
            self.counters["errors"] += 1
            return _error(id_, INVALID_REQUEST, "'method' must be a string")
        extra = set(msg) - {"jsonrpc", "id", "method", "params"}
        if extra:
            self.counters["errors"] += 1
            return _error(id_, INVALID_REQUEST, f"unknown member(s) of the request: {sorted(extra)}")
        try:
            params = self._check_params(method, msg.get("params"))
            result = await self._dispatch(method, params, conn)
        except RpcError as exc:
            self.counters["errors"] += 1
            self._log_throttled("info", f"failed-{method}-{exc.code}-{peer.pid}", "request failed", method=method,
                                code=exc.code, message=exc.message, uid=peer.uid, gid=peer.gid, pid=peer.pid)
            return _error(id_, exc.code, exc.message, exc.data) if has_id else None
        except Exception as exc:  # noqa: BLE001 — a bug answers -32603, it never kills the daemon
            self.counters["errors"] += 1
            if self.throttle.allow(f"internal-{method}-{type(exc).__name__}") is not None:
                self.log.exception("internal error", method=method)
            return _error(id_, INTERNAL_ERROR, f"internal error: {type(exc).__name__}: {exc}") if has_id else None
        return {"jsonrpc": "2.0", "id": id_, "result": result} if has_id else None

    def _check_params(self, method: str, params: Any) -> dict[str, Any]:
        if method not in METHODS:
            raise RpcError(METHOD_NOT_FOUND, f"method not found: {method!r}", {"methods": sorted(METHODS)})
        spec = METHODS[method]
        if params is None:
            params = {}
        if isinstance(params, list):
            if params:
                raise RpcError(INVALID_PARAMS, "invalid params: pass parameters by name (an object)",
                               {"field": "params", "why": "positional parameters are not supported"})
            params = {}
        if not isinstance(params, dict):
            raise RpcError(INVALID_PARAMS, "invalid params: 'params' must be an object",
                           {"field": "params", "why": f"found {type(params).__name__}"})
        for name in params:
            if name not in spec:
                raise RpcError(INVALID_PARAMS, f"invalid params: {method} has no parameter {name!r}",
                               {"field": name, "why": f"unknown parameter; {method} takes {sorted(spec) or 'none'}"})
        for name, (types, required) in spec.items():
            if name not in params:
                if required:
                    raise RpcError(INVALID_PARAMS, f"invalid params: {method} needs {name!r}",
                                   {"field": name, "why": "missing"})
                continue
            value = params[name]
            if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
                want = " or ".join({str: "a string", dict: "an object", int: "an integer", float: "a number"}[t]
                                   for t in types)
                raise RpcError(INVALID_PARAMS, f"invalid params: {name!r} must be {want}",
                               {"field": name, "why": f"found {type(value).__name__}"})
        if "id" in params and not 1 <= params["id"] <= INT64_MAX:
            raise RpcError(INVALID_PARAMS, "invalid params: 'id' must be a job id (1..2^63-1)",
                           {"field": "id", "why": f"found {str(params['id'])[:40]}"})
        for name in ("limit", "max_queue"):
            if name in params and not 1 <= params[name] <= 10000:
                raise RpcError(INVALID_PARAMS, f"invalid params: {name!r} must be within 1..10000",
                               {"field": name, "why": f"found {params[name]}"})
        return params

    async def _dispatch(self, method: str, params: dict[str, Any], conn: _Conn) -> Any:
        ctl = self.controller
        peer, send, watchers = conn.peer, conn.send, conn.watchers
        if method == "status":
            return self.status(params.get("since"))
        if method == "jobs":
            return self._pending({"jobs": self.journal.jobs(limit=params.get("limit", 50))})
        if method == "job":
            rec = self.journal.job(params["id"])
            if rec is None:
                raise RpcError(NOT_FOUND, f"no job {params['id']} in the journal"
                               + ("" if self.journal.writable else f" (records wait to be written: "
                                  f"{self.journal.unwritable_reason()})"), {"field": "id"})
            return self._pending(rec)
        if method == "holes":
            return self._pending({"holes": self.journal.holes(params.get("workpiece"),
                                                              limit=params.get("limit", 1000))})
        if method == "hole":  # the operator's decision on a hole (cellctl hole inspect|skip|redo ID)
            try:
                row = ctl.hole_decision(params["action"], params["id"], params.get("reason"))
            except (Refused, InvalidParams) as exc:
                self._journal_refusal(method, params, peer, f"refused: {exc}")
                if isinstance(exc, InvalidParams):
                    code = NOT_FOUND if exc.field == "id" else INVALID_PARAMS
                    raise RpcError(code, f"invalid params: {exc}", {"field": exc.field, "why": str(exc)}) from None
                raise RpcError(REFUSED, str(exc), {"state": exc.state, "allowed": exc.allowed, "reason": exc.reason}) from None
            self._record(method, params, peer.as_tuple(), "ok")
            return {"hole": row}
        if method == "unwind":  # the tool out of the hole it was left in (cellctl unwind), the arm at rest
            try:
                result = await ctl.unwind()
            except Refused as exc:
                self._record(method, params, peer.as_tuple(), f"refused: {exc}")
                raise RpcError(REFUSED, str(exc), {"state": exc.state, "allowed": exc.allowed, "reason": exc.reason}) from None
            self._record(method, params, peer.as_tuple(), "ok")
            return result
        if method == "watch":
            sub = ctl.bus.subscribe(params.get("max_queue"))
            watchers.append(asyncio.get_running_loop().create_task(self._pump(sub, send)))
            return {"subscribed": True, "keepalive_s": self.cfg.keepalive_s, "status": self.status()}
        assert method in COMMANDS
        await asyncio.sleep(conn.commands.take())  # journalled commands: a few per second per connection
        log = self.log.bind(method=method, uid=peer.uid, gid=peer.gid, pid=peer.pid)
        if method == "start" and isinstance(params.get("job"), str):
            path, size = self._job_path(params["job"])
            params = {**params, "job": path}
            if size > LOOP_PARSE_BYTES:  # read and validated by the intake's worker, not in the planning thread
                try:
                    params = {**params, "job": await self.intake.load(path), "source": path}
                except IntakeBusy as exc:
                    raise RpcError(BUSY, f"busy: {exc}; try again later") from None
                except IntakeFailed as exc:
                    raise RpcError(INTERNAL_ERROR, f"internal error: {exc}") from None
        try:
            result = await ctl.command(method, params)
        except Refused as exc:
            if self.throttle.allow(f"refused-{method}-{peer.pid}") is not None:
                log.info("command refused", state=exc.state, reason=exc.reason)
            self._journal_refusal(method, _loggable(params), peer, f"refused: {exc.reason}")
            raise RpcError(REFUSED, str(exc), {"state": exc.state, "allowed": exc.allowed, "reason": exc.reason}) from None
        except InvalidParams as exc:
            why, issues = _bounded(str(exc)), _bounded_list(exc.issues)
            log.info("command invalid", field=exc.field, why=why[:500])
            self._journal_refusal(method, _loggable(params), peer, f"invalid: {why}")
            raise RpcError(INVALID_PARAMS, f"invalid params: {why}",
                           {"field": exc.field, "why": why, "issues": issues}) from None
        log.info("command", state=result.get("state"))
        self._record(method, _loggable(params), peer.as_tuple(), "ok")
        return result

    async def _pump(self, sub: Any, send: Callable[[dict[str, Any]], Awaitable[None]]) -> None:
        """One watcher's writer: its pace never reaches the daemon (the bus drops into its queue)."""
        try:
            while True:
                try:
                    async with asyncio.timeout(self.cfg.keepalive_s):  # not wait_for (gh-86296)
                        note = await sub.get()
                    params = note.as_dict()
                except asyncio.TimeoutError:  # silence is not death: the watcher knows the daemon is alive
                    params = {"kind": "keepalive", "t": round(time.time(), 6)}
                await send({"jsonrpc": "2.0", "method": "notify", "params": params})
        except (ConnectionError, BrokenPipeError, asyncio.CancelledError, asyncio.TimeoutError):
            pass
        finally:
            sub.close()

    def _pending(self, answer: dict[str, Any]) -> dict[str, Any]:
        """A read of the journal answers from what is committed; while records wait, it says so."""
        if not self.journal.writable:
            answer["journal_pending"] = {**self.journal.backlog_info(), "note": "these rows are what is committed; "
                                         "the records in 'pending' are written once the journal writes again"}
        return answer

    def _record(self, method: str, params: Any, peer: Any, outcome: str) -> None:
        journal_command(self.journal, self.controller, self.log, method, params, peer, outcome)

    def _journal_refusal(self, method: str, params: dict[str, Any], peer: Peer, outcome: str) -> None:
        """A refused or invalid command goes to the journal like any other — but of a peer repeating one
        (a script in a loop, a flood) only the first per method and 10 s, the next one that is journalled
        saying how many were left out.  Each journal write is a committed, fsynced transaction on the event
        loop (p50 1.7 ms, p99 78 ms on this shared disk at load 11): a flood of refusals must not become a
        flood of fsyncs.  Accepted commands are always journalled."""
        n = self._journal_throttle.allow(f"{peer.pid}|{peer.uid}|{method}|{outcome.split(':', 1)[0]}")
        if n is None:
            self.counters["refusals_not_journalled"] += 1
            return
        if n:
            outcome = f"{outcome} ({n} more like it from this peer since the last one journalled)"
        self._record(method, params, peer.as_tuple(), outcome)

    def status(self, since: float | None = None) -> dict[str, Any]:
        out = self.controller.status()
        out["api"] = {"socket": str(self.path), "watchers": self.controller.bus.subscribers,
                      "open_connections": len(self._connections), "max_connections": self.max_connections,
                      **self.counters, "intake": self.intake.info()}
        if self.extra_status is not None:
            out.update(self.extra_status(since) if since is not None else self.extra_status())
        return out

    def _job_path(self, text: str) -> tuple[str, int]:
        """A job path is honoured only for a regular file under ``api.jobs_dir``; it is not read here.
        Returns the resolved path and the file's size."""
        where = f"job paths must name a .yaml file in api.jobs_dir ({self.jobs_dir}); or send the job as content"
        if len(text) > 4096 or "\0" in text:
            raise RpcError(INVALID_PARAMS, "invalid params: 'job' is not a usable path", {"field": "job", "why": where})
        real = Path(os.path.realpath(self.jobs_dir / text))
        try:
            inside = real.is_relative_to(self.jobs_dir) and real != self.jobs_dir
            st = os.stat(real) if inside else None
        except OSError as exc:
            raise RpcError(INVALID_PARAMS, f"invalid params: job {text!r}: {exc.strerror}",
                           {"field": "job", "why": where}) from None
        if st is None or not stat.S_ISREG(st.st_mode) or real.suffix not in (".yaml", ".yml"):
            raise RpcError(INVALID_PARAMS, f"invalid params: job {text!r} is refused: {where}",
                           {"field": "job", "why": where})
        if st.st_size > self.cfg.max_job_bytes:
            raise RpcError(INVALID_PARAMS, f"invalid params: job {text!r} is {st.st_size} bytes, over "
                           f"api.max_job_bytes ({self.cfg.max_job_bytes})", {"field": "job", "why": "too large"})
        return str(real), st.st_size


MAX_ISSUES = 20  # of a refused job in the reply and the journal (a 10 000-waypoint job may have 10 000)


def journal_command(journal: Journal, controller: CellController, log: Any, method: str, params: Any, peer: Any,
                    outcome: str) -> None:
    """A command into the journal (the operator socket's and OPC UA's); when the journal cannot write, the
    record waits in its backlog (or, the backlog full, is logged in full as not kept) and the cell faults —
    never raised to the client (the command itself was carried out or refused already)."""
    try:
        journal.record_command(method, params, peer, outcome)
    except JournalUnwritable as exc:
        if not exc.kept:
            log.error("command record not kept: the journal's backlog is full", method=method, outcome=outcome,
                      peer=peer, params=_bounded(str(params)))
        controller.journal_failed(exc)


def _bounded(text: str, limit: int = 4000) -> str:
    return text if len(text) <= limit else text[:limit] + f"... ({len(text) - limit} more characters)"


def _bounded_list(issues: Any) -> Any:
    if not isinstance(issues, list) or len(issues) <= MAX_ISSUES:
        return issues
    return [*issues[:MAX_ISSUES], f"... and {len(issues) - MAX_ISSUES} more"]


def _loggable(params: dict[str, Any]) -> dict[str, Any]:
    """Params for the journal; an inline job is recorded by name only (the job row holds the spec)."""
    out = dict(params)
    job = out.get("job")
    if isinstance(job, ValidatedJob) and job.source is not None:
        out["job"] = job.source
    elif isinstance(job, dict):
        out["job"] = {"inline": job.get("name")}
    return out


def _connection_cap(configured: int) -> int:
    """``api.max_connections``, but never more than the open-file limit leaves (two fds per connection at worst
    while accepting, plus what the devices and the journal use)."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    except (ImportError, OSError, ValueError):
        return configured
    if soft == resource.RLIM_INFINITY:
        return configured
    return max(1, min(configured, (soft - 64) // 2))


def _peer_of(writer: asyncio.StreamWriter) -> Peer:
    sock = writer.get_extra_info("socket")
    try:
        raw = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
        pid, uid, gid = struct.unpack("3i", raw)
        return Peer(pid, uid, gid, _peer_groups(sock))
    except (OSError, AttributeError):
        return Peer(-1, -1, -1)


SO_PEERGROUPS = getattr(socket, "SO_PEERGROUPS", 59)  # Linux ≥ 4.13


def _peer_groups(sock: socket.socket) -> tuple[int, ...]:
    """The peer's supplementary groups as the kernel recorded them at connect (the first 256: Python's
    getsockopt buffer is at most 1024 bytes; empty if not available)."""
    try:
        raw = sock.getsockopt(socket.SOL_SOCKET, SO_PEERGROUPS, 1024)
    except OSError:
        return ()
    return struct.unpack(f"{len(raw) // 4}I", raw[:len(raw) // 4 * 4])


def _is_listening(path: Path) -> bool:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(0.5)
    try:
        s.connect(str(path))
        return True
    except OSError:
        return False
    finally:
        s.close()
