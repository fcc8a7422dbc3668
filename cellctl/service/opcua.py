"""The cell as an OPC UA server for the plant's MES (asyncua; Machinery, Job Management, Result Transfer).

One authority: the statechart.  A job-order method (Store, StoreAndStart, Start, Pause, Resume, Stop, Abort,
Clear …) ends in the same ``CellController.command`` the operator socket calls, on the daemon's loop, and
is journalled the same way (with ``via: opcua`` and the user); the job orders' states follow the
controller's own notifications.  The server never moves the arm by itself: after a restart, orders that
were waiting to start need the MES's Start again, and an order that was running ends *Aborted* with its
result (what the journal says was done).

The asyncua server runs in its own thread with its own event loop, so its work (the nodeset import at
start, encryption, a client hammering it) never runs on the daemon's loop; the two meet only through
``call_soon_threadsafe`` (the controller's notifications, bounded by the bus queue) and
``run_coroutine_threadsafe`` (commands and journal reads, run on the daemon's loop).

Address space (namespace ``urn:cellctl:<cell>`` = *C*, Machinery = *M*, Jobs = *J*, ISA-95 = *I*,
Result = *R*)::

    Objects/M:Machines/C:<cell>
        DI:Identification (M:MachineIdentificationType)
        M:MachineryBuildingBlocks
            M:MachineryItemState (M:MachineryItemState_StateMachineType)   CurrentState, CurrentState/Id
            M:OperationMode (M:MachineryOperationModeStateMachineType)     CurrentState (Processing)
            J:JobManagement (J:JobManagementType)
                J:JobOrderControl  I:Store I:StoreAndStart I:Start I:RevokeStart I:Pause I:Resume I:Stop
                                   I:Abort I:Cancel I:Clear I:Update; I:JobOrderList, I:MaxDownloadableJobOrders
                J:JobOrderResults  I:RequestJobResponseByJobOrderID, I:RequestJobResponseByJobOrderState
            R:ResultManagement (R:ResultManagementType)  GetResultById, GetLatestResult, ReleaseResultHandle;
                                                         emits R:ResultReadyEventType
        C:Cell  CellState, Reason, JobId, JobOrderId, CurrentStep, CurrentHole, HolesDone, StepsDone, TotalSteps
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextvars
import json
import re
import socket
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import yaml
from asyncua import Server, ua
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.permission_rules import User, UserRole
from cryptography.x509.oid import ExtendedKeyUsageOID

from cellctl.config.opcua import OpcUaConfig
from cellctl.fsm.controller import CellController, InvalidParams, Refused
from cellctl.fsm.job import JobError, parse_job
from cellctl.journal import Journal
from cellctl.foundation.logging import get_logger

from . import OpcUaStartError
from .api import journal_command
from .nodesets import Namespaces, load_nodesets
from .orders import ACTIVE, FINAL, STATES, JobOrder, OrderError, OrderStore

__all__ = ["OpcUaService", "OpcUaStartError", "SOURCE_PREFIX", "ROLE_METHODS", "result_id_of"]

SOURCE_PREFIX = "opcua-order:"  # the journal's job ``source`` for a job order: links the two across restarts
_ORDER_ID = re.compile(r"^[A-Za-z0-9_.:\-]{1,128}$")
_PROGRAM = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")
_FINAL_STATUS = {"completed": "Ended", "stopped": "Ended", "aborted": "Aborted", "failed": "Aborted",
                 "interrupted": "Aborted"}
#: which role may call which job-order method (everything else, and anonymous, is BadUserAccessDenied)
ROLE_METHODS: dict[str, set[str]] = {
    "mes": {"Store", "StoreAndStart", "Start", "RevokeStart", "Pause", "Resume", "Stop", "Abort", "Cancel", "Clear",
            "Update", "RequestJobResponseByJobOrderID", "RequestJobResponseByJobOrderState", "GetResultById",
            "GetLatestResult", "ReleaseResultHandle", "GetResultIdListFiltered"},
    "operator": {"Pause", "Resume", "Stop", "Abort", "RequestJobResponseByJobOrderID",
                 "RequestJobResponseByJobOrderState", "GetResultById", "GetLatestResult", "ReleaseResultHandle"},
}
_CALLER: contextvars.ContextVar[User | None] = contextvars.ContextVar("opcua_caller", default=None)
_ISA95_METHODS = {"Store": 7001, "Start": 7005, "StoreAndStart": 7004, "Stop": 7006, "Pause": 7007, "Resume": 7008,
                  "Update": 7009, "Abort": 7010, "Cancel": 7011, "Clear": 7012, "RevokeStart": 7013}
_ITEM_STATES = {"NotAvailable": 5005, "OutOfService": 5004, "Executing": 5006, "NotExecuting": 5007}
_ITEM_STATE_NUMBERS = {"OutOfService": 0, "NotAvailable": 1, "NotExecuting": 2, "Executing": 3}


class _Bad(Exception):
    def __init__(self, status: str, why: str):
        self.status, self.why = status, why
        super().__init__(f"{status}: {why}")


def result_id_of(cell: str, job_id: int) -> str:
    return f"{cell}:job:{job_id}"


def item_state_of(state: str) -> str:
    """MachineryItemState (OPC 40001-1) of a statechart state."""
    if state.startswith(("job", "homing", "stopping")):
        return "Executing"
    if state == "fault":
        return "OutOfService"
    if state in ("idle", "paused"):
        return "NotExecuting"
    return "NotAvailable"


class _Users:
    """asyncua user manager: name + password → a plain ``User`` (never Admin: no node management)."""

    def __init__(self, passwords: dict[str, str], roles: dict[str, str]):
        self._passwords, self.roles = passwords, roles
        self.log = get_logger("cellctl.opcua")

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        if not username:
            self.log.warning("anonymous login refused")
            return None
        expected = self._passwords.get(username)
        if expected is None or password is None or not _same(expected, password):
            self.log.warning("login refused", user=username)
            return None
        return User(role=UserRole.User, name=username)


def _same(a: str, b: str) -> bool:
    import hmac

    return hmac.compare_digest(a.encode(), b.encode())


class OpcUaService:
    """The daemon's handle on the OPC UA server: ``await start()`` once the controller runs, ``await close()``."""

    def __init__(self, cfg: OpcUaConfig, controller: CellController, journal: Journal):
        self.cfg = cfg
        self.controller = controller
        self.journal = journal
        self.log = get_logger("cellctl.opcua")
        self._daemon_loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._side: _CellServer | None = None
        self._sub: Any = None
        self._pump_task: asyncio.Task[Any] | None = None

    # -- daemon side ---------------------------------------------------------------------------------
    async def start(self) -> None:
        self._daemon_loop = asyncio.get_running_loop()
        passwords, roles = self._read_users()
        # the server thread competes for the GIL with the daemon's loop: a waiting thread gets it after the
        # switch interval, so 1 ms (not Python's 5 ms) bounds what a busy server can add to the loop's lag
        sys.setswitchinterval(min(sys.getswitchinterval(), 0.001))
        ready: concurrent.futures.Future[None] = concurrent.futures.Future()
        self._side = _CellServer(self.cfg, self, passwords, roles)
        self._sub = self.controller.bus.subscribe(4096)
        self._thread = threading.Thread(target=self._side.thread_main, args=(ready,), name="opcua", daemon=True)
        self._thread.start()
        try:
            async with asyncio.timeout(120.0):  # not wait_for (gh-86296)
                await asyncio.wrap_future(ready)
        except OpcUaStartError:
            self._sub.close()
            raise
        except Exception as exc:
            self._sub.close()
            raise OpcUaStartError(f"opcua: the server did not start: {type(exc).__name__}: {exc}") from exc
        self._pump_task = self._daemon_loop.create_task(self._pump(), name="opcua-bridge")
        self._push(self._snapshot("state", {}))

    def _read_users(self) -> tuple[dict[str, str], dict[str, str]]:
        passwords, roles = {}, {}
        for i, user in enumerate(self.cfg.users):
            try:
                text = Path(user.password_file).read_text().strip()
            except OSError as exc:
                raise OpcUaStartError(f"opcua.users[{i}].password_file {user.password_file}: cannot read it "
                                      f"({exc.strerror})") from None
            if len(text) < 8:
                raise OpcUaStartError(f"opcua.users[{i}].password_file {user.password_file}: the password must "
                                      f"have at least 8 characters")
            passwords[user.name], roles[user.name] = text, user.role
        return passwords, roles

    async def close(self) -> None:
        """Deliver what the controller announced last (e.g. the job aborted at shutdown), then stop."""
        if self._pump_task is not None:
            self._pump_task.cancel()
            await asyncio.gather(self._pump_task, return_exceptions=True)
        if self._sub is not None:
            while not self._sub.queue.empty():
                note = self._sub.queue.get_nowait()
                self._push(self._snapshot(note.kind, note.data))
            self._sub.close()
        side = self._side
        if side is not None and side.loop is not None and not side.loop.is_closed():
            try:
                side.loop.call_soon_threadsafe(side.request_stop)
            except RuntimeError:
                pass
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 5.0)
            if self._thread.is_alive():  # a daemon thread: it ends with the process
                self.log.warning("the OPC UA server did not stop within 5 s; exiting without it")

    async def _pump(self) -> None:
        while True:
            note = await self._sub.get()
            self._push(self._snapshot(note.kind, note.data))

    def _snapshot(self, kind: str, data: dict[str, Any]) -> dict[str, Any]:
        ctl = self.controller
        snap = {"kind": kind, "data": dict(data), "state": ctl.state, "reason": ctl.reason, "job": ctl.job_info(),
                "record": None}
        if kind == "job" and data.get("status") in _FINAL_STATUS and data.get("job_id") is not None:
            snap["record"] = self.journal.job(int(data["job_id"]))
        return snap

    def _push(self, snap: dict[str, Any]) -> None:
        side = self._side
        if side is None or side.loop is None or side.loop.is_closed():
            return
        try:
            side.loop.call_soon_threadsafe(side.on_snapshot, snap)
        except RuntimeError:
            pass  # the server's loop has just closed

    # -- run on the daemon's loop for the server thread -------------------------------------------------
    async def command(self, method: str, params: dict[str, Any], user: str, order_id: str | None) -> dict[str, Any]:
        """The same command path as the operator socket, journalled with the OPC UA user and job order."""
        logged = {k: v for k, v in params.items() if k != "job"}
        logged.update({"via": "opcua", "user": user, "job_order": order_id})
        try:
            result = await self.controller.command(method, params)
        except Refused as exc:
            self._record(method, logged, f"refused: {exc.reason}")
            raise
        except InvalidParams as exc:
            self._record(method, logged, f"invalid: {exc}")
            raise
        self._record(method, logged, "ok")
        return result

    def _record(self, method: str, logged: dict[str, Any], outcome: str) -> None:
        journal_command(self.journal, self.controller, self.log, method, logged, None, outcome)

    async def job_record(self, job_id: int) -> dict[str, Any] | None:
        return self.journal.job(job_id)

    async def jobs_of_orders(self) -> dict[str, dict[str, Any]]:
        """Recent journal jobs started for a job order, by order id (the recovery after a restart)."""
        out = {}
        for row in reversed(self.journal.jobs(limit=1000)):
            src = row.get("source") or ""
            if src.startswith(SOURCE_PREFIX):
                out[src[len(SOURCE_PREFIX):]] = row
        return out


class _CellServer:
    """Everything asyncua: runs in the ``opcua`` thread, on its own loop."""

    def __init__(self, cfg: OpcUaConfig, service: OpcUaService, passwords: dict[str, str], roles: dict[str, str]):
        self.cfg = cfg
        self.service = service
        self.users = _Users(passwords, roles)
        self.log = get_logger("cellctl.opcua")
        self.loop: asyncio.AbstractEventLoop | None = None
        self.server: Server | None = None
        self.ns: Namespaces | None = None
        self.store: OrderStore | None = None
        self.vars: dict[str, Any] = {}
        self._stop: asyncio.Event | None = None
        self._snaps: asyncio.Queue[dict[str, Any]] | None = None
        self._kick: asyncio.Event | None = None
        self._starting: str | None = None
        self._state = "(unknown)"
        self._current_job: int | None = None
        self._tasks: list[asyncio.Task[Any]] = []
        self._result_gen: Any = None
        self.counters = {"calls": 0, "refused": 0, "results": 0, "events": 0}

    # -- thread --------------------------------------------------------------------------------------
    def thread_main(self, ready: concurrent.futures.Future[None]) -> None:
        asyncio.run(self._main(ready))

    async def _main(self, ready: concurrent.futures.Future[None]) -> None:
        self.loop = asyncio.get_running_loop()
        self._stop, self._kick, self._snaps = asyncio.Event(), asyncio.Event(), asyncio.Queue()
        try:
            await self._setup()
        except BaseException as exc:  # noqa: BLE001 — the daemon reports it; this thread just ends
            if self.server is not None:
                await _quietly(self.server.stop())
            ready.set_exception(exc if isinstance(exc, OpcUaStartError) else
                                OpcUaStartError(f"opcua: {type(exc).__name__}: {exc}"))
            return
        self._tasks = [asyncio.create_task(self._apply_loop(), name="opcua-apply"),
                       asyncio.create_task(self._dispatch_loop(), name="opcua-dispatch")]
        ready.set_result(None)
        await self._recover()
        await self._stop.wait()
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        await _quietly(self.server.stop())
        if self.store is not None:
            self.store.close()
        self.log.info("OPC UA server stopped")

    def request_stop(self) -> None:
        # drain what is queued first: the last notifications (a job aborted at shutdown) become results
        async def stop_after_drain() -> None:
            assert self._snaps is not None and self._stop is not None
            deadline = time.monotonic() + 2.0
            while not self._snaps.empty() and time.monotonic() < deadline:
                await asyncio.sleep(0.01)
            self._stop.set()

        asyncio.get_running_loop().create_task(stop_after_drain())

    def on_snapshot(self, snap: dict[str, Any]) -> None:
        assert self._snaps is not None
        self._snaps.put_nowait(snap)

    async def _on_daemon(self, fn: Callable[..., Any], *args: Any) -> Any:
        loop = self.service._daemon_loop
        assert loop is not None
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(fn(*args), loop))

    # -- set-up --------------------------------------------------------------------------------------
    async def _certificates(self) -> tuple[Path, Path]:
        d = Path(self.cfg.certificate_dir)
        try:
            d.mkdir(parents=True, exist_ok=True, mode=0o700)
        except OSError as exc:
            raise OpcUaStartError(f"opcua.certificate_dir {d}: cannot create it ({exc.strerror})") from None
        key, cert = d / "server_key.pem", d / "server_cert.der"
        if not key.is_file() or not cert.is_file():
            host = self.cfg.host if self.cfg.host not in ("0.0.0.0", "::") else socket.gethostname()
            await setup_self_signed_certificate(key, cert, self.cfg.application_uri, host,
                                                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH],
                                                {"countryName": "DE", "organizationName": "cellctl",
                                                 "commonName": f"cellctl {self.cfg.cell_name}"})
            key.chmod(0o600)
            self.log.warning("generated a self-signed OPC UA server certificate (first start); give the MES this "
                             "certificate to trust, or replace both files with plant-issued ones",
                             certificate=str(cert), key=str(key))
        return key, cert

    async def _setup(self) -> None:
        key, cert = await self._certificates()
        self.store = OrderStore(self.cfg.state_path)
        server = Server(user_manager=self.users)
        self.server = server
        await server.init()
        server.set_endpoint(self.cfg.endpoint)
        server.set_server_name(f"cellctl {self.cfg.cell_name}")
        await server.set_application_uri(self.cfg.application_uri)
        server.set_security_policy([ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt])
        server.set_identity_tokens([ua.UserNameIdentityToken])
        await server.load_certificate(str(cert))
        await server.load_private_key(str(key))
        iserver = server.iserver
        iserver.max_subscriptions = self.cfg.max_subscriptions
        iserver.max_connections = self.cfg.max_connections
        iserver.max_pending_activation_seconds = 30.0
        server.limits.max_message_size = self.cfg.max_message_bytes
        server.limits.max_chunk_count = max(1, self.cfg.max_message_bytes // server.limits.max_recv_buffer + 1)
        _caller_aware_sessions(iserver)
        self.ns = await load_nodesets(server, f"urn:cellctl:{self.cfg.cell_name}")
        await self._build()
        try:
            await server.start()
        except OSError as exc:
            raise OpcUaStartError(f"opcua.endpoint {self.cfg.endpoint}: cannot listen ({exc.strerror or exc})") from None
        self.log.info("OPC UA server listening", endpoint=self.cfg.endpoint, security="Basic256Sha256 SignAndEncrypt",
                      users={u: r for u, r in self.users.roles.items()}, certificate=str(cert))

    def _nid(self, name: str) -> ua.NodeId:
        assert self.ns is not None
        return ua.NodeId(f"{self.cfg.cell_name}.{name}", self.ns.cell)

    async def _build(self) -> None:
        server, ns = self.server, self.ns
        assert server is not None and ns is not None
        machines = await server.nodes.objects.get_child([f"{ns.machinery}:Machines"])
        machine = await machines.add_object(self._nid("Machine"), ua.QualifiedName(self.cfg.cell_name, ns.cell))
        ident = await machine.add_object(self._nid("Identification"), ua.QualifiedName("Identification", ns.di),
                                         objecttype=ua.NodeId(1012, ns.machinery))
        await _set_child(ident, f"{ns.di}:Manufacturer", ua.LocalizedText("cellctl"))
        await _set_child(ident, f"{ns.di}:SerialNumber", self.cfg.cell_name)
        await _set_child(ident, f"{ns.machinery}:ProductInstanceUri", self.cfg.application_uri)
        blocks = await machine.add_folder(self._nid("MachineryBuildingBlocks"),
                                          ua.QualifiedName("MachineryBuildingBlocks", ns.machinery))
        item = await blocks.add_object(self._nid("MachineryItemState"), ua.QualifiedName("MachineryItemState", ns.machinery),
                                       objecttype=ua.NodeId(1002, ns.machinery))
        self.vars["item_state"] = await item.get_child(["0:CurrentState"])
        self.vars["item_state_id"] = await item.get_child(["0:CurrentState", "0:Id"])
        mode = await blocks.add_object(self._nid("OperationMode"), ua.QualifiedName("OperationMode", ns.machinery),
                                       objecttype=ua.NodeId(1008, ns.machinery))
        await (await mode.get_child(["0:CurrentState"])).write_value(ua.LocalizedText("Processing"))
        await (await mode.get_child(["0:CurrentState", "0:Id"])).write_value(ua.NodeId(5026, ns.machinery))
        # Job Management (40001-3) with the ISA-95 job-order methods it implements
        jm = await blocks.add_object(self._nid("JobManagement"), ua.QualifiedName("JobManagement", ns.jobs),
                                     objecttype=ua.NodeId(1003, ns.jobs))
        control = await jm.get_child([f"{ns.jobs}:JobOrderControl"])
        self.vars["job_orders"] = await control.get_child([f"{ns.isa95}:JobOrderList"])
        await (await control.get_child([f"{ns.isa95}:MaxDownloadableJobOrders"])).write_value(
            ua.Variant(self.cfg.max_job_orders, ua.VariantType.UInt16))
        for name, ident_ in _ISA95_METHODS.items():
            await self._add_method(control, name, ua.NodeId(ident_, ns.isa95), ns.isa95, getattr(self, f"_m_{name}"))
        results = await jm.get_child([f"{ns.jobs}:JobOrderResults"])
        for child in await results.get_children():
            bname = (await child.read_browse_name()).Name
            if await child.read_node_class() == ua.NodeClass.Method and hasattr(self, f"_m_{bname}"):
                server.link_method(child, self._guard(bname, getattr(self, f"_m_{bname}")))
        # Result Transfer (40001-101)
        rm = await blocks.add_object(self._nid("ResultManagement"), ua.QualifiedName("ResultManagement", ns.result),
                                     objecttype=ua.NodeId(1004, ns.result), instantiate_optional=True)
        for child in await rm.get_children():
            bname = (await child.read_browse_name()).Name
            if await child.read_node_class() == ua.NodeClass.Method:
                fn = getattr(self, f"_m_{bname}", None) or self._m_not_supported
                server.link_method(child, self._guard(bname, fn))
        self._result_gen = await server.get_event_generator(ua.NodeId(1002, ns.result), rm)
        # the live variables
        cell = await machine.add_object(self._nid("Cell"), ua.QualifiedName("Cell", ns.cell))
        for name, value, vtype in (("CellState", "(starting)", ua.VariantType.String),
                                   ("Reason", "", ua.VariantType.String),
                                   ("JobId", -1, ua.VariantType.Int64),
                                   ("JobOrderId", "", ua.VariantType.String),
                                   ("CurrentStep", "", ua.VariantType.String),
                                   ("CurrentHole", -1, ua.VariantType.Int32),
                                   ("HolesDone", 0, ua.VariantType.UInt32),
                                   ("StepsDone", 0, ua.VariantType.UInt32),
                                   ("TotalSteps", 0, ua.VariantType.UInt32)):
            self.vars[name] = await cell.add_variable(self._nid(f"Cell.{name}"), ua.QualifiedName(name, ns.cell),
                                                      ua.Variant(value, vtype))
        await self._publish_orders()

    async def _add_method(self, parent: Any, name: str, decl: ua.NodeId, ns_idx: int, fn: Callable[..., Any]) -> None:
        """An ISA-95 job-order method on our JobOrderControl, with the declaration's own arguments."""
        server = self.server
        assert server is not None
        decl_node = server.get_node(decl)
        ins = await (await decl_node.get_child(["0:InputArguments"])).read_value()
        outs = await (await decl_node.get_child(["0:OutputArguments"])).read_value()
        await parent.add_method(self._nid(f"JobOrderControl.{name}"), ua.QualifiedName(name, ns_idx),
                                self._guard(name, fn), list(ins), list(outs))

    def _guard(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """Role check, argument errors → status codes, never an exception into asyncua (→ BadUnexpectedError)."""

        async def call(parent: ua.NodeId, *args: Any) -> Any:
            self.counters["calls"] += 1
            user = _CALLER.get()
            uname = user.name if user is not None else None
            role = self.users.roles.get(uname or "")
            if role is None or name not in ROLE_METHODS[role]:
                self.counters["refused"] += 1
                self.log.warning("OPC UA call refused: role has no right", method=name, user=uname, role=role)
                return ua.StatusCode(ua.StatusCodes.BadUserAccessDenied)
            try:
                return await fn(uname, *args)
            except _Bad as exc:
                self.counters["refused"] += 1
                self.log.info("OPC UA call refused", method=name, user=uname, status=exc.status, why=exc.why)
                return ua.StatusCode(getattr(ua.StatusCodes, exc.status))
            except OrderError as exc:
                self.counters["refused"] += 1
                self.log.info("OPC UA call refused", method=name, user=uname, status=exc.status, why=str(exc))
                return ua.StatusCode(getattr(ua.StatusCodes, exc.status))
            except Exception as exc:  # noqa: BLE001 — a bug answers BadInternalError, never kills the server
                self.log.exception("OPC UA method failed", method=name, user=uname, error=repr(exc))
                return ua.StatusCode(ua.StatusCodes.BadInternalError)

        return call

    # -- arguments -----------------------------------------------------------------------------------
    @staticmethod
    def _args(args: tuple[Any, ...], *types: tuple[str, Any]) -> list[Any]:
        if len(args) < len(types):
            raise _Bad("BadArgumentsMissing", f"expected {len(types)} arguments, got {len(args)}")
        if len(args) > len(types):
            raise _Bad("BadTooManyArguments", f"expected {len(types)} arguments, got {len(args)}")
        out = []
        for (name, want), arg in zip(types, args):
            value = arg.Value if isinstance(arg, ua.Variant) else arg
            if want is None:
                out.append(value)
                continue
            if isinstance(want, ua.VariantType):
                vt = arg.VariantType if isinstance(arg, ua.Variant) else None
                if vt != want:
                    raise _Bad("BadTypeMismatch", f"{name} must be {want.name}, found {vt.name if vt else type(value).__name__}")
            elif not isinstance(value, want):
                raise _Bad("BadTypeMismatch", f"{name} must be {want.__name__}, found {type(value).__name__}")
            out.append(value)
        return out

    def _order_id(self, value: Any) -> str:
        if not isinstance(value, str) or not _ORDER_ID.match(value):
            raise _Bad("BadInvalidArgument", f"JobOrderID must be 1–128 characters of [A-Za-z0-9_.:-], found {value!r}")
        return value

    def _order(self, order_id: str) -> JobOrder:
        assert self.store is not None
        order = self.store.get(order_id)
        if order is None or order.cleared:
            raise _Bad("BadNotFound", f"no job order {order_id!r}")
        return order

    def _program(self, job_order: Any) -> tuple[str, dict[str, Any]]:
        masters = getattr(job_order, "WorkMasterID", None) or []
        if len(masters) != 1 or not isinstance(getattr(masters[0], "ID", None), str):
            raise _Bad("BadInvalidArgument", "WorkMasterID must hold exactly one entry: the program's name")
        name = masters[0].ID
        if not _PROGRAM.match(name):
            raise _Bad("BadInvalidArgument", f"program name {name!r}: 1–64 characters of [A-Za-z0-9_.-]")
        path = Path(self.cfg.programs_dir) / f"{name}.yaml"
        if not path.is_file():
            raise _Bad("BadNotFound", f"unknown job program {name!r} (no {path})")
        if path.stat().st_size > 4 * 1024 * 1024:
            raise _Bad("BadInvalidArgument", f"program {name!r}: file larger than 4 MiB")
        try:
            spec = yaml.safe_load(path.read_text())
            parse_job(spec, str(path))
        except (yaml.YAMLError, JobError) as exc:
            raise _Bad("BadInvalidArgument", f"program {name!r} is not a valid job: {exc}") from None
        return name, spec

    # -- job-order methods (ISA-95 JobOrderReceiver) ----------------------------------------------------
    async def _store(self, user: str, args: tuple[Any, ...], start: bool) -> list[ua.Variant]:
        assert self.store is not None
        job_order, _comment = self._args(args, ("JobOrder", ua.ISA95JobOrderDataType), ("Comment", None))
        order_id = self._order_id(job_order.JobOrderID)
        program, spec = self._program(job_order)
        state = "AllowedToStart" if start else "NotAllowedToStart"
        self.store.add(order_id, program, spec, state, self.cfg.max_job_orders)
        self.log.info("job order stored", order=order_id, program=program, state=state, user=user)
        await self._publish_orders()
        self._kick_dispatch()
        return [ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_Store(self, user: str, *args: Any) -> list[ua.Variant]:
        return await self._store(user, args, start=False)

    async def _m_StoreAndStart(self, user: str, *args: Any) -> list[ua.Variant]:
        return await self._store(user, args, start=True)

    def _id_and_comment(self, args: tuple[Any, ...]) -> tuple[str, str | None]:
        order_id, comment = self._args(args, ("JobOrderID", ua.VariantType.String), ("Comment", None))
        text = None
        if isinstance(comment, list) and comment and isinstance(comment[0], ua.LocalizedText):
            text = comment[0].Text
        return self._order_id(order_id), text

    async def _transition(self, order_id: str, allowed: tuple[str, ...], new: str, what: str) -> list[ua.Variant]:
        assert self.store is not None
        order = self._order(order_id)
        if order.state not in allowed:
            raise _Bad("BadInvalidState", f"{what}: job order {order_id!r} is {order.state} (needs {' or '.join(allowed)})")
        self.store.set_state(order_id, new)
        await self._publish_orders()
        self._kick_dispatch()
        return [ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_Start(self, user: str, *args: Any) -> list[ua.Variant]:
        order_id, _ = self._id_and_comment(args)
        return await self._transition(order_id, ("NotAllowedToStart",), "AllowedToStart", "Start")

    async def _m_RevokeStart(self, user: str, *args: Any) -> list[ua.Variant]:
        order_id, _ = self._id_and_comment(args)
        if self._starting == order_id:
            raise _Bad("BadInvalidState", f"RevokeStart: job order {order_id!r} is being started")
        return await self._transition(order_id, ("AllowedToStart",), "NotAllowedToStart", "RevokeStart")

    async def _m_Cancel(self, user: str, *args: Any) -> list[ua.Variant]:
        assert self.store is not None
        order_id, _ = self._id_and_comment(args)
        order = self._order(order_id)
        if order.state not in ("NotAllowedToStart", "AllowedToStart") or self._starting == order_id:
            raise _Bad("BadInvalidState", f"Cancel: job order {order_id!r} is {order.state}")
        self.store.remove(order_id)
        await self._publish_orders()
        return [ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_Clear(self, user: str, *args: Any) -> list[ua.Variant]:
        """The MES's acknowledgement: an ended or aborted order (and its result) leaves the list."""
        assert self.store is not None
        order_id, _ = self._id_and_comment(args)
        order = self._order(order_id)
        if order.state not in FINAL:
            raise _Bad("BadInvalidState", f"Clear: job order {order_id!r} is {order.state} (needs Ended or Aborted)")
        self.store.clear(order_id)
        self.log.info("job order cleared: result acknowledged", order=order_id, result=order.result_id, user=user)
        await self._publish_orders()
        return [ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_Update(self, user: str, *args: Any) -> Any:
        raise _Bad("BadNotSupported", "Update: a stored job order is not changed; Cancel it and store a new one")

    async def _m_not_supported(self, user: str, *args: Any) -> Any:
        raise _Bad("BadNotSupported", "not implemented by this cell")

    async def _command(self, user: str, order: JobOrder, method: str, params: dict[str, Any]) -> None:
        try:
            await self._on_daemon(self.service.command, method, params, user, order.order_id)
        except Refused as exc:
            raise _Bad("BadInvalidState", str(exc)) from None
        except InvalidParams as exc:
            raise _Bad("BadInvalidArgument", str(exc)) from None

    async def _running(self, order_id: str, allowed: tuple[str, ...], what: str) -> JobOrder:
        order = self._order(order_id)
        if order.state not in allowed or order.job_id is None or order.job_id != self._current_job:
            raise _Bad("BadInvalidState", f"{what}: job order {order_id!r} is {order.state}, not {' or '.join(allowed)}")
        return order

    async def _m_Pause(self, user: str, *args: Any) -> list[ua.Variant]:
        order_id, _ = self._id_and_comment(args)
        order = await self._running(order_id, ("Running",), "Pause")
        await self._command(user, order, "pause", {})
        return [ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_Resume(self, user: str, *args: Any) -> list[ua.Variant]:
        order_id, _ = self._id_and_comment(args)
        order = await self._running(order_id, ("Interrupted",), "Resume")
        await self._command(user, order, "resume", {})
        return [ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_Stop(self, user: str, *args: Any) -> list[ua.Variant]:
        order_id, _ = self._id_and_comment(args)
        order = await self._running(order_id, ACTIVE, "Stop")
        await self._command(user, order, "stop", {})
        return [ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_Abort(self, user: str, *args: Any) -> list[ua.Variant]:
        assert self.store is not None
        order_id, comment = self._id_and_comment(args)
        order = self._order(order_id)
        if order.state in ("NotAllowedToStart", "AllowedToStart") and self._starting != order_id:
            self.store.set_state(order_id, "Aborted")  # never ran: no job, so no result
            await self._publish_orders()
            return [ua.Variant(0, ua.VariantType.UInt64)]
        order = await self._running(order_id, ACTIVE, "Abort")
        await self._command(user, order, "abort", {"reason": comment or f"job order aborted by the MES ({user})"})
        return [ua.Variant(0, ua.VariantType.UInt64)]

    # -- results --------------------------------------------------------------------------------------
    def _result_data(self, order: JobOrder) -> Any:
        r = order.result or {}

        def t(x: Any) -> datetime | None:
            return None if x is None else datetime.fromtimestamp(float(x), timezone.utc)

        ok = r.get("status") == "completed"
        meta = ua.ResultMetaDataType(
            ResultId=order.result_id, IsPartial=False, IsSimulated=False,
            ResultState=1 if ok else 0, InternalRecipeId=order.program, ExternalRecipeId=order.program,
            JobId=order.order_id, CreationTime=t(r.get("finished")) or datetime.now(timezone.utc),
            ProcessingTimes=ua.ProcessingTimesDataType(StartTime=t(r.get("created")), EndTime=t(r.get("finished"))),
            ResultEvaluation=ua.ResultEvaluationEnum.OK if ok else ua.ResultEvaluationEnum.NotOK,
            ResultEvaluationDetails=ua.LocalizedText(f"{r.get('status')}" + (f": {r['reason']}" if r.get("reason") else "")),
            FileFormat=["application/json"])
        return ua.ResultDataType(ResultMetaData=meta,
                                 ResultContent=[ua.Variant(json.dumps(r, default=str), ua.VariantType.String)])

    def _result_out(self, order: JobOrder | None) -> list[ua.Variant]:
        if order is None or order.result is None:
            raise _Bad("BadNotFound", "no such result")
        return [ua.Variant(0, ua.VariantType.UInt32), ua.Variant(self._result_data(order)), ua.Variant(0, ua.VariantType.Int32)]

    async def _m_GetResultById(self, user: str, *args: Any) -> list[ua.Variant]:
        assert self.store is not None
        rid, _timeout = self._args(args, ("ResultId", ua.VariantType.String), ("Timeout", None))
        return self._result_out(self.store.by_result(rid))

    async def _m_GetLatestResult(self, user: str, *args: Any) -> list[ua.Variant]:
        assert self.store is not None
        self._args(args, ("Timeout", None))
        return self._result_out(self.store.latest_result())

    async def _m_ReleaseResultHandle(self, user: str, *args: Any) -> list[ua.Variant]:
        self._args(args, ("ResultHandle", None))
        return [ua.Variant(0, ua.VariantType.Int32)]

    def _job_response(self, order: JobOrder) -> Any:
        state = ua.ISA95StateDataType(StateText=ua.LocalizedText(order.state), StateNumber=STATES[order.state])
        data = [ua.ISA95ParameterDataType(ID="ResultId", Value=ua.Variant(order.result_id or "", ua.VariantType.String))]
        if order.result is not None:
            data.append(ua.ISA95ParameterDataType(ID="Result", Value=ua.Variant(json.dumps(order.result, default=str),
                                                                              ua.VariantType.String)))
        return ua.ISA95JobResponseDataType(JobResponseID=order.result_id or order.order_id, JobOrderID=order.order_id,
                                           JobState=[state], JobResponseData=data)

    async def _m_RequestJobResponseByJobOrderID(self, user: str, *args: Any) -> list[ua.Variant]:
        (order_id,) = self._args(args, ("JobOrderID", ua.VariantType.String))
        order = self._order(self._order_id(order_id))
        return [ua.Variant(self._job_response(order)), ua.Variant(0, ua.VariantType.UInt64)]

    async def _m_RequestJobResponseByJobOrderState(self, user: str, *args: Any) -> list[ua.Variant]:
        assert self.store is not None
        (states,) = self._args(args, ("JobOrderState", None))
        wanted = {getattr(s, "StateNumber", None) for s in (states or [])}
        out = [self._job_response(o) for o in self.store.listed() if STATES[o.state] in wanted]
        return [ua.Variant(out, ua.VariantType.ExtensionObject), ua.Variant(0, ua.VariantType.UInt64)]

    # -- the controller's notifications --------------------------------------------------------------
    async def _apply_loop(self) -> None:
        assert self._snaps is not None
        while True:
            snap = await self._snaps.get()
            try:
                await self._apply(snap)
            except Exception as exc:  # noqa: BLE001 — one bad update must not stop the server's view
                self.log.exception("OPC UA update failed", error=repr(exc))

    async def _apply(self, snap: dict[str, Any]) -> None:
        assert self.store is not None
        state, job = snap["state"], snap["job"]
        self._state = state
        self._current_job = job["id"] if job else None
        order = self.store.by_job(job["id"]) if job else None
        await self._write_live(state, snap.get("reason"), job, order)
        if order is not None and order.state not in FINAL:
            new = "Interrupted" if state == "paused" else "Running"
            if order.state != new:
                self.store.set_state(order.order_id, new)
                await self._publish_orders()
        record = snap.get("record")
        if record is not None:
            await self._finish(record)
        if job is None:
            await self._reconcile()
        if state == "idle":
            self._kick_dispatch()

    async def _write_live(self, state: str, reason: str | None, job: dict[str, Any] | None, order: JobOrder | None) -> None:
        assert self.ns is not None
        item = item_state_of(state)
        step = (job or {}).get("step") or {}
        waypoints = int((job or {}).get("waypoints") or 0)
        holes_done = (job or {}).get("holes_done")
        if holes_done is None:  # the motion job: a "hole" is a waypoint, done when its steps are
            holes_done = step.get("waypoint", waypoints) if job else 0
        hole = (job or {}).get("hole", step.get("waypoint"))
        values = {"CellState": (state, ua.VariantType.String), "Reason": (reason or "", ua.VariantType.String),
                  "JobId": (job["id"] if job else -1, ua.VariantType.Int64),
                  "JobOrderId": (order.order_id if order else "", ua.VariantType.String),
                  "CurrentStep": (step.get("kind", "") if job else "", ua.VariantType.String),
                  "CurrentHole": (-1 if hole is None else int(hole), ua.VariantType.Int32),
                  "HolesDone": (int(holes_done), ua.VariantType.UInt32),
                  "StepsDone": (int((job or {}).get("cursor", 0)), ua.VariantType.UInt32),
                  "TotalSteps": (int((job or {}).get("total_steps", 0)), ua.VariantType.UInt32)}
        for name, (value, vtype) in values.items():
            await self.vars[name].write_value(ua.Variant(value, vtype))
        await self.vars["item_state"].write_value(ua.LocalizedText(item))
        await self.vars["item_state_id"].write_value(ua.NodeId(_ITEM_STATES[item], self.ns.machinery))

    async def _reconcile(self) -> None:
        """Orders still running whose job is no longer current: their end is in the journal."""
        assert self.store is not None
        for order in self.store.listed():
            if order.state in ACTIVE and order.job_id is not None and order.result is None:
                record = await self._on_daemon(self.service.job_record, order.job_id)
                if record is not None and record.get("status") in _FINAL_STATUS:
                    await self._finish(record)

    async def _finish(self, record: dict[str, Any]) -> None:
        """A job that ran for an order has ended: the order's result, once (its id comes from the job's)."""
        assert self.store is not None and self.ns is not None
        src = record.get("source") or ""
        order = self.store.get(src[len(SOURCE_PREFIX):]) if src.startswith(SOURCE_PREFIX) else None
        if order is None or order.result is not None:
            return
        status = record.get("status")
        rid = result_id_of(self.cfg.cell_name, int(record["id"]))
        steps = [{k: s.get(k) for k in ("idx", "kind", "outcome", "params", "measured", "started", "finished")}
                 for s in record.get("steps", [])]
        result = {"result_id": rid, "job_order_id": order.order_id, "job_id": record["id"], "program": order.program,
                  "status": status, "reason": record.get("reason"), "created": record.get("created"),
                  "finished": record.get("finished"), "total_steps": record.get("total_steps"),
                  "last_finished_step": record.get("last_finished_step"), "steps": steps,
                  "faults": record.get("faults", [])}
        self.store.set_result(order.order_id, _FINAL_STATUS[status], rid, result)
        if order.job_id is None:
            self.store.set_state(order.order_id, _FINAL_STATUS[status], job_id=int(record["id"]))
        self.counters["results"] += 1
        self.log.info("job order result", order=order.order_id, result=rid, status=status)
        await self._publish_orders()
        done = self.store.get(order.order_id)
        assert done is not None
        gen = self._result_gen
        gen.event.Result = self._result_data(done)
        gen.event.Severity = 100 if status == "completed" else 500
        await gen.trigger(message=f"result {rid} of job order {order.order_id}: {status}")
        self.counters["events"] += 1

    async def _publish_orders(self) -> None:
        assert self.store is not None
        listed = []
        for o in self.store.listed():
            jo = ua.ISA95JobOrderDataType(JobOrderID=o.order_id, WorkMasterID=[ua.ISA95WorkMasterDataType(ID=o.program)])
            st = ua.ISA95StateDataType(StateText=ua.LocalizedText(o.state), StateNumber=STATES[o.state])
            listed.append(ua.ISA95JobOrderAndStateDataType(JobOrder=jo, State=[st]))
        await self.vars["job_orders"].write_value(ua.Variant(listed, ua.VariantType.ExtensionObject))

    # -- starting orders -----------------------------------------------------------------------------
    def _kick_dispatch(self) -> None:
        if self._kick is not None:
            self._kick.set()

    async def _dispatch_loop(self) -> None:
        assert self._kick is not None and self.store is not None
        while True:
            await self._kick.wait()
            self._kick.clear()
            if self._starting is not None or self._state != "idle":
                continue
            order = self.store.next_to_start()
            if order is None:
                continue
            self._starting = order.order_id
            try:
                result = await self._on_daemon(self.service.command, "start",
                                               {"job": order.spec, "source": SOURCE_PREFIX + order.order_id},
                                               "(dispatch)", order.order_id)
                current = self.store.get(order.order_id)
                if current is not None and current.state == "AllowedToStart":
                    self.store.set_state(order.order_id, "Running", job_id=int(result["job_id"]))
                else:  # it already ended (a very short job): keep the end, record the job
                    self.store.set_state(order.order_id, current.state if current else "Running",
                                         job_id=int(result["job_id"]))
                self.log.info("job order started", order=order.order_id, job=result["job_id"])
            except Refused as exc:
                self.log.info("job order waits: the cell refused the start", order=order.order_id, reason=exc.reason)
            except InvalidParams as exc:
                self.log.warning("job order cannot run on this cell", order=order.order_id, why=str(exc))
                self.store.set_state(order.order_id, "Aborted")
            finally:
                self._starting = None
            await self._publish_orders()

    async def _recover(self) -> None:
        """After a (re)start: link orders to the journal's jobs, end those interrupted, hold the waiting ones."""
        assert self.store is not None
        jobs = await self._on_daemon(self.service.jobs_of_orders)
        for order in self.store.listed():
            if order.state in FINAL:
                continue
            row = jobs.get(order.order_id)
            if row is not None and order.job_id is None:
                self.store.set_state(order.order_id, "Running", job_id=int(row["id"]))
            elif row is None and order.state == "AllowedToStart":
                self.store.set_state(order.order_id, "NotAllowedToStart")
                self.log.warning("job order held after a restart: the MES must Start it again", order=order.order_id)
            elif row is None and order.state in ACTIVE:
                self.store.set_state(order.order_id, "Aborted")
        await self._reconcile()
        await self._publish_orders()
        pending = [o.order_id for o in self.store.listed() if o.result is not None]
        if pending:
            self.log.info("results not yet acknowledged by the MES", results=pending)


def _caller_aware_sessions(iserver: Any) -> None:
    """Each session's method calls run with its user in :data:`_CALLER` (asyncua passes no user to methods)."""
    create = iserver.create_session

    def create_session(name: str, user: User = User(role=UserRole.Anonymous), external: bool = False) -> Any:
        session = create(name, user=user, external=external)
        call = session.call

        async def call_as_user(params: Any) -> Any:
            token = _CALLER.set(session.user)
            try:
                return await call(params)
            finally:
                _CALLER.reset(token)

        session.call = call_as_user
        return session

    iserver.create_session = create_session


async def _set_child(node: Any, path: str, value: Any) -> None:
    try:
        await (await node.get_child([path])).write_value(value)
    except ua.UaError:
        pass  # an optional property the type does not instantiate


async def _quietly(coro: Any) -> None:
    try:
        await coro
    except Exception:  # noqa: BLE001
        pass
