"""A DV network stream server in pure Python: what ``dv.io.NetworkReader`` connects to.

On connect each client gets the IOHE header, then EVTS packets (stream id 0) every ``packet_interval_s``
carrying the events whose camera time has come.  Events come from a :class:`EventSource`:

* :class:`RecordingSource` — a pre-computed event array (simulated offline or synthetic) replayed in
  real time, aligned so that camera time ``t0_us`` is sent at the server's start;
* :class:`LiveSimulatorSource` — an :class:`~fakes.davis.simulator.EventSimulator` advanced to "now"
  (its real-time factor limits how fast the camera may move; see ``bench/camera.py``); when it falls
  more than ``max_lag_s`` (8 s by default) behind, it skips camera time to catch
  up (no events for it) and counts it (``ServerStats.source_*``, ``fakes.davis`` log warnings from 1 s
  of lag on): the lag stays bounded and visible.

Test hooks (thread-safe, effective at the next packet): :meth:`DvStreamServer.freeze` (stop sending,
keep the connection), :meth:`drop_connections`, ``send_header=False`` (accept and never send the
header: the reader's constructor hangs), :meth:`flood` (synthetic events at a given rate, e.g. 12 M/s),
:meth:`send_garbage`, :meth:`send_out_of_order`, :meth:`send_out_of_range`, :meth:`blind` (the scene
goes dark: background activity only) and :meth:`reset_hooks` (all of them off); :meth:`hook_status`
reports them.  ``python -m fakes.davis`` serves them on a JSON-lines Unix socket (``fakes.hooks``).
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .simulator import EVENT_DTYPE, EventSimulator
from .wire import StreamInfo, event_packet, header_bytes

__all__ = ["EventSource", "RecordingSource", "LiveSimulatorSource", "SourceLag", "DvStreamServer", "ServerStats",
           "ServerProcess", "synthetic_events"]

MAX_PACKET_EVENTS = 10_000
_log = logging.getLogger("fakes.davis")


class EventSource(Protocol):
    def events_until(self, elapsed_s: float) -> NDArray:
        """Events whose time (relative to the stream start) is before ``elapsed_s``, each once."""

    # optional: ``camera_now_us`` (int), the camera time up to which ``events_until`` has delivered; the
    # server's blind hook dates its background events by it (without it: one packet interval per packet)
    # optional: ``skip_until(elapsed_s)``, called when the stream is unfrozen: a camera back from a hang sends
    # what it sees from then on (without it: what it saw while frozen follows at once)


class RecordingSource:
    """Replays ``events`` so that ``t0_us`` (default: the first timestamp) goes out at elapsed 0."""

    def __init__(self, events: NDArray, t0_us: int | None = None, loop: bool = False) -> None:
        self.events = events
        self.ts = events["timestamp"]
        self.t0_us = int(self.ts[0]) if t0_us is None and len(events) else int(t0_us or 0)
        self._pos = 0
        self.camera_now_us = self.t0_us

    def skip_until(self, elapsed_s: float) -> None:
        """Back from a hang: what was recorded in between is not sent."""
        self.camera_now_us = max(self.camera_now_us, self.t0_us + int(elapsed_s * 1e6))
        self._pos = max(self._pos, int(np.searchsorted(self.ts, self.camera_now_us, side="left")))

    def events_until(self, elapsed_s: float) -> NDArray:
        self.camera_now_us = max(self.camera_now_us, self.t0_us + int(elapsed_s * 1e6))
        end = int(np.searchsorted(self.ts, self.t0_us + int(elapsed_s * 1e6), side="left"))
        out = self.events[self._pos:end]
        self._pos = max(end, self._pos)
        return out

    @property
    def finished(self) -> bool:
        return self._pos >= len(self.events)


@dataclass
class SourceLag:
    """How far a live source is behind the wall clock, and what it skipped to stay within its bound."""

    lag_s: float = 0.0  # simulated time still to do at the last call (target - simulated)
    max_lag_s: float = 0.0
    skipped_s: float = 0.0  # simulated (camera) time skipped in total: no events for it
    skips: int = 0
    last_skip_at_s: float | None = None  # camera time (from the stream start) where the last skip landed


class LiveSimulatorSource:
    """Advances a simulator to the elapsed wall time (``speed`` x real time), at most ``max_lag_s`` behind.

    It simulates in chunks of at least ``min_chunk_s`` (render steps are up to 5 ms long; 1 ms chunks
    would force a full-frame render per packet), at most ``max_chunk_s`` per packet while behind.

    **When the simulator is slower than real time** (``bench/camera.py`` measures its real-time factor)
    the stream falls behind the wall clock; once it is more than ``max_lag_s`` behind, the source
    *skips*: the simulator jumps to the wall clock (:meth:`EventSimulator.skip_to`) and the pixels
    restart settled on the image there.  A client sees a gap in the event timestamps (camera time)
    as long as the time skipped, no events from inside it, then events that are again at most
    ``max_lag_s`` late; timestamps and poses stay consistent (camera time t is always the pose of t).
    The lag is thus bounded by ``max_lag_s`` plus one chunk.  ``lag`` (a :class:`SourceLag`, copied into
    :class:`ServerStats` by the server) counts it; the ``fakes.davis`` logger warns when the lag first
    exceeds ``warn_lag_s`` and at every skip, each kind at most every ``log_every_s`` of wall time.

    The default bound, 8 s, keeps the skip (a forward jump of about the bound) below the camera
    driver's ``max_forward_jump_s`` (10 s: a longer jump loses its first event to the driver's order
    check) and the lag well inside the 40 s flange-pose history ``python -m fakes.davis`` renders from,
    and it keeps every event of a run whose lag stays below it (an offline-localized scan needs all of
    them, late or not); a setup that servos on fresh events sets a short bound (``--max-lag-s 0.5``).
    ``max_lag_s=None``: never skip (unbounded, as before issue 16).
    """

    def __init__(self, sim: EventSimulator, speed: float = 1.0, min_chunk_s: float = 0.005,
                 max_chunk_s: float = 0.02, clock_drift_ppm: float = 0.0, max_lag_s: float | None = 8.0,
                 warn_lag_s: float = 1.0, log_every_s: float = 5.0) -> None:
        if max_lag_s is not None and not max_lag_s > 0:
            raise ValueError(f"LiveSimulatorSource max_lag_s must be > 0 s or None, got {max_lag_s}")
        self.sim = sim
        self.clock_drift_ppm = float(clock_drift_ppm)  # the camera clock runs this much fast (world noise)
        self.speed = speed
        self.min_chunk_s = min_chunk_s
        self.max_chunk_s = max_chunk_s
        self.max_lag_s = max_lag_s
        self.warn_lag_s = warn_lag_s
        self.log_every_s = log_every_s
        self._warned_lag_at: float | None = None
        self.lag = SourceLag()
        self._logged_at: float | None = None
        self._skipped_since_log = 0.0
        self._pending = sim.advance(1e-4)  # loads the compiled kernels before the first client

    @property
    def camera_now_us(self) -> int:
        """The camera time (µs, camera clock incl. its drift) the simulator has reached."""
        ep = self.sim.camera_epoch_us
        return ep + int(round(self.sim.t * 1e6 * (1.0 + 1e-6 * self.clock_drift_ppm)))

    def skip_until(self, elapsed_s: float) -> None:
        """The camera comes back from a hang (the server's freeze hook): it sends what it sees from now on,
        not what it saw while hung — the simulator jumps to ``elapsed_s`` (no events for the time between)."""
        target = elapsed_s * self.speed
        if target > self.sim.t:
            self._skip(target, why="the stream was frozen")

    def _skip(self, target: float, why: str | None = None) -> None:
        t_from = self.sim.t
        skipped = self.sim.skip_to(target)
        lag = self.lag
        lag.skipped_s += skipped
        lag.skips += 1
        lag.last_skip_at_s = target
        if why is not None:
            _log.warning("fakes.davis: %s: skipped camera time %.3f-%.3f s (no events for it)", why, t_from, target)
            return
        self._skipped_since_log += skipped
        now = time.monotonic()
        if self._logged_at is None or now - self._logged_at >= self.log_every_s:
            _log.warning("fakes.davis: the event simulator is %.2f s behind real time (bound %.2f s): skipped "
                         "camera time %.3f-%.3f s (no events for it); %.2f s skipped since the last report, "
                         "%.2f s in %d skips in total", target - t_from, self.max_lag_s, t_from, target,
                         self._skipped_since_log, lag.skipped_s, lag.skips)
            self._logged_at = now
            self._skipped_since_log = 0.0

    def events_until(self, elapsed_s: float) -> NDArray:
        target = elapsed_s * self.speed
        lag = target - self.sim.t
        self.lag.lag_s = max(lag, 0.0)
        self.lag.max_lag_s = max(self.lag.max_lag_s, lag)
        if lag > self.warn_lag_s:
            now = time.monotonic()
            if self._warned_lag_at is None or now - self._warned_lag_at >= self.log_every_s:
                bound = "never skips" if self.max_lag_s is None else f"skips beyond {self.max_lag_s:g} s"
                _log.warning("fakes.davis: the event simulator is %.2f s behind real time (events arrive late, "
                             "camera timestamps and poses stay consistent; it %s)", lag, bound)
                self._warned_lag_at = now
        if self.max_lag_s is not None and lag > self.max_lag_s:
            self._skip(target)
            self.lag.lag_s = 0.0
        if target - self.sim.t < self.min_chunk_s:
            return np.zeros(0, dtype=EVENT_DTYPE)
        ev = self.sim.advance(min(target, self.sim.t + self.max_chunk_s))  # behind: keep packets flowing
        if self._pending is not None:
            ev, self._pending = np.concatenate([self._pending, ev]), None
        if self.clock_drift_ppm and len(ev):
            ep = self.sim.camera_epoch_us
            ev = ev.copy()
            ev["timestamp"] = ep + np.rint((ev["timestamp"] - ep) * (1.0 + 1e-6 * self.clock_drift_ppm)).astype(np.int64)
        return ev


def synthetic_events(rate_hz: float, duration_s: float, t0_us: int = 0, resolution: tuple[int, int] = (346, 260),
                     seed: int = 0) -> NDArray:
    """Uniform random events at ``rate_hz`` (sorted timestamps), for throughput tests and floods."""
    rng = np.random.default_rng(seed)
    n = int(rate_hz * duration_s)
    ev = np.zeros(n, dtype=EVENT_DTYPE)
    ev["timestamp"] = t0_us + np.sort(rng.integers(0, max(int(duration_s * 1e6), 1), n))
    ev["x"] = rng.integers(0, resolution[0], n)
    ev["y"] = rng.integers(0, resolution[1], n)
    ev["polarity"] = rng.integers(0, 2, n)
    return ev


@dataclass
class ServerStats:
    clients_accepted: int = 0
    events_sent: int = 0
    packets_sent: int = 0
    bytes_sent: int = 0
    send_errors: int = 0
    max_lag_s: float = 0.0  # how far the sender fell behind its packet schedule
    # a live simulator source (LiveSimulatorSource.lag): how far camera time is behind the wall clock,
    # and the camera time it skipped to stay within its bound (no events for it)
    source_lag_s: float = 0.0
    source_max_lag_s: float = 0.0
    source_skipped_s: float = 0.0
    source_skips: int = 0
    flood_events: int = 0
    # hooks: clients closed by drop_connections, bytes of garbage queued, injected packets sent, background
    # events sent while blind and the source's events withheld meanwhile
    clients_dropped: int = 0
    garbage_bytes: int = 0
    injected_packets: int = 0
    blind_events: int = 0
    blind_suppressed_events: int = 0
    error: str | None = None  # the sender thread died of this
    last_accept_monotonic: float | None = None
    per_client_events: list[int] = field(default_factory=list)


class _Client:
    def __init__(self, sock: socket.socket, header: bytes | None) -> None:
        self.sock = sock
        self.alive = True
        self.events = 0
        if header is not None:
            sock.sendall(header)


class DvStreamServer:
    """TCP server of one DV event stream; ``start()`` / ``stop()`` (or a ``with`` block)."""

    def __init__(self, source: EventSource | None = None, host: str = "127.0.0.1", port: int = 0,
                 camera_name: str = "DAVIS346_00000499", resolution: tuple[int, int] = (346, 260),
                 packet_interval_s: float = 0.001, send_header: bool = True, wait_for_client: bool = True) -> None:
        self.source = source
        self.resolution = resolution
        self.camera_name = camera_name
        self.packet_interval_s = packet_interval_s
        self.send_header = send_header
        self.wait_for_client = wait_for_client
        self.header = header_bytes([StreamInfo(0, "events", "EVTS", resolution, camera_name)])
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listen.bind((host, port))
        self._listen.listen(8)
        self.host, self.port = self._listen.getsockname()[:2]
        self.stats = ServerStats()
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._frozen = threading.Event()
        self._inject: list[bytes] = []
        self._flood: tuple[float, int, float, int] | None = None  # rate, total, start (monotonic), seed
        self._blind: tuple[float, int] | None = None  # background rate (events/s), seed
        self._blind_t_us: int | None = None  # camera time the background events have reached
        self._threads: list[threading.Thread] = []
        self.start_monotonic: float | None = None  # host time of elapsed 0 (first client, or start)
        self.send_log: deque[tuple[int, float]] = deque(maxlen=200_000)  # (newest timestamp, sent at)
        self.first_client = threading.Event()

    # ---- lifecycle
    def start(self) -> "DvStreamServer":
        for target in (self._accept_loop, self._send_loop):
            th = threading.Thread(target=target, daemon=True, name=f"davis-server-{target.__name__}")
            th.start()
            self._threads.append(th)
        return self

    def stop(self) -> None:
        self._stop.set()
        try:
            self._listen.close()
        except OSError:
            pass
        self.drop_connections()
        for th in self._threads:
            th.join(timeout=2.0)

    def __enter__(self) -> "DvStreamServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---- hooks
    def freeze(self, frozen: bool = True) -> None:
        """Stop (or resume) sending while keeping every connection open (a hung camera)."""
        if frozen:
            self._frozen.set()
        else:
            self._frozen.clear()

    def drop_connections(self) -> None:
        with self._lock:
            clients, self._clients = self._clients, []
            self.stats.clients_dropped += len(clients)
        for c in clients:
            self._close(c)

    def blind(self, on: bool = True, rate_hz: float = 50_000.0, seed: int = 11) -> None:
        """The scene goes dark (a lens cover, the light off): the source's events are withheld and replaced by
        the sensor's background activity alone — Poisson in time at ``rate_hz``, uniform over the pixels,
        random polarity, dated by the source's camera clock — so the stream stays alive (no liveness fault)
        but no edge of the plate or its holes is in it.  The default 50 k events/s is ≈ 0.56 Hz per pixel of
        the 346 × 260 array, inside a real DAVIS346's dark background activity (0.1-5 Hz per pixel; the
        simulator's shot-noise model caps at 5 Hz, 450 k events/s).  The source keeps running (its camera
        time advances), so switching off resumes the scene's events where the camera is then."""
        if on:
            if not rate_hz >= 0:
                raise ValueError(f"blind: rate_hz must be >= 0, got {rate_hz!r}")
            self._blind_t_us = None
            self._blind = (float(rate_hz), int(seed))
        else:
            self._blind = None

    def reset_hooks(self) -> None:
        """Every hook off: not frozen, not blind, no flood, nothing injected still queued."""
        self._frozen.clear()
        self._blind = None
        self._flood = None
        self._inject.clear()

    def hook_status(self) -> dict:
        """The hooks' state and the server's counters (:class:`ServerStats`), for the hook channel."""
        from dataclasses import asdict

        st = asdict(self.stats)
        st.pop("per_client_events", None)
        return {"frozen": self._frozen.is_set(), "blind": self._blind is not None,
                "blind_rate_hz": self._blind[0] if self._blind else None, "flooding": self._flood is not None,
                "queued_injects": len(self._inject), "clients": self.client_count,
                "start_monotonic": self.start_monotonic, "last_timestamp_us": self._last_ts, **st}

    def flood(self, rate_hz: float = 12e6, duration_s: float = 1.0, seed: int = 7) -> None:
        """Send ``rate_hz * duration_s`` synthetic events at ``rate_hz`` (on top of the source).

        If the receiver cannot take them that fast, TCP backpressure slows the server and it catches up:
        the number of flood events is fixed, the achieved rate is the receiver's limit.
        """
        self._flood = (rate_hz, int(rate_hz * duration_s), time.monotonic(), seed)

    def send_garbage(self, n_bytes: int = 4096, seed: int = 3) -> None:
        """``n_bytes`` random bytes on the wire (between two packets): the reader loses the framing."""
        if not 0 < int(n_bytes) <= 1 << 24:
            raise ValueError(f"send_garbage: n_bytes must be 1..16777216, got {n_bytes!r}")
        self.stats.garbage_bytes += int(n_bytes)
        self._inject.append(np.random.default_rng(seed).integers(0, 256, n_bytes, dtype=np.uint8).tobytes())

    def send_out_of_order(self, n: int = 100, t_us: int | None = None) -> None:
        """A packet whose timestamps go backwards (from ``t_us``, default: 1 s before the stream start)."""
        ev = np.zeros(n, dtype=EVENT_DTYPE)
        base = t_us if t_us is not None else self._last_ts - 1_000_000
        ev["timestamp"] = base - np.arange(n)
        ev["x"] = np.arange(n) % self.resolution[0]
        ev["y"] = 1
        self._inject.append(event_packet(ev))

    def send_out_of_range(self, n: int = 100) -> None:
        """A packet of events at x = width .. (outside the sensor), timestamps after the last sent."""
        ev = np.zeros(n, dtype=EVENT_DTYPE)
        ev["timestamp"] = self._last_ts
        ev["x"] = self.resolution[0] + np.arange(n) % 50
        ev["y"] = self.resolution[1] + 3
        self._inject.append(event_packet(ev))

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    # ---- internals
    _last_ts = 0

    def _close(self, c: _Client) -> None:
        c.alive = False
        try:
            c.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        c.sock.close()

    def _accept_loop(self) -> None:
        self._listen.settimeout(0.1)
        while not self._stop.is_set():
            try:
                sock, _ = self._listen.accept()
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                c = _Client(sock, self.header if self.send_header else None)
            except OSError:
                sock.close()
                continue
            with self._lock:
                self._clients.append(c)
                self.stats.clients_accepted += 1
                self.stats.last_accept_monotonic = time.monotonic()
            self.first_client.set()

    def _broadcast(self, data: bytes, n_events: int, injected: bool = False) -> None:
        with self._lock:
            clients = list(self._clients)
        for c in clients:
            try:
                c.sock.sendall(data)
                c.events += n_events
            except OSError:
                self.stats.send_errors += 1
                with self._lock:
                    if c in self._clients:
                        self._clients.remove(c)
                self._close(c)
        if clients and injected:
            self.stats.injected_packets += 1
        if clients:
            self.stats.packets_sent += 1
            self.stats.events_sent += n_events
            self.stats.bytes_sent += len(data)
            if n_events:
                self.send_log.append((self._last_ts, time.monotonic()))

    def _background(self, withheld: NDArray, cam_before: int | None, k: int) -> NDArray:
        """Blind: the source's events (``withheld``) replaced by background activity over the same camera time
        (from ``cam_before``, the source's camera time before this tick; at most 0.1 s of it per tick, so a
        skip of the live source adds no background for the skipped time either)."""
        blind = self._blind
        if blind is None:
            return withheld
        rate, seed = blind
        self.stats.blind_suppressed_events += len(withheld)
        cam_now = getattr(self.source, "camera_now_us", None)
        if self._blind_t_us is not None:
            lo = self._blind_t_us
        else:
            lo = int(cam_before) if cam_before is not None else self._last_ts
        lo = max(lo, self._last_ts)
        if cam_now is None:  # a source without a camera clock: one packet interval per tick
            cam_now = lo + int(self.packet_interval_s * 1e6)
        hi = max(int(cam_now), lo)
        lo = max(lo, hi - 100_000)
        self._blind_t_us = hi
        rng = np.random.default_rng([seed, k])
        n = int(rng.poisson(rate * (hi - lo) / 1e6)) if hi > lo else 0
        ev = np.zeros(n, dtype=EVENT_DTYPE)
        if n:
            ev["timestamp"] = np.sort(rng.integers(lo, hi, n, endpoint=True))
            ev["x"] = rng.integers(0, self.resolution[0], n)
            ev["y"] = rng.integers(0, self.resolution[1], n)
            ev["polarity"] = rng.integers(0, 2, n)
            self.stats.blind_events += n
        return ev

    def _send_loop(self) -> None:
        try:
            self._send_loop_inner()
        except Exception as exc:  # a dead sender must be visible, not a silent stall
            import traceback

            self.stats.error = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()

    def _send_loop_inner(self) -> None:
        if self.wait_for_client:
            while not self._stop.is_set() and not self.first_client.wait(0.05):
                pass
        start = time.monotonic()
        self.start_monotonic = start
        k = 0
        was_frozen = False
        while not self._stop.is_set():
            k += 1
            due = start + k * self.packet_interval_s
            now = time.monotonic()
            if due > now:
                time.sleep(due - now)
            now = time.monotonic()
            self.stats.max_lag_s = max(self.stats.max_lag_s, now - due)
            if self._frozen.is_set():
                was_frozen = True
                continue
            if was_frozen:  # a camera back from a hang sends what it sees now, not a backlog of the hang
                was_frozen = False
                skip = getattr(self.source, "skip_until", None)
                if skip is not None:
                    skip(now - start)
            while self._inject:
                self._broadcast(self._inject.pop(0), 0, injected=True)
            parts = []
            if self.source is not None:
                cam_before = getattr(self.source, "camera_now_us", None)
                parts.append(self.source.events_until(now - start))
                if self._blind is not None:
                    parts[0] = self._background(parts[0], cam_before, k)
                lag = getattr(self.source, "lag", None)
                if lag is not None:
                    st = self.stats
                    st.source_lag_s, st.source_max_lag_s = lag.lag_s, lag.max_lag_s
                    st.source_skipped_s, st.source_skips = lag.skipped_s, lag.skips
            if self._flood is not None:
                rate, total, t_start, seed = self._flood
                due = min(total, int(rate * (now - t_start))) - self.stats.flood_events
                due = min(due, 200_000)  # per tick; the rest follows (backpressure slows us down)
                if due > 0:
                    rng = np.random.default_rng([seed, k])
                    lo = self._last_ts
                    hi = max(lo + int(self.packet_interval_s * 1e6),
                             int(parts[0]["timestamp"][-1]) if parts and len(parts[0]) else lo)
                    fl = np.zeros(due, dtype=EVENT_DTYPE)
                    fl["timestamp"] = rng.integers(lo, hi + 1, due)
                    fl["x"] = rng.integers(0, self.resolution[0], due)
                    fl["y"] = rng.integers(0, self.resolution[1], due)
                    fl["polarity"] = rng.integers(0, 2, due)
                    parts.append(fl)
                    self.stats.flood_events += due
                if self.stats.flood_events >= total:
                    self._flood = None
            if len(parts) == 1:
                ev = parts[0]
            elif parts:
                ev = np.concatenate(parts)
                ev = ev[np.argsort(ev["timestamp"], kind="stable")]
            else:
                ev = np.zeros(0, EVENT_DTYPE)
            if len(ev) == 0:
                continue
            self._last_ts = int(ev["timestamp"][-1])
            data = b"".join(event_packet(ev[i:i + MAX_PACKET_EVENTS]) for i in range(0, len(ev), MAX_PACKET_EVENTS))
            self._broadcast(data, len(ev))
        with self._lock:
            self.stats.per_client_events = [c.events for c in self._clients]


# ------------------------------------------------------------------------------------ in a process


def _server_main(conn, source_spec, server_kw) -> None:  # pragma: no cover - runs in a child
    source = _make_source(source_spec)
    srv = DvStreamServer(source, **server_kw).start()
    conn.send(("port", srv.port))
    try:
        while True:
            name, args = conn.recv()
            if name == "stop":
                break
            if name == "stats":
                from dataclasses import asdict

                conn.send(asdict(srv.stats))
            elif name == "start_monotonic":
                conn.send(srv.start_monotonic)
            elif name == "client_count":
                conn.send(srv.client_count)
            elif name == "send_log":
                conn.send(np.array(srv.send_log, dtype=float).reshape(-1, 2))
            else:
                conn.send(getattr(srv, name)(*args))
    except (EOFError, OSError):
        pass
    finally:
        srv.stop()
    try:
        conn.send(None)
    except (OSError, ValueError):
        pass


def _make_source(spec):
    if spec is None:
        return None
    kind = spec[0]
    if kind == "synthetic":
        _, rate, duration, t0_us, seed = spec
        return RecordingSource(synthetic_events(rate, duration, t0_us, seed=seed))
    if kind == "events":
        _, events, t0_us = spec
        return RecordingSource(events, t0_us=t0_us)
    if kind == "simulator":  # ("simulator", scene, camera, trajectory, seed[, speed]); trajectory picklable
        _, scene, camera, trajectory, seed, *rest = spec
        return LiveSimulatorSource(EventSimulator(scene, camera, trajectory, seed=seed), *rest)
    raise ValueError(f"unknown event source spec {kind!r}")


class ServerProcess:
    """A :class:`DvStreamServer` in its own process (as a real camera is: no GIL shared with the daemon).

    ``source``: ``None``, ``("synthetic", rate_hz, duration_s, t0_us, seed)``, ``("events", array, t0_us)``
    or ``("simulator", scene, camera, trajectory, seed[, speed])`` (live simulation; the trajectory must
    be picklable, e.g. a module-level function or a dataclass with ``__call__``).  The hooks are
    forwarded to the child.
    """

    def __init__(self, source=None, start_timeout_s: float = 30.0, **server_kw) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_server_main, args=(child, source, server_kw), daemon=True,
                                 name="fake-davis-server")
        self._proc.start()
        child.close()
        if not self._conn.poll(start_timeout_s):
            self._proc.kill()
            raise TimeoutError(f"fake DAVIS server process did not start within {start_timeout_s} s")
        _, self.port = self._conn.recv()
        self.host = "127.0.0.1"

    def _call(self, name: str, *args):
        self._conn.send((name, args))
        if not self._conn.poll(10.0):
            raise TimeoutError(f"fake DAVIS server did not answer {name!r}")
        return self._conn.recv()

    def freeze(self, frozen: bool = True) -> None:
        self._call("freeze", frozen)

    def drop_connections(self) -> None:
        self._call("drop_connections")

    def flood(self, rate_hz: float = 12e6, duration_s: float = 1.0, seed: int = 7) -> None:
        self._call("flood", rate_hz, duration_s, seed)

    def send_garbage(self, n_bytes: int = 4096, seed: int = 3) -> None:
        self._call("send_garbage", n_bytes, seed)

    def send_out_of_order(self, n: int = 100) -> None:
        self._call("send_out_of_order", n)

    def blind(self, on: bool = True, rate_hz: float = 50_000.0, seed: int = 11) -> None:
        self._call("blind", on, rate_hz, seed)

    def reset_hooks(self) -> None:
        self._call("reset_hooks")

    def hook_status(self) -> dict:
        return self._call("hook_status")

    def send_out_of_range(self, n: int = 100) -> None:
        self._call("send_out_of_range", n)

    @property
    def stats(self) -> ServerStats:
        return ServerStats(**self._call("stats"))

    @property
    def start_monotonic(self) -> float | None:
        return self._call("start_monotonic")

    @property
    def client_count(self) -> int:
        return self._call("client_count")

    def send_log(self) -> NDArray[np.float64]:
        """(n, 2): newest event timestamp of each packet sent, and the host time it was sent."""
        return self._call("send_log")

    def stop(self) -> None:
        if self._proc is None:
            return
        try:
            self._conn.send(("stop", ()))
            self._conn.poll(5.0)
        except (OSError, ValueError):
            pass
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)
        self._proc = None

    def __enter__(self) -> "ServerProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
