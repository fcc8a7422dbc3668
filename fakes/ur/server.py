"""The fake UR controller's sockets: RTDE (30004), dashboard (29999), script (30003) and the test hooks.

Plain threads and blocking sockets: one thread per connection reads requests, one tick thread runs the
control cycle at the profile's rate (125 or 500 Hz), sleeping to absolute deadlines, and writes the data
packages.  Everything shared is guarded by one lock.  Run it in its own process (``python -m fakes.ur``):
``ur_rtde``'s constructors hold the GIL while they wait for replies, so a fake in the client's process
deadlocks.
"""

from __future__ import annotations

import json
import logging
import re
import socket
import struct
import threading
import time
from collections import deque

import numpy as np

from .arm_sim import ArmNoise
from .controller import Controller, RobotMode, SafetyMode, plane_from_dict
from .dashboard import Dashboard, read_line
from .wire import (HEADER, RTDE_CONTROL_PACKAGE_PAUSE, RTDE_CONTROL_PACKAGE_SETUP_INPUTS,
                   RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS, RTDE_CONTROL_PACKAGE_START, RTDE_DATA_PACKAGE,
                   RTDE_GET_URCONTROL_VERSION, RTDE_REQUEST_PROTOCOL_VERSION, MAX_RECIPE_BYTES, FieldTable, Recipe,
                   pack)

log = logging.getLogger("fakes.ur")

__all__ = ["FakeUrServer", "RTDE_PORT", "DASHBOARD_PORT", "SCRIPT_PORT", "HOOK_PORT"]

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT, HOOK_PORT = 30004, 29999, 30003, 30100


def _recv_exact(sock: socket.socket, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        try:
            chunk = sock.recv(n - len(buf))
        except OSError:
            return None
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


class _RtdeConnection:
    """One RTDE client: its protocol version, output recipe, input recipes and the inputs it holds."""

    def __init__(self, server: "FakeUrServer", sock: socket.socket, peer: tuple):
        self.server = server
        self.sock = sock
        self.peer = peer
        self.protocol = 1
        self.output: Recipe | None = None
        self.decimation = 1
        self.output_rate = 0.0
        self.inputs: dict[int, Recipe] = {}
        self.next_input_id = 1
        self.claimed: set[str] = set()
        self.streaming = False
        self.alive = True
        self.delayed: deque[tuple[float, bytes]] = deque()
        self.send_lock = threading.Lock()

    def send(self, data: bytes) -> None:
        with self.send_lock:
            try:
                self.sock.sendall(data)
            except OSError:
                self.close()

    def close(self) -> None:
        if self.alive:
            self.alive = False
            try:
                self.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self.sock.close()

    def run(self) -> None:
        try:
            while self.alive:
                head = _recv_exact(self.sock, 3)
                if head is None:
                    break
                size, ptype = HEADER.unpack(head)
                if size < 3:
                    log.warning("RTDE %s: malformed header (size %d): closing", self.peer, size)
                    break
                payload = _recv_exact(self.sock, size - 3) if size > 3 else b""
                if payload is None:
                    break
                try:
                    self.handle(ptype, payload)
                except (struct.error, ValueError, UnicodeDecodeError, IndexError) as exc:
                    log.warning("RTDE %s: malformed package type %d (%d bytes) ignored: %s", self.peer, ptype,
                                size, exc)
        finally:
            self.close()
            self.server._forget_rtde(self)

    def handle(self, ptype: int, payload: bytes) -> None:
        srv = self.server
        if ptype == RTDE_REQUEST_PROTOCOL_VERSION:
            (self.protocol,) = struct.unpack(">H", payload[:2])
            self.send(pack(ptype, bytes([1 if self.protocol in (1, 2) else 0])))
        elif ptype == RTDE_GET_URCONTROL_VERSION:
            self.send(pack(ptype, struct.pack(">IIII", *srv.core.version)))
        elif ptype == RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS:
            self.setup_outputs(payload)
        elif ptype == RTDE_CONTROL_PACKAGE_SETUP_INPUTS:
            self.setup_inputs(payload)
        elif ptype == RTDE_CONTROL_PACKAGE_START:
            self.streaming = self.output is not None
            self.send(pack(ptype, bytes([1 if self.streaming else 0])))
        elif ptype == RTDE_CONTROL_PACKAGE_PAUSE:
            self.streaming = False
            self.send(pack(ptype, b"\x01"))
        elif ptype == RTDE_DATA_PACKAGE:
            rid = payload[0]
            recipe = self.inputs.get(rid)
            if recipe is None:
                log.warning("RTDE %s: data package for unknown input recipe %d ignored", self.peer, rid)
                return
            if len(payload) != recipe.struct.size:
                srv.core.counters["bad_packages"] = srv.core.counters.get("bad_packages", 0) + 1
                log.warning("RTDE %s: input recipe %d package has %d bytes, expected %d: ignored", self.peer, rid,
                            len(payload), recipe.struct.size)
                return
            values = recipe.unpack(payload)
            with srv.lock:
                srv.core.apply_inputs(values, time.monotonic())
        else:
            log.warning("RTDE %s: unknown package type %d ignored", self.peer, ptype)

    def setup_outputs(self, payload: bytes) -> None:
        """The output recipe (the guide's RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS).  v2: double frequency, then the
        names; the reply is uint8 recipe id + types.  v1: names only, the reply has no recipe id and the
        data packages carry none, at the full rate.  The output rate is ``rate / floor(rate / frequency)``
        (the guide's floor rule); a frequency outside [1, rate] Hz or more than 2048 bytes of names is
        refused with recipe id 0 and no recipe, so a following start is refused too."""
        srv = self.server
        ptype = RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS
        if self.protocol >= 2:
            (freq,) = struct.unpack(">d", payload[:8])
            raw = payload[8:]
        else:
            freq, raw = srv.rate, payload
        names = [n for n in raw.decode().split(",") if n]
        types = [srv.fields.output_type(n) or "NOT_FOUND" for n in names]
        error = None
        if len(raw) > MAX_RECIPE_BYTES:
            error = f"{len(raw)} bytes of field names (at most {MAX_RECIPE_BYTES})"
        elif not names:
            error = "no field names"
        elif "NOT_FOUND" in types:
            error = f"unknown fields for controller {srv.version_text}: " + \
                ", ".join(n for n, t in zip(names, types) if t == "NOT_FOUND")
        elif not (1.0 <= freq <= srv.rate):
            error = f"frequency {freq:g} Hz outside 1..{srv.rate:g} Hz"
        if error is None:
            self.output = Recipe.build(1, names, types, with_id=self.protocol >= 2)
            self.decimation = int(srv.rate // freq)
            self.output_rate = srv.rate / self.decimation
        else:
            self.output = None
            log.warning("RTDE %s: output recipe refused: %s", self.peer, error)
        body = ",".join(types).encode()
        if self.protocol >= 2:
            body = bytes([1 if error is None else 0]) + body
        self.send(pack(ptype, body))

    def setup_inputs(self, payload: bytes) -> None:
        """An input recipe: NOT_FOUND for fields the version lacks, IN_USE for inputs another connection
        holds; recipe id 0 when refused (also for more than 2048 bytes of names)."""
        srv = self.server
        names = [n for n in payload.decode().split(",") if n]
        with srv.lock:
            types = []
            for n in names:
                t = srv.fields.input_type(n)
                holder = srv.input_owner.get(n)
                types.append("NOT_FOUND" if t is None else "IN_USE" if holder not in (None, self) else t)
            ok = bool(names) and len(payload) <= MAX_RECIPE_BYTES and \
                all(t not in ("NOT_FOUND", "IN_USE") for t in types)
            rid = 0
            if ok:
                rid = self.next_input_id
                self.next_input_id += 1
                self.inputs[rid] = Recipe.build(rid, names, types)
                for n in names:
                    srv.input_owner[n] = self
                    self.claimed.add(n)
        if not ok:
            why = f"{len(payload)} bytes of field names (at most {MAX_RECIPE_BYTES})" \
                if len(payload) > MAX_RECIPE_BYTES else dict(zip(names, types))
            log.warning("RTDE %s: input recipe refused: %s", self.peer, why)
        self.send(pack(RTDE_CONTROL_PACKAGE_SETUP_INPUTS, bytes([rid]) + ",".join(types).encode()))


class FakeUrServer:
    """The fake controller process: servers, control cycle and hooks around one :class:`Controller`."""

    def __init__(self, core: Controller, host: str, hook_port: int = HOOK_PORT):
        self.core = core
        self.host = host
        self.hook_port = hook_port
        self.rate = float(core.profile.control_frequency_hz)
        self.fields = FieldTable(core.version)
        self.dashboard_server = Dashboard(core)
        self.version_text = ".".join(str(v) for v in core.version)
        self.lock = threading.RLock()
        self.rtde: list[_RtdeConnection] = []
        self.input_owner: dict[str, _RtdeConnection] = {}
        self.others: list[socket.socket] = []  # dashboard and script connections (dropped by the hook)
        self.frozen = False
        self.latency = 0.0
        self.jitter = 0.0  # s: each RTDE state leaves latency + |N(0, jitter)| late, in order (world noise)
        self._jitter_rng = np.random.default_rng(7)
        self._release_at = 0.0
        self.running = threading.Event()
        self.listeners: dict[int, socket.socket] = {}
        self.down_until: float | None = None  # rebooting: RTDE, dashboard and script ports refuse until then
        self._boot_timer: threading.Timer | None = None
        self._initial_latency = 0.0  # the latency at start (the world's noise): what ``reset`` goes back to
        self.tick_stats = {"late_cycles": 0, "max_lateness_s": 0.0}
        self._tick = 0

    # -- lifecycle ------------------------------------------------------------------------------------------
    def _device_ports(self) -> tuple[tuple[int, object], ...]:
        """The controller's own servers (down while it reboots); the hook port is the fake's, always up."""
        return ((RTDE_PORT, self._serve_rtde), (DASHBOARD_PORT, self._serve_dashboard),
                (SCRIPT_PORT, self._serve_script))

    def _listen(self, port: int, handler) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((self.host, port))
        s.listen(8)
        self.listeners[port] = s
        threading.Thread(target=self._accept, args=(s, handler), daemon=True, name=f"accept-{port}").start()

    def _close_listener(self, port: int) -> None:
        s = self.listeners.pop(port, None)
        if s is not None:
            try:
                s.shutdown(socket.SHUT_RDWR)  # wakes the accept() blocked on it (close alone does not)
            except OSError:
                pass
            s.close()

    def start(self) -> None:
        self.running.set()
        self._initial_latency = self.latency
        for port, handler in (*self._device_ports(), (self.hook_port, self._serve_hooks)):
            self._listen(port, handler)
        threading.Thread(target=self._cycle, daemon=True, name="control-cycle").start()

    def stop(self) -> None:
        self.running.clear()
        with self.lock:
            if self._boot_timer is not None:
                self._boot_timer.cancel()
            for port in list(self.listeners):
                self._close_listener(port)
        self.drop_connections()

    # -- reboot ---------------------------------------------------------------------------------------------
    def reboot(self, down_s: float, power_on: bool = True) -> None:
        """The controller reboots: every RTDE, dashboard and script connection is closed, their ports refuse
        connections (nothing listens: ECONNREFUSED) for ``down_s``, the controller comes back in its boot
        state (:meth:`Controller.reboot`), then the ports listen again.  The hook port stays up throughout
        (and the truth stream with it: the arm, braked, is still there).  A reboot while rebooting restarts
        the down time."""
        if not 0 <= down_s <= 3600:
            raise ValueError(f"reboot: down_s must be 0..3600 s, got {down_s!r}")
        with self.lock:
            if self._boot_timer is not None:
                self._boot_timer.cancel()
            for port, _ in self._device_ports():
                self._close_listener(port)
            self.down_until = time.monotonic() + down_s
            self.frozen = False
            self.core.reboot(power_on)
        self.drop_connections()
        timer = threading.Timer(down_s, self._boot_done)
        timer.daemon = True
        with self.lock:
            self._boot_timer = timer
        timer.start()

    def _boot_done(self) -> None:
        with self.lock:
            if not self.running.is_set() or self.down_until is None:
                return
            try:
                for port, handler in self._device_ports():
                    if port not in self.listeners:
                        self._listen(port, handler)
            except OSError as exc:  # e.g. the port taken meanwhile: try again shortly, say why
                log.warning("reboot: cannot listen again yet: %s", exc)
                self._boot_timer = threading.Timer(0.2, self._boot_done)
                self._boot_timer.daemon = True
                self._boot_timer.start()
                return
            self.down_until = None
            self._boot_timer = None
            self.core.note("controller booted: RTDE, dashboard and script ports listening again")

    @property
    def rebooting(self) -> bool:
        return self.down_until is not None

    def _refuse_while_down(self, sock: socket.socket) -> bool:
        """A connection accepted just before the reboot closed the listener: close it too."""
        if self.down_until is None:
            return False
        try:
            sock.close()
        except OSError:
            pass
        return True

    def _accept(self, listener: socket.socket, handler) -> None:
        while self.running.is_set():
            try:
                sock, peer = listener.accept()
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            threading.Thread(target=handler, args=(sock, peer), daemon=True).start()

    def drop_connections(self) -> None:
        with self.lock:
            conns, others = list(self.rtde), list(self.others)
        for c in conns:
            c.close()
        for s in others:
            try:
                s.shutdown(socket.SHUT_RDWR)
                s.close()
            except OSError:
                pass

    # -- RTDE -----------------------------------------------------------------------------------------------
    def _serve_rtde(self, sock: socket.socket, peer: tuple) -> None:
        sock.settimeout(None)
        conn = _RtdeConnection(self, sock, peer)
        with self.lock:
            if self._refuse_while_down(sock):
                return
            self.rtde.append(conn)
        conn.run()

    def _forget_rtde(self, conn: _RtdeConnection) -> None:
        with self.lock:
            if conn in self.rtde:
                self.rtde.remove(conn)
            for n in conn.claimed:
                if self.input_owner.get(n) is conn:
                    del self.input_owner[n]
            conn.claimed.clear()

    def _cycle(self) -> None:
        period = 1.0 / self.rate
        deadline = time.monotonic()
        while self.running.is_set():
            deadline += period
            outgoing: list[tuple[_RtdeConnection, bytes]] = []
            with self.lock:
                self.core.step()
                self._tick += 1
                streams = [c for c in self.rtde if c.streaming and c.alive and self._tick % c.decimation == 0]
                if streams and not self.frozen:
                    snap = self.core.snapshot(frozenset().union(*(c.output.names for c in streams)))
                    value = self.core.value
                    for c in streams:
                        flat: list = [c.output.id] if c.output.with_id else []
                        for name, typ in zip(c.output.names, c.output.types):
                            v = value(snap, name, typ)
                            if isinstance(v, tuple):
                                flat.extend(v)
                            else:
                                flat.append(v)
                        outgoing.append((c, pack(RTDE_DATA_PACKAGE, c.output.struct.pack(*flat))))
                latency = self.latency
            now = time.monotonic()
            if outgoing and self.jitter > 0:
                latency += abs(float(self._jitter_rng.normal(0.0, self.jitter)))
            if latency > 0:
                self._release_at = max(now + latency, self._release_at)  # jitter never reorders states
            for c, data in outgoing:
                if latency > 0:
                    c.delayed.append((self._release_at, data))
                else:
                    c.send(data)
            if latency > 0 or any(c.delayed for c in self.rtde):
                for c in list(self.rtde):
                    while c.delayed and c.delayed[0][0] <= now:
                        c.send(c.delayed.popleft()[1])
            lateness = time.monotonic() - deadline
            if lateness > 0:
                if lateness > period:
                    self.tick_stats["late_cycles"] += 1
                self.tick_stats["max_lateness_s"] = max(self.tick_stats["max_lateness_s"], lateness)
                if lateness > 20 * period:
                    deadline = time.monotonic()  # overloaded: do not try to catch up a burst of cycles
            else:
                self._sleep_releasing(deadline)

    def _sleep_releasing(self, until: float) -> None:
        """Sleep until ``until``, sending delayed RTDE states when due (a latency finer than a cycle)."""
        while True:
            now = time.monotonic()
            for c in list(self.rtde):
                while c.delayed and c.delayed[0][0] <= now:
                    c.send(c.delayed.popleft()[1])
            if now >= until:
                return
            due = min((c.delayed[0][0] for c in list(self.rtde) if c.delayed), default=until)
            time.sleep(max(min(until, due) - now, 0.0))

    # -- dashboard (line protocol) ---------------------------------------------------------------------------
    def _serve_dashboard(self, sock: socket.socket, peer: tuple) -> None:
        with self.lock:
            if self._refuse_while_down(sock):
                return
            self.others.append(sock)
        f = sock.makefile("rb")
        try:
            sock.sendall(b"Connected: Universal Robots Dashboard Server\n")
            while True:
                raw, n = read_line(f)
                if raw == b"" and n == 0:
                    break
                if raw is None:
                    with self.lock:
                        reply = self.dashboard_server.too_long(n)
                    sock.sendall(reply.encode() + b"\n")
                    continue
                line = raw.decode(errors="replace").strip()
                if not line:
                    continue
                reply = self.dashboard(line)
                sock.sendall(reply.encode() + b"\n")
                if line == "quit":
                    break
        except OSError:
            pass
        finally:
            with self.lock:
                if sock in self.others:
                    self.others.remove(sock)
            try:
                sock.close()
            except OSError:
                pass

    def dashboard(self, line: str) -> str:
        """The reply to one dashboard line (``fakes.ur.dashboard``)."""
        with self.lock:
            return self.dashboard_server.reply(line)

    # -- script port -----------------------------------------------------------------------------------------
    def _serve_script(self, sock: socket.socket, peer: tuple) -> None:
        with self.lock:
            if self._refuse_while_down(sock):
                return
            self.others.append(sock)
        buf = ""
        end = re.compile(r"^end[ \t]*$", re.M)
        try:
            while True:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                buf += chunk.decode(errors="replace")
                while True:
                    m = end.search(buf)
                    if not m:
                        break
                    program, buf = buf[:m.end()], buf[m.end():]
                    with self.lock:
                        self.core.load_script(program)
        except OSError:
            pass
        finally:
            with self.lock:
                if sock in self.others:
                    self.others.remove(sock)
            sock.close()

    # -- test hooks (JSON lines) -----------------------------------------------------------------------------
    def _serve_hooks(self, sock: socket.socket, peer: tuple) -> None:
        f = sock.makefile("rwb")
        try:
            for raw in f:
                try:
                    req = json.loads(raw)
                    if not isinstance(req, dict) or "op" not in req:
                        raise ValueError("a hook request is a JSON object with an 'op' key")
                    if req["op"] == "subscribe":
                        self._stream_truth(f, float(req.get("rate_hz", 100.0)))
                        return
                    reply = {"ok": True, **(self.hook(req) or {})}
                except Exception as exc:  # a bad request is answered, never a crash
                    reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
                f.write(json.dumps(reply).encode() + b"\n")
                f.flush()
        except OSError:
            pass
        finally:
            try:
                sock.close()
            except OSError:
                pass

    def _stream_truth(self, f, rate_hz: float) -> None:
        period = 1.0 / min(max(rate_hz, 1.0), self.rate)
        deadline = time.monotonic()
        while self.running.is_set():
            with self.lock:
                arm = self.core.arm
                msg = {"controller_time": self.core.time, "host_time": time.monotonic(),
                       "B_T_E": arm.true_flange().tolist(), "q": arm.q.tolist()}
            f.write(json.dumps(msg).encode() + b"\n")
            f.flush()
            deadline += period
            time.sleep(max(0.0, deadline - time.monotonic()))

    def hook(self, req: dict) -> dict | None:
        op = req["op"]
        core = self.core
        if op == "state":
            with self.lock:
                gt = core.ground_truth()
            gt["frozen"], gt["latency_s"] = self.frozen, self.latency
            gt["rtde_clients"] = len(self.rtde)
            gt["rebooting"] = self.rebooting
            gt["down_for_s"] = max(0.0, self.down_until - time.monotonic()) if self.down_until is not None else 0.0
            gt["tick"] = dict(self.tick_stats)
            return gt
        if op == "protective_stop":
            with self.lock:
                core.protective_stop(str(req.get("reason", "injected by test hook")))
            return None
        if op == "emergency_stop":
            with self.lock:
                core.emergency_stop()
            return None
        if op == "release_emergency_stop":
            with self.lock:
                core.release_emergency_stop()
            return None
        if op == "freeze":
            self.frozen = bool(req.get("on", True))
            core.note(f"test hook: freeze {'on' if self.frozen else 'off'}")
            return None
        if op == "drop":
            core.note("test hook: dropping every connection")
            self.drop_connections()
            return None
        if op == "latency":
            self.latency = max(0.0, float(req.get("seconds", 0.0)))
            return None
        if op == "reboot":
            power = str(req.get("power", "on"))
            if power not in ("on", "off"):
                raise ValueError(f"reboot: power must be 'on' (auto-initialize: boots to RUNNING) or 'off' "
                                 f"(boots to POWER_OFF), got {power!r}")
            down_s = float(req.get("down_s", 5.0))
            self.reboot(down_s, power_on=power == "on")
            return {"t": time.monotonic(), "up_at": time.monotonic() + down_s}
        if op == "reset":
            # every fault hook off: not frozen, the start-up latency (the world's noise), a reboot under way
            # ends now (ports listen again).  The safety state is the controller's (the daemon unlocks a
            # protective stop through the dashboard); ``safety: true`` also does what an operator does at the
            # pendant: emergency stop released, protective stop unlocked (no 5 s wait), power on, brakes off
            self.frozen = False
            self.latency = self._initial_latency
            with self.lock:
                if self._boot_timer is not None:
                    self._boot_timer.cancel()
            self._boot_done()
            if req.get("safety", False):
                with self.lock:
                    core.release_emergency_stop()
                    if core.safety_mode == SafetyMode.PROTECTIVE_STOP:
                        core.protective_since = 0.0  # long ago: the unlock is allowed
                        core.unlock_protective_stop()
                    core.robot_mode = RobotMode.RUNNING
                    core.note("test hook: reset with safety: stops released, powered on, brakes released")
            return None
        if op == "add_plane":
            plane = plane_from_dict(req["plane"])
            with self.lock:
                core.arm.planes.append(plane)
            return {"planes": len(core.arm.planes)}
        if op == "clear_planes":
            with self.lock:
                core.arm.planes.clear()
            return None
        if op == "noise":
            with self.lock:
                for k, v in req.items():
                    if k != "op":
                        if not hasattr(core.arm.noise, k):
                            raise ValueError(f"unknown noise parameter {k!r}; known: {list(vars(core.arm.noise))}")
                        setattr(core.arm.noise, k, float(v))
                if req.get("force_bias") == 0 and req.get("torque_bias", 0) == 0:
                    core.arm.ft_bias[:] = 0.0
            return None
        if op == "set_q":
            with self.lock:
                q = np.asarray(req["q"], float)
                if q.shape != (6,) or not core.kin.within_limits(q):
                    raise ValueError(f"set_q: need 6 joint values within the limits, got {req['q']!r}")
                core.arm.q, core.arm.qd = q.copy(), np.zeros(6)
                core.arm.motion.finished = True
                core.arm._update_kinematics()
            return None
        if op == "reset_stats":
            with self.lock:
                core.servo_lags.clear()
                core.servo_late = 0
                core.servo_acc_max = np.zeros(6)
                core.servo_acc_ratios.clear()
                self.tick_stats.update({"late_cycles": 0, "max_lateness_s": 0.0})
            return None
        if op == "force_limit":
            core.arm.force_limit = float(req["newtons"])
            return None
        raise ValueError(f"unknown hook op {op!r}")


def build_noise(d: dict | None) -> ArmNoise:
    n = ArmNoise()
    for k, v in (d or {}).items():
        if not hasattr(n, k):
            raise ValueError(f"noise.{k}: unknown parameter; known: {list(vars(n))}")
        setattr(n, k, float(v))
    return n
