"""The event camera: the interface the daemon uses, and its dv-processing implementation.

``DvEventCamera`` opens a USB DAVIS (``dv.io.camera.open``), a DV network stream
(``dv.io.NetworkReader``) or an AEDAT4 recording (``dv.io.MonoCameraRecording``) **in a worker
process**: the reader's constructor can block forever holding the GIL (a server that accepts and never
sends its header), and nothing in dv has a timeout.  The worker drains the reader continuously (so dv
never drops data silently), keeps what the daemon has not taken yet in a bounded buffer (overflow is
dropped, counted and logged), optionally runs dv's background-activity filter and records what it
received to AEDAT4; it ships raw event rows to the daemon through a pipe.

In the daemon a reader thread turns each batch into an :data:`EVENT_BATCH_DTYPE` array: events outside
the resolution or with timestamps going backwards are dropped (counted, logged), timestamps are mapped
to host time (:class:`~cellctl.perception.pose_history.ClockOffsetEstimator`), and raw pixels are
undistorted through a ray lookup table (float coordinates, ideal pinhole pixels of K).  A watchdog
faults the camera when no event arrived for ``liveness_timeout_s`` (a live DAVIS always sends noise).
The asyncio loop never waits on dv.
"""

from __future__ import annotations

import asyncio
import json
import multiprocessing as mp
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import AsyncIterator, Protocol, runtime_checkable

import numpy as np
import structlog
from numpy.typing import NDArray

from cellctl.foundation.calibration import CameraModel
from cellctl.perception.pose_history import ClockOffsetEstimator

from .base import DeviceError, DeviceFault, DeviceHealth, DeviceTimeout

__all__ = ["EVENT_BATCH_DTYPE", "EventBatch", "EventCamera", "DvEventCamera", "CameraFault", "CameraNotFound",
           "CameraTimeout", "undistortion_lut"]

log = structlog.get_logger("cellctl.camera")

# dv's numpy rows (16 bytes) as they travel from the worker
DV_EVENT_DTYPE = np.dtype({"names": ["timestamp", "x", "y", "polarity"], "formats": ["<i8", "<i2", "<i2", "i1"],
                           "offsets": [0, 8, 10, 12], "itemsize": 16})
EVENT_BATCH_DTYPE = np.dtype([("timestamp", "<i8"), ("t_host", "<f8"), ("u", "<f4"), ("v", "<f4"),
                              ("x", "<i2"), ("y", "<i2"), ("polarity", "i1")])


class CameraFault(DeviceFault):
    """The camera link died, froze (watchdog) or its worker exited."""


class CameraNotFound(DeviceError):
    """No USB camera with the serial asked for (the message lists those found)."""


class CameraTimeout(DeviceTimeout):
    """The stream did not start within the connect timeout (e.g. no header from the server)."""


@dataclass(frozen=True)
class EventBatch:
    """Events of one packet: camera timestamp (µs), host time (s), undistorted u, v (px), raw x, y, polarity."""

    events: NDArray  # EVENT_BATCH_DTYPE
    received_host: float  # time.monotonic() when the worker drained it

    def __len__(self) -> int:
        return len(self.events)


@runtime_checkable
class EventCamera(Protocol):
    """An event camera as the daemon uses it; every method is awaitable and never blocks the loop."""

    health: DeviceHealth
    model: CameraModel

    async def open(self) -> None: ...

    async def close(self) -> None: ...

    async def next_batch(self, timeout: float | None = None) -> EventBatch | None:
        """The next batch; None at the end of a recording or after ``timeout``; raises CameraFault."""
        ...

    def batches(self) -> AsyncIterator[EventBatch]: ...

    @property
    def event_rate_hz(self) -> float: ...


def undistortion_lut(model: CameraModel, iterations: int = 25) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Ideal (undistorted) pixel coordinates of every raw pixel centre: (H, W) arrays u, v.

    The distortion models are inverted by fixed-point iteration on normalised coordinates (the
    standard method); without distortion the table is the identity.
    """
    w, h = model.resolution
    xs, ys = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    if not model.has_distortion:
        return xs.astype(np.float32), ys.astype(np.float32)
    xd = (xs - model.cx) / model.fx
    yd = (ys - model.cy) / model.fy
    d = np.asarray(model.distortion, dtype=float)
    if model.distortion_model == "equidistant":
        k = np.zeros(4)
        k[:min(4, d.size)] = d[:4]
        rd = np.hypot(xd, yd)
        th = rd.copy()
        for _ in range(iterations):  # Newton on theta_d = th (1 + k1 th^2 + ...)
            t2 = th * th
            f = th * (1 + k[0] * t2 + k[1] * t2**2 + k[2] * t2**3 + k[3] * t2**4) - rd
            df = 1 + 3 * k[0] * t2 + 5 * k[1] * t2**2 + 7 * k[2] * t2**3 + 9 * k[3] * t2**4
            th = th - f / df
        scale = np.where(rd > 1e-12, np.tan(th) / np.maximum(rd, 1e-12), 1.0)
        x, y = xd * scale, yd * scale
    else:
        k1, k2, p1, p2, k3 = (list(d) + [0.0] * 5)[:5]
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            r2 = x * x + y * y
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2**3
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x = (xd - dx) / radial
            y = (yd - dy) / radial
    return ((x * model.fx + model.cx).astype(np.float32), (y * model.fy + model.cy).astype(np.float32))


# --------------------------------------------------------------------------------------------- worker

_MSG_EVENTS, _MSG_STATUS, _MSG_ERROR, _MSG_END, _MSG_ALIVE = b"E", b"S", b"X", b"F", b"A"
_HEADER = struct.Struct("<d7qdd")  # received, 7 counters, clock offset (s), drift (ppm)
_MAX_MESSAGE_EVENTS = 50_000
_HEARTBEAT_S = 0.1  # the worker reports "the camera delivered data at t" at least this often


@dataclass
class _Counters:
    events: int = 0
    batches: int = 0
    dropped_out_of_range: int = 0
    dropped_non_monotonic: int = 0
    dropped_worker_overflow: int = 0
    dropped_queue_overflow: int = 0
    messages: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)

    def as_tuple(self) -> tuple[int, ...]:
        return tuple(self.__dict__.values())


class BatchProcessor:
    """Validation, host-time mapping and undistortion of raw dv rows (runs in the camera worker).

    Events outside the resolution, with timestamps going backwards relative to everything accepted,
    or jumping more than ``max_forward_jump_us`` ahead are dropped and counted.
    """

    def __init__(self, resolution: tuple[int, int], lut_u: NDArray[np.float32], lut_v: NDArray[np.float32],
                 latency_s: float, max_forward_jump_us: int) -> None:
        self.width, self.height = resolution
        self.lut_u, self.lut_v = lut_u, lut_v
        self.clock = ClockOffsetEstimator(latency_s=latency_s)
        self.max_forward_jump_us = max_forward_jump_us
        self.counters = _Counters()
        self._last_ts: int | None = None

    def process(self, raw: NDArray, recv: float) -> NDArray | None:
        c = self.counters
        x = raw["x"]
        y = raw["y"]
        ts = raw["timestamp"]
        ok = (x >= 0) & (x < self.width) & (y >= 0) & (y < self.height)
        c.dropped_out_of_range += int(ok.size - np.count_nonzero(ok))
        prev = self._last_ts if self._last_ts is not None else int(ts[0]) if ts.size else 0
        cand = np.where(ok, ts, np.iinfo(np.int64).min)
        run_max = np.maximum.accumulate(np.concatenate([[prev], cand]))[:-1]
        mono = ok & (ts >= run_max) & (ts - run_max <= self.max_forward_jump_us)
        c.dropped_non_monotonic += int(np.count_nonzero(ok) - np.count_nonzero(mono))
        good = raw if mono.all() else raw[mono]
        if len(good) == 0:
            return None
        self._last_ts = int(good["timestamp"][-1])
        self.clock.add(self._last_ts, recv)
        out = np.empty(len(good), dtype=EVENT_BATCH_DTYPE)
        out["timestamp"] = good["timestamp"]
        out["t_host"] = self.clock.host_time(good["timestamp"])
        gx = good["x"]
        gy = good["y"]
        out["x"] = gx
        out["y"] = gy
        out["u"] = self.lut_u[gy, gx]
        out["v"] = self.lut_v[gy, gx]
        out["polarity"] = good["polarity"]
        c.events += len(out)
        c.batches += 1
        return out

    def header(self, recv: float) -> bytes:
        fit = self.clock._fit
        offset = float(self.clock.offset_at(0.0)) if self.clock.ready else 0.0
        return _HEADER.pack(recv, *self.counters.as_tuple(), offset, self.clock.drift_ppm if fit else 0.0)



def _worker_main(link: "_Link", conn, stop, options: "_WorkerOptions") -> None:  # pragma: no cover - runs in a child
    """Open the dv source, then drain it until ``stop`` is set; ship batches through ``conn``."""

    send_lock = threading.Lock()  # the drain loop (heartbeats) and the sender thread share the pipe

    def send(kind: bytes, payload: bytes = b"") -> None:
        with send_lock:
            conn.send_bytes(kind + payload)

    def status(**kw) -> None:
        send(_MSG_STATUS, json.dumps(kw).encode())

    try:
        import datetime
        import sys

        import dv_processing as dv

        status(state="connecting")
        kind = link.kind
        if kind == "network":
            reader = dv.io.NetworkReader(link.host, int(link.port))
        elif kind == "usb":
            found = [str(c.serialNumber) for c in dv.io.camera.discover()]
            serial = link.serial
            if serial is None and not found:
                raise LookupError("camera: no USB camera attached (asked for the first one found; found none)")
            if serial is not None and serial not in found:
                raise LookupError(f"camera: no USB camera with serial {serial!r}; cameras found: "
                                  f"{found if found else 'none'}")
            try:
                reader = dv.io.camera.open(serial) if serial is not None else dv.io.camera.open()
            except (RuntimeError, IndexError) as exc:
                raise LookupError(f"camera: opening USB camera {serial or '(first)'} failed: {exc}; "
                                  f"cameras found: {found if found else 'none'}") from None
        elif kind == "file":
            path = str(link.path)
            reader = dv.io.MonoCameraRecording(path)
            if not reader.isEventStreamAvailable():
                raise LookupError(f"camera: recording {path} has no event stream")
        else:
            raise ValueError(f"camera: unknown link kind {kind!r}")
        res = tuple(int(v) for v in reader.getEventResolution())
        status(state="connected", camera_name=str(reader.getCameraName()), resolution=list(res))
        filt = None
        if options.noise_filter:
            filt = dv.noise.BackgroundActivityNoiseFilter(
                res, backgroundActivityDuration=datetime.timedelta(seconds=options.noise_filter_duration_s))
        writer = None
        if options.record_path:
            cfg = dv.io.MonoCameraWriter.Config(str(reader.getCameraName()), dv.CompressionType.LZ4)
            cfg.addEventStream(res)
            writer = dv.io.MonoCameraWriter(str(options.record_path), cfg)

        lossless = kind == "file"
        pace = kind == "file" and link.speed == "realtime"
        limit = int(options.buffer_events)
        proc = BatchProcessor(res, options.lut_u, options.lut_v, float(options.latency_s),
                              int(options.max_forward_jump_us))
        q: deque[tuple[float, np.ndarray]] = deque()
        qlock = threading.Condition()
        queued = [0]  # events waiting in q
        done = threading.Event()

        def sender() -> None:
            """Coalesces whatever is queued into one message: few, large messages when behind."""
            while True:
                with qlock:
                    while not q and not done.is_set():
                        qlock.wait(0.05)
                    if not q and done.is_set():
                        return
                    items = []
                    n = 0
                    while q and n < _MAX_MESSAGE_EVENTS:
                        item = q.popleft()
                        items.append(item)
                        n += len(item[1])
                    queued[0] -= n
                    qlock.notify()
                outs = [o for o in (proc.process(arr, recv) for recv, arr in items) if o is not None]
                body = outs[0].tobytes() if len(outs) == 1 else b"".join(o.tobytes() for o in outs)
                proc.counters.messages += 1
                send(_MSG_EVENTS, proc.header(items[-1][0]) + body)

        th = threading.Thread(target=sender, daemon=True)
        th.start()
        t_first = None
        host_first = None
        last_data = time.monotonic()
        last_beat = 0.0
        sys.setswitchinterval(0.0005)  # the sender thread must not wait 5 ms for the GIL behind the drain loop
        while not stop.is_set():
            now = time.monotonic()
            if now - last_beat >= _HEARTBEAT_S and send_lock.acquire(blocking=False):
                try:  # the camera's liveness, independent of how far behind the sender is
                    conn.send_bytes(_MSG_ALIVE + struct.pack("<d", last_data))
                finally:
                    send_lock.release()
                last_beat = now
            batch = reader.getNextEventBatch()
            if batch is None:
                if kind == "file":
                    break
                if not reader.isRunning():
                    raise ConnectionError("camera: the stream ended (the reader is no longer running)")
                time.sleep(0.0002)
                continue
            recv = last_data = time.monotonic()
            if writer is not None:
                writer.writeEvents(batch)
            if filt is not None:
                filt.accept(batch)
                batch = filt.generateEvents()
            arr = np.array(batch.numpy(), copy=True)
            if len(arr) == 0:
                continue
            if pace:
                if t_first is None:
                    t_first, host_first = int(arr["timestamp"][0]), time.monotonic()
                due = host_first + (int(arr["timestamp"][-1]) - t_first) / 1e6
                while not stop.is_set() and time.monotonic() < due:
                    time.sleep(min(0.001, max(due - time.monotonic(), 0.0)))
                recv = time.monotonic()
            with qlock:
                if lossless:
                    while queued[0] > 4 * _MAX_MESSAGE_EVENTS and not stop.is_set():
                        qlock.wait(0.01)
                else:
                    while queued[0] + len(arr) > limit and q:
                        _, old = q.popleft()
                        queued[0] -= len(old)
                        proc.counters.dropped_worker_overflow += len(old)
                q.append((recv, arr))
                queued[0] += len(arr)
                qlock.notify()
        with qlock:
            done.set()
            qlock.notify()
        th.join()
        if kind == "file" and not stop.is_set():
            send(_MSG_END)
        if writer is not None:
            del writer
    except BaseException as exc:  # noqa: BLE001 - everything goes to the daemon as a clear message
        try:
            send(_MSG_ERROR, json.dumps({"type": type(exc).__name__, "message": str(exc)}).encode())
        except (OSError, ValueError):
            pass


# --------------------------------------------------------------------------------------------- daemon


@dataclass
class _RateMeter:
    window_s: float = 1.0
    _t0: float = 0.0
    _n: int = 0
    rate: float = 0.0

    def add(self, n: int, now: float) -> None:
        if self._t0 == 0.0:
            self._t0 = now
        self._n += n
        if now - self._t0 >= self.window_s:
            self.rate = self._n / (now - self._t0)
            self._t0, self._n = now, 0


@dataclass(frozen=True)
class _WorkerOptions:
    """What the reader process is given besides the link (picklable across ``spawn``; every value from
    the ``camera`` section or the driver's constructor, none defaulted here)."""

    noise_filter: bool
    noise_filter_duration_s: float
    record_path: str | None
    buffer_events: int
    lut_u: np.ndarray  # undistortion lookup (px), from the CameraModel
    lut_v: np.ndarray
    latency_s: float
    max_forward_jump_us: int


@dataclass(frozen=True)
class _Link:
    """The camera link the reader process opens (from ``camera.link``; picklable across ``spawn``)."""

    kind: str
    host: str
    port: int
    serial: str | None
    path: str | None
    speed: str

    def describe(self) -> str:
        if self.kind == "network":
            return f"DV stream {self.host}:{self.port}"
        if self.kind == "usb":
            return f"USB DAVIS {self.serial or '(first found)'}"
        return f"recording {self.path}"


class DvEventCamera:
    """:class:`EventCamera` over dv-processing, with the reader in a worker process.

    ``config`` is a :class:`cellctl.config.camera.CameraConfig` (link, calibration, latency, timeouts,
    noise filter).  ``record_path``: also write what was received to this AEDAT4 file.
    """

    def __init__(self, config, model: CameraModel | None = None, record_path: str | Path | None = None,
                 max_queue_events: int = 4_000_000, worker_buffer_events: int = 8_000_000,
                 max_forward_jump_s: float = 10.0, name: str = "camera", startup_timeout_s: float = 20.0) -> None:
        self.config = config
        self.model = model if model is not None else config.model
        lk = config.link
        self.link = _Link(kind=lk.kind, host=getattr(lk, "host", "127.0.0.1"), port=getattr(lk, "port", 0),
                          serial=getattr(lk, "serial", None),
                          path=str(getattr(lk, "path", "")) if lk.kind == "file" else None,
                          speed=getattr(lk, "speed", "realtime"))
        self.health = DeviceHealth(name=name)
        self.counters = _Counters()
        self.clock_offset_s: float | None = None  # host − camera clock (s), as the worker estimates it
        self.clock_drift_ppm = 0.0
        self.record_path = record_path
        self.max_queue_events = max_queue_events
        self.worker_buffer_events = worker_buffer_events
        self.max_forward_jump_us = int(max_forward_jump_s * 1e6)
        self.lut_u, self.lut_v = undistortion_lut(self.model)
        self.width, self.height = self.model.resolution
        self.camera_name: str | None = None
        self._rate = _RateMeter()
        self._proc: mp.process.BaseProcess | None = None
        self._conn = None
        self._stop = None
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._queue: asyncio.Queue | None = None
        self._queued_events = 0
        self._connected = asyncio.Event()
        self._connecting = asyncio.Event()
        self._camera_alive_at = 0.0  # last time the worker saw data from dv (heartbeats)
        self.startup_timeout_s = startup_timeout_s
        self._open_error: BaseException | None = None
        self._fault: CameraFault | None = None
        self._ended = False
        self._watchdog: asyncio.Task | None = None
        self._warn_at: dict[str, float] = {}

    # ---------------------------------------------------------------- lifecycle
    async def open(self) -> None:
        """Start the worker and wait (without blocking the loop) until the stream is up."""
        if self._proc is not None:
            raise CameraFault(f"{self.health.name}: already open")
        self._loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue()
        ctx = mp.get_context("spawn")
        rx, tx = ctx.Pipe(duplex=False)
        self._stop = ctx.Event()
        options = _WorkerOptions(noise_filter=bool(self.config.noise_filter),
                                 noise_filter_duration_s=float(self.config.noise_filter_duration_s),
                                 record_path=str(self.record_path) if self.record_path else None,
                                 buffer_events=int(self.worker_buffer_events), lut_u=self.lut_u, lut_v=self.lut_v,
                                 latency_s=float(self.config.latency_s),
                                 max_forward_jump_us=int(self.max_forward_jump_us))
        self._proc = ctx.Process(target=_worker_main, args=(self.link, tx, self._stop, options), daemon=True,
                                 name=f"cellctl-camera-{self.link.kind}")
        # spawning takes tens of ms on a loaded machine: not on the loop
        await asyncio.get_running_loop().run_in_executor(None, self._proc.start)
        tx.close()
        self._conn = rx
        self._thread = threading.Thread(target=self._reader_thread, daemon=True, name="camera-rx")
        self._thread.start()
        timeout = float(self.config.connect_timeout_s)
        t0 = time.monotonic()
        try:  # the worker's interpreter start and imports are not the link's fault: separate allowance
            async with asyncio.timeout(self.startup_timeout_s):  # not wait_for: see next_batch
                await self._connecting.wait()
        except asyncio.TimeoutError:
            await self._kill_worker(graceful=False)
            raise CameraTimeout(f"{self.health.name}: the camera worker process did not start within "
                                f"{self.startup_timeout_s:g} s") from None
        try:
            async with asyncio.timeout(timeout):
                await self._connected.wait()
        except asyncio.TimeoutError:
            await self._kill_worker(graceful=False)  # stuck in dv's constructor: only a kill ends it
            err = self._open_error
            if err is not None:
                raise err from None
            raise CameraTimeout(f"{self.health.name}: {self.link.describe()} did not start streaming within "
                                f"{timeout:g} s (connected but no stream header? worker killed)") from None
        if self._open_error is not None:
            await self._kill_worker(graceful=False)
            raise self._open_error
        self.health.connected = True
        self.health.last_data_monotonic = time.monotonic()
        log.info("camera_open", link=self.link.describe(), camera=self.camera_name,
                 seconds=round(time.monotonic() - t0, 3))
        self._watchdog = asyncio.create_task(self._watch(), name="camera-watchdog")

    async def close(self) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
            try:
                await self._watchdog
            except (asyncio.CancelledError, Exception):
                pass
            self._watchdog = None
        await self._kill_worker()
        self.health.connected = False

    async def __aenter__(self) -> "DvEventCamera":
        await self.open()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def _kill_worker(self, graceful: bool = True) -> None:
        proc = self._proc
        if proc is None:
            return
        if self._stop is not None:
            self._stop.set()
        deadline = time.monotonic() + (1.0 if graceful else 0.0)
        while proc.is_alive() and time.monotonic() < deadline:
            await asyncio.sleep(0.02)
        if proc.is_alive():
            proc.kill()  # a reader stuck in its constructor ignores everything else
            while proc.is_alive():
                await asyncio.sleep(0.01)
        proc.join(0)
        self._proc = None
        if self._conn is not None:
            try:
                self._conn.close()
            except OSError:
                pass
        if self._thread is not None:
            await asyncio.get_running_loop().run_in_executor(None, self._thread.join, 2.0)
            self._thread = None

    # ---------------------------------------------------------------- consumer API
    async def next_batch(self, timeout: float | None = None) -> EventBatch | None:
        if self._fault is not None and (self._queue is None or self._queue.empty()):
            raise self._fault
        if self._queue is None:
            raise CameraFault(f"{self.health.name}: not open")
        try:
            # not asyncio.wait_for: Python 3.11's returns the result and swallows a cancellation that comes
            # as the item arrives (gh-86296) — a step cancelled by a fault would read on
            async with asyncio.timeout(timeout):
                item = await self._queue.get()
        except asyncio.TimeoutError:
            return None
        if isinstance(item, BaseException):
            self._queue.put_nowait(item)  # stays for every later caller
            if isinstance(item, _EndOfStream):
                return None
            raise item
        self._queued_events -= len(item)
        return item

    async def batches(self) -> AsyncIterator[EventBatch]:
        while True:
            b = await self.next_batch()
            if b is None:
                return
            yield b

    @property
    def event_rate_hz(self) -> float:
        return self._rate.rate

    @property
    def fault(self) -> CameraFault | None:
        return self._fault

    @property
    def ended(self) -> bool:
        return self._ended

    # ---------------------------------------------------------------- internals (reader thread)
    def _post(self, item) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(self._enqueue, item)
            except RuntimeError:
                pass

    def _enqueue(self, item) -> None:
        q = self._queue
        if q is None:
            return
        if isinstance(item, EventBatch):
            while self._queued_events + len(item) > self.max_queue_events and not q.empty():
                old = q.get_nowait()
                if isinstance(old, BaseException):
                    q.put_nowait(old)
                    break
                self._queued_events -= len(old)
                self.counters.dropped_queue_overflow += len(old)
                self._warn("queue_overflow", "camera: the daemon is not taking events fast enough; dropped a batch",
                           dropped_total=self.counters.dropped_queue_overflow)
            self._queued_events += len(item)
            self.health.last_data_monotonic = time.monotonic()
        q.put_nowait(item)

    def _set_fault(self, message: str) -> None:
        if self._fault is None and not self._ended:
            self._fault = CameraFault(message)
            self.health.fault = message
            self.health.connected = False
            log.error("camera_fault", message=message, counters=self.counters.as_dict())
            self._post(self._fault)

    def _warn(self, key: str, msg: str, **kw) -> None:
        now = time.monotonic()
        if now - self._warn_at.get(key, 0.0) >= 1.0:
            self._warn_at[key] = now
            log.warning(key, message=msg, **kw)

    def _reader_thread(self) -> None:
        conn = self._conn
        while True:
            try:
                msg = conn.recv_bytes()
            except (EOFError, OSError):
                if self._proc is not None and (self._stop is None or not self._stop.is_set()):
                    code = self._proc.exitcode
                    self._fail_open(CameraFault(f"{self.health.name}: camera worker for {self.link.describe()} "
                                                f"exited (code {code})"))
                    self._loop.call_soon_threadsafe(self._set_fault, f"{self.health.name}: camera worker for "
                                                    f"{self.link.describe()} exited (exit code {code})")
                return
            kind, payload = msg[:1], msg[1:]
            if kind == _MSG_EVENTS:
                recv, *counts, offset, drift = _HEADER.unpack_from(payload, 0)
                self._update_counters(counts, offset, drift)
                if len(payload) > _HEADER.size:
                    ev = np.frombuffer(payload, dtype=EVENT_BATCH_DTYPE, offset=_HEADER.size).copy()
                    self._rate.add(len(ev), recv)
                    self._post(EventBatch(ev, recv))
            elif kind == _MSG_STATUS:
                st = json.loads(payload)
                if st.get("state") == "connecting":
                    self._loop.call_soon_threadsafe(self._connecting.set)
                if st.get("state") == "connected":
                    self.camera_name = st.get("camera_name")
                    res = tuple(st.get("resolution", ()))
                    if res and res != (self.width, self.height):
                        self._fail_open(CameraFault(
                            f"{self.health.name}: {self.link.describe()} streams {res[0]}x{res[1]} but the "
                            f"calibration is for {self.width}x{self.height}"))
                    self._loop.call_soon_threadsafe(self._connected.set)
            elif kind == _MSG_ALIVE:
                self._camera_alive_at = struct.unpack("<d", payload)[0]
            elif kind == _MSG_END:
                self._ended = True
                self._post(_EndOfStream("end of recording"))
            elif kind == _MSG_ERROR:
                err = json.loads(payload)
                text = err.get("message") or err.get("type")
                if not text.startswith("camera"):
                    text = f"camera: {self.link.describe()}: {err.get('type')}: {text}"
                exc = CameraNotFound(text) if err.get("type") == "LookupError" else CameraFault(text)
                if not self._connected.is_set():
                    self._fail_open(exc)
                else:
                    self._loop.call_soon_threadsafe(self._set_fault, text)

    def _fail_open(self, exc: BaseException) -> None:
        if not self._connected.is_set() and self._open_error is None:
            self._open_error = exc
            self._loop.call_soon_threadsafe(self._connecting.set)
            self._loop.call_soon_threadsafe(self._connected.set)

    def _update_counters(self, counts: list[int], offset: float, drift: float) -> None:
        """Counters come from the worker with every message; log when a drop counter grew."""
        c = self.counters
        before = (c.dropped_out_of_range, c.dropped_non_monotonic, c.dropped_worker_overflow)
        (c.events, c.batches, c.dropped_out_of_range, c.dropped_non_monotonic, c.dropped_worker_overflow, _,
         c.messages) = counts
        if c.dropped_out_of_range > before[0]:
            self._warn("bad_events", "camera: events outside the sensor dropped",
                       count=c.dropped_out_of_range - before[0], total=c.dropped_out_of_range)
        if c.dropped_non_monotonic > before[1]:
            self._warn("bad_events_order", "camera: events with timestamps out of order dropped",
                       count=c.dropped_non_monotonic - before[1], total=c.dropped_non_monotonic)
        if c.dropped_worker_overflow > before[2]:
            self._warn("worker_overflow", "camera: worker buffer full, oldest events dropped",
                       total=c.dropped_worker_overflow)
        self.clock_offset_s = offset
        self.clock_drift_ppm = drift
        self.health.counters = c.as_dict()

    async def _watch(self) -> None:
        limit = float(self.config.liveness_timeout_s)
        period = min(0.05, limit / 5)
        while True:
            await asyncio.sleep(period)
            if self._fault is not None or self._ended:
                return
            age = self.health.data_age()
            if age is not None and self._camera_alive_at:  # data reached the worker, the daemon is behind
                age = min(age, time.monotonic() - self._camera_alive_at)
            if age is not None and age > limit:
                self._set_fault(f"{self.health.name}: no events from {self.link.describe()} for {age:.3f} s "
                                f"(liveness limit {limit:g} s): stream frozen, camera dead or link lost")
                await self._kill_worker()
                return


class _EndOfStream(Exception):
    """Sentinel: the recording has been read to its end."""
