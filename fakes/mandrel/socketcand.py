"""A small socketcand server on loopback: TCP clients in rawmode bridged to a python-can virtual channel.

Protocol (as python-can's ``socketcand`` interface speaks it, see ../shared/docs/platform-notes.md): the
server greets ``< hi >``; the client sends ``< open CHANNEL >`` and ``< rawmode >``, each answered ``< ok >``;
frames come in as ``< send 601 8 23 17 10 0 64 0 0 0 >`` and go out as ``< frame 581 SEC.USEC HEX >``.
Every frame from one client reaches the virtual channel (the fake node) and every other client, as on a
real bus.  Hooks: ``drop`` (frames vanish in both directions, TCP stays up), ``kill`` (connections closed,
new ones accepted and closed at once) and ``restore`` (after ``kill``: new connections served again).
"""

from __future__ import annotations

import re
import select
import socket
import threading
import time

import can

__all__ = ["SocketcandServer"]

_SEND = re.compile(r"<\s*send\s+([0-9A-Fa-f]+)\s+([0-9A-Fa-f]+)((?:\s+[0-9A-Fa-f]{1,2})*)\s*>")


class SocketcandServer:
    def __init__(self, host: str, port: int, virtual_channel: str, can_channel: str = "can0"):
        self.can_channel = can_channel
        self._bus = can.Bus(interface="virtual", channel=virtual_channel, receive_own_messages=False)
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind((host, port))
        self._srv.listen(4)
        self.address = self._srv.getsockname()
        self._clients: list[socket.socket] = []
        self._raw: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._running = True
        self.drop = False
        self.killed = False
        self.counters = {"rx_frames": 0, "tx_frames": 0, "bad_commands": 0, "dropped": 0, "clients": 0}
        self._threads = [threading.Thread(target=self._accept, name="socketcand-accept", daemon=True),
                         threading.Thread(target=self._from_bus, name="socketcand-bus", daemon=True)]

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def close(self) -> None:
        self._running = False
        self.kill()
        try:
            self._srv.close()
        except OSError:
            pass
        for t in self._threads:
            t.join(timeout=1)
        self._bus.shutdown()

    def kill(self) -> None:
        """Close every connection and refuse new ones (the cable is cut / the server died)."""
        self.killed = True
        with self._lock:
            for c in self._clients:
                try:
                    c.shutdown(socket.SHUT_RDWR)
                    c.close()
                except OSError:
                    pass
            self._clients.clear()
            self._raw.clear()

    def restore(self) -> None:
        """After :meth:`kill`: serve new connections again."""
        self.killed = False

    # ---- threads ----------------------------------------------------------------------------------
    def _accept(self) -> None:
        while self._running:
            try:
                r, _, _ = select.select([self._srv], [], [], 0.1)
            except (OSError, ValueError):
                return
            if not r:
                continue
            try:
                conn, _ = self._srv.accept()
            except OSError:
                return
            if self.killed:
                conn.close()
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._clients.append(conn)
                self.counters["clients"] += 1
            threading.Thread(target=self._serve, args=(conn,), name="socketcand-client", daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            conn.sendall(b"< hi >")
            buf = ""
            while self._running:
                data = conn.recv(4096)
                if not data:
                    break
                buf += data.decode("ascii", "replace")
                while True:
                    start = buf.find("<")
                    end = buf.find(">", start + 1)
                    if start < 0 or end < 0:
                        if start < 0:
                            buf = ""
                        break
                    self._command(conn, buf[start:end + 1])
                    buf = buf[end + 1:]
        except OSError:
            pass
        finally:
            with self._lock:
                if conn in self._clients:
                    self._clients.remove(conn)
                self._raw.discard(conn)
            try:
                conn.close()
            except OSError:
                pass

    def _command(self, conn: socket.socket, cmd: str) -> None:
        words = cmd.strip("<> ").split()
        if not words:
            return
        if words[0] == "open":
            if len(words) == 2 and words[1] == self.can_channel:
                conn.sendall(b"< ok >")
            else:
                conn.sendall(f"< error could not open bus {' '.join(words[1:])} >".encode())
            return
        if words[0] == "rawmode":
            with self._lock:
                self._raw.add(conn)
            conn.sendall(b"< ok >")
            return
        if words[0] == "send":
            m = _SEND.fullmatch(cmd.strip())
            if m is None:
                self.counters["bad_commands"] += 1
                return
            can_id = int(m.group(1), 16)
            data = bytes(int(b, 16) for b in m.group(3).split())
            if int(m.group(2), 16) != len(data) or len(data) > 8:
                self.counters["bad_commands"] += 1
                return
            self.counters["rx_frames"] += 1
            if self.drop:
                self.counters["dropped"] += 1
                return
            msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=len(m.group(1)) > 3,
                              timestamp=time.time())
            self._bus.send(msg)
            self._to_clients(msg, exclude=conn)
            return
        self.counters["bad_commands"] += 1

    def _from_bus(self) -> None:
        while self._running:
            try:
                msg = self._bus.recv(0.1)
            except can.CanError:
                return
            if msg is None:
                continue
            if self.drop:
                self.counters["dropped"] += 1
                continue
            self._to_clients(msg)

    def _to_clients(self, msg: can.Message, exclude: socket.socket | None = None) -> None:
        ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
        ts = msg.timestamp or time.time()
        line = f"< frame {ident} {ts:.6f} {bytes(msg.data).hex().upper()} >".encode()
        with self._lock:
            targets = [c for c in self._raw if c is not exclude]
        for c in targets:
            try:
                c.sendall(line)
                self.counters["tx_frames"] += 1
            except OSError:
                pass
