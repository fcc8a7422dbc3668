"""Hole tracking in the live cell: acquisition without an initial guess, then the Bayesian Hough tracker.

For one hole of a :class:`~cellctl.vision.model.WorkpieceModel`:

1. **Prediction** — at the time of the first events, the camera pose (measured arm pose at the event
   time, configured ``E_T_C``) and the model give the hole's image centre, radius F·R/Z and the centre's
   covariance (:meth:`WorkpieceModel.predict`).
2. **Acquisition** — no initial guess is trusted: a detection pass over the predicted region (± the
   model's uncertainty, ``track.acquire_sigma`` σ, clipped to [``acquire_min_half_px``,
   ``acquire_max_half_px``]) at the expected radius ± ``acquire_radius_tolerance``: a coarse (1 px) circle
   Hough accumulator of the same Bayesian form (sec. 5: cones of eq. 12), with the same egomotion, whose weak prior only
   prefers the predicted centre.  A neighbouring hole lies outside the region (holes are ≥ 20 mm
   apart); texture and noise do not form a ring of the expected radius.
3. **Tracking** — the fine tracker (:class:`~cellctl.perception.hough.HoughTracker`, paper sec. 5,
   eqs. 12-18) starts at the detection.  Its prediction step uses the camera twist from the arm's
   measured TCP speed at the events' host time (each state dated by the controller clock's receive-time envelope,
   :class:`~cellctl.vision.timebase.RunningArmClock`, latency included), and depth Z from the
   model, refined by the tracked radius (Z = F·R / r) when ``depth_from_radius``.
4. **Publication** — an estimate every 1/``publish_hz`` of event time, with its event time (camera µs
   and host s) and its age when published.

:class:`TrackEngine` is the pure part (replayable: the same inputs in the same order give the same
estimates, bit for bit); :class:`HoleTrack` binds it to the camera and arm drivers without stalling the
loop: the engine runs in a thread of its own (its Hough kernels release the GIL; events are cut to the
window's neighbourhood with numpy before the kernels see them, in slices of at most 16 000), and the loop
only queues the batches and states and hands the estimates to the subscribers.
"""

from __future__ import annotations

import asyncio
import dataclasses
import queue
import threading
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import structlog
from numpy.typing import ArrayLike, NDArray

from cellctl.foundation.calibration import CameraModel
from cellctl.config.vision import TrackSettings, VisionConfig
from cellctl.drivers.camera import CameraFault, EventCamera
from cellctl.perception.hough import HoughConfig, HoughTracker, Intrinsics
from cellctl.perception.rim_support import RimSupport, rim_support

from .egomotion import ArmSample, MotionHistory
from .model import HolePrediction, TrackEstimate, TrackFault, TrackPhase, WorkpieceModel
from .timebase import RunningArmClock

__all__ = ["TrackEngine", "HoleTrack", "track_hole"]

log = structlog.get_logger("cellctl.vision.track")

_SLICE_EVENTS = 4000  # ×4: events fed to the engine at once (each slice recorded as one op for replay)


@dataclass
class _Phase:
    name: TrackPhase
    since_us: int


class TrackEngine:
    """Pure hole tracker: feed it arm samples and event batches (in arrival order), take estimates.

    ``feed_arm(sample)`` and ``feed_events(rows)`` buffer; ``pump()`` processes every buffered event whose
    host time the arm's samples cover (or that has waited ``max_twist_wait_s`` of event time) and returns
    the estimates published meanwhile.  ``clock`` gives ``published_host`` (``time.monotonic`` live).
    """

    def __init__(self, model: WorkpieceModel, hole: int, camera: CameraModel, settings: TrackSettings,
                 E_T_C: ArrayLike, state_latency_s: float, clock: Callable[[], float] = time.monotonic,
                 keep_estimates: bool = False) -> None:
        self.model = model
        self.keep_estimates = keep_estimates
        self.hole = model.hole(hole)
        self.camera = camera
        self.settings = settings
        self.motion = MotionHistory(E_T_C, state_latency_s)
        self.arm_clock = RunningArmClock(state_latency_s)  # dates states by the controller clock (online)
        self.intrinsics = Intrinsics.from_camera(camera)
        self.clock = clock
        self.prediction: HolePrediction | None = None
        self.tracker: HoughTracker | None = None     # the fine tracker once acquired
        self.detector: HoughTracker | None = None    # the acquisition pass
        self.phase = _Phase("acquiring", 0)
        self.acquired_at_us: int | None = None
        self.first_event_us: int | None = None
        self.depth_m = float("nan")
        self._pending: list[NDArray] = []
        self._next_publish_us: int | None = None
        self._period_us = int(round(settings.prediction_period_s * 1e6))
        self._publish_us = int(round(1e6 / settings.publish_hz))
        self._t_last_us: int | None = None
        self._t_last_host = 0.0
        self._newest_event_host = -np.inf
        self._det_good = 0
        self._last_fine = None  # the fine tracker's last published inference (its radius refines Z)
        self.counters = {"events_in": 0, "events_window": 0, "estimates": 0, "acquisitions": 0,
                         "twist_fallbacks": 0, "rim_rejections": 0}
        self._support: list[tuple[NDArray, NDArray, NDArray]] = []  # the detector's recent events (u, v, t)
        self.last_support: RimSupport | None = None
        self.estimates: list[TrackEstimate] = []   # every estimate, when keep_estimates (a recording)

    # ------------------------------------------------------------------------------ inputs
    def feed_arm(self, sample: ArmSample) -> None:
        # the state's host time from the receive-time envelope (timebase.RunningArmClock), not this
        # sample's own receive time alone: a state received late (host jitter) is dated by the prompt ones
        h = self.arm_clock.host_time(sample.receive_host, sample.controller_time)
        self.motion.add(dataclasses.replace(sample, receive_host=h + self.motion.latency_s))

    def feed_events(self, rows: NDArray) -> None:
        if len(rows):
            self._pending.append(rows)
            self.counters["events_in"] += len(rows)
            self._newest_event_host = max(self._newest_event_host, float(rows["t_host"][-1]))

    def pump(self) -> list[TrackEstimate]:
        """Process what can be processed now; returns the estimates published."""
        out: list[TrackEstimate] = []
        if not self._pending or len(self.motion) < 2:
            return out
        ev = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        covered = self.motion.newest_host
        limit = max(covered + self.settings.twist_latency_s * 0,
                    self._newest_event_host - self.settings.max_twist_wait_s)
        n = int(np.searchsorted(ev["t_host"], limit, side="right"))
        if n == 0:
            self._pending = [ev]
            return out
        if n < len(ev) and covered < self._newest_event_host - self.settings.max_twist_wait_s:
            self.counters["twist_fallbacks"] += 1
        self._pending = [ev[n:]] if n < len(ev) else []
        self._process(ev[:n], out)
        if self.keep_estimates:
            self.estimates.extend(out)
        return out

    # ------------------------------------------------------------------------------ internals
    def _start(self, rows: NDArray) -> None:
        t_host = float(rows["t_host"][0])
        B_T_C = self.motion.camera_pose_at(t_host)
        self.prediction = p = self.model.predict(self.hole.index, B_T_C, self.camera)
        if not p.in_image:
            raise TrackFault(f"track: hole {self.hole.index} is predicted outside the image "
                             f"(centre {p.centre_px}, depth {p.depth_m:.3f} m)")
        self.first_event_us = int(rows["timestamp"][0])
        self.depth_m = p.depth_m
        self._open_detector(p.centre_px, p.radius_px, float(np.sqrt(max(np.linalg.eigvalsh(p.covariance_px).max(), 0))),
                            int(rows["timestamp"][0]), self._twist(t_host))
        self._next_publish_us = int(rows["timestamp"][0]) + self._publish_us

    def _open_detector(self, centre: NDArray, r_px: float, sigma_px: float, t_us: int, twist: NDArray) -> None:
        s = self.settings
        half = float(np.clip(s.acquire_sigma * sigma_px, s.acquire_min_half_px, s.acquire_max_half_px))
        half = float(np.ceil(half))
        rr = max(1.0, s.acquire_radius_tolerance * r_px)
        cfg = HoughConfig(hole_diameter_m=self.hole.diameter_m, window_half_px=half, bin_px=1.0,
                          radius_half_range_px=float(np.ceil(rr)), radius_bin_px=1.0, vote_halfwidth_px=1.0,
                          memory_s=s.memory_s * 2, period_us=self._period_us, select_sigma_px=half,
                          select_sigma_lost_px=half, radius_prior_sigma_px=rr, refine_buffer=512,
                          covariance_floor_px=0.3, innovation_window_us=0.0)
        self.detector = HoughTracker(cfg, self.intrinsics, centre, self.depth_m, t_us, twist=twist,
                                     radius_px=r_px)
        self.phase = _Phase("acquiring" if self.tracker is None else "lost", t_us)
        self.counters["acquisitions"] += 1
        self._det_good = 0
        self._support = []

    def _keep_support(self, sel: NDArray) -> None:
        self._support.append((sel["u"].astype(np.float64), sel["v"].astype(np.float64),
                              sel["timestamp"].astype(np.int64)))
        t_min = int(sel["timestamp"][-1]) - int(self.settings.acquire_support_s * 1e6)
        while self._support and self._support[0][2][-1] < t_min:
            self._support.pop(0)

    def _rim_holds(self, e, t_us: int) -> bool:
        """The detection's rim-support test (:mod:`cellctl.perception.rim_support`): the recent events are
        denser on its rim than around it, and go round."""
        s = self.settings
        if not self._support:
            return False
        u, v, t = (np.concatenate([c[k] for c in self._support]) for k in range(3))
        keep = t >= t_us - int(s.acquire_support_s * 1e6)
        sup = rim_support(u[keep], v[keep], t[keep], t_us, e.centre, e.r, self.detector.image_velocity_px_s)
        self.last_support = sup
        return sup.holds(s.acquire_min_rim_contrast, s.acquire_min_rim_sectors)

    def _open_tracker(self, centre: NDArray, r_px: float, t_us: int, twist: NDArray) -> None:
        self.tracker = HoughTracker(self.tracker_config(), self.intrinsics, centre, self.depth_m, t_us, twist=twist, radius_px=r_px)
        self.detector = None
        self.phase = _Phase("tracking", t_us)
        if self.acquired_at_us is None:
            self.acquired_at_us = t_us

    def tracker_config(self) -> HoughConfig:
        """The fine tracker's configuration (from the track settings; its innovation test at the defaults)."""
        s = self.settings
        return HoughConfig(hole_diameter_m=self.hole.diameter_m, window_half_px=s.window_half_px, bin_px=s.bin_px,
                           radius_half_range_px=s.radius_half_range_px, memory_s=s.memory_s,
                           period_us=self._period_us)

    def _twist(self, t_host: float) -> NDArray:
        return self.motion.camera_twist_at(t_host + self.settings.twist_latency_s)

    def _active(self) -> HoughTracker:
        return self.tracker if self.detector is None else self.detector

    def _process(self, ev: NDArray, out: list[TrackEstimate]) -> None:
        if self.prediction is None:
            self._start(ev)
        ts = ev["timestamp"]
        # chunks of one prediction period: the twist is looked up at each chunk's host time
        t0 = int(ts[0])
        edges = np.searchsorted(ts, np.arange(t0 - t0 % self._period_us + self._period_us, int(ts[-1]) + 1,
                                              self._period_us), side="left")
        bounds = np.concatenate([[0], edges, [len(ev)]])
        for i0, i1 in zip(bounds[:-1], bounds[1:]):
            if i1 <= i0:
                continue
            chunk = ev[i0:i1]
            self._chunk(chunk, out)

    def _chunk(self, chunk: NDArray, out: list[TrackEstimate]) -> None:
        trk = self._active()
        t_first = int(chunk["timestamp"][0])
        t_host = float(chunk["t_host"][0])
        # one flange-pose lookup per prediction period serves the depth and the twist
        B_T_E = self.motion.flange_pose_at(t_host)
        depth = self._depth(B_T_E @ self.motion.E_T_C)
        tl = self.settings.twist_latency_s
        twist = self.motion.camera_twist_at(t_host + tl, B_T_E if tl == 0 else None)
        trk.set_motion(twist, depth, t_us=max(t_first, trk.accumulator_time_us))
        # cut to the neighbourhood of the window (the kernel's gate is exact; this only saves work)
        est_c = trk.window_centre
        reach = trk.window_reach_px + 4.0
        u, v = chunk["u"], chunk["v"]
        m = (np.abs(u - est_c[0]) < reach) & (np.abs(v - est_c[1]) < reach)
        sel = chunk[m] if not m.all() else chunk
        self.counters["events_window"] += len(sel)
        if len(sel):
            trk.process(sel["u"], sel["v"], sel["timestamp"])
            if self.detector is not None:
                self._keep_support(sel)
        t_last = int(chunk["timestamp"][-1])
        self._t_last_us = t_last
        self._t_last_host = float(chunk["t_host"][-1])
        while self._next_publish_us is not None and t_last >= self._next_publish_us:
            t_pub = self._next_publish_us
            self._next_publish_us += self._publish_us
            trk.advance(max(t_pub, trk.last_event_us))
            # host time of t_pub from this chunk's own mapping (camera µs → host s)
            t_pub_host = self._t_last_host - (t_last - t_pub) * 1e-6
            out.append(self._estimate(t_pub, t_pub_host))

    def _depth(self, B_T_C: NDArray) -> float:
        # the hole centre's depth along the camera's axis (the model's prediction, eq. 8's Z)
        z_model = float(B_T_C[:3, 2] @ (self.hole.centre_B - B_T_C[:3, 3]))
        if not (np.isfinite(z_model) and z_model > 0):
            z_model = self.depth_m
        z = z_model
        e = self._last_fine
        if self.settings.depth_from_radius and e is not None and self.phase.name == "tracking":
            if not e.lost and e.r > 1.0:
                f = 0.5 * (self.intrinsics.fx + self.intrinsics.fy)
                z_r = f * 0.5 * self.hole.diameter_m / e.r
                var_r = (z_r * np.sqrt(max(e.covariance[2, 2], 1e-6)) / e.r) ** 2
                sm = np.sqrt(max(float(np.max(np.diag(self.hole.centre_cov_B))), 0.0)) + 0.0005
                var_m = sm * sm
                z = (z_model / var_m + z_r / var_r) / (1.0 / var_m + 1.0 / var_r)
        self.depth_m = z
        return z

    def _estimate(self, t_us: int, t_host: float) -> TrackEstimate:
        s = self.settings
        trk = self._active()
        e = trk.estimate(t_us)
        if self.detector is not None:
            ok = (not e.lost) and abs(e.r - self.detector.expected_radius_px) <= \
                max(1.0, s.acquire_radius_tolerance * self.detector.expected_radius_px)
            self._det_good = self._det_good + 1 if ok else 0
            if self._det_good >= 2 and not self._rim_holds(e, t_us):
                self._det_good = 0  # the accumulator's peak is not a rim: noise or texture, keep looking
                self.counters["rim_rejections"] += 1
            if self._det_good >= 2:
                self._open_tracker(e.centre, e.r, t_us, self._twist(t_host))
                e = self.tracker.estimate(t_us)
            phase: TrackPhase = self.phase.name
        else:
            if e.lost and self.phase.name == "tracking":
                self.phase = _Phase("lost", t_us)
            elif not e.lost and self.phase.name == "lost":
                self.phase = _Phase("tracking", t_us)
            if self.phase.name == "lost" and t_us - self.phase.since_us > 20_000:
                # lost for 20 ms: a fresh detection pass around the last estimate
                self._open_detector(e.centre, e.r, max(2.0, 4 * np.sqrt(max(e.covariance[0, 0], 0.0))), t_us,
                                    self._twist(t_host))
            phase = self.phase.name
            self._last_fine = e
        if phase != "tracking" and t_us - self.phase.since_us > s.lost_timeout_s * 1e6 and \
                self.acquired_at_us is not None:
            raise TrackFault(f"track: hole {self.hole.index} lost for more than {s.lost_timeout_s:g} s of event time")
        self.counters["estimates"] += 1
        return TrackEstimate(hole=self.hole.index, t_us=int(t_us), t_host=float(t_host),
                             published_host=float(self.clock()), centre_px=e.centre.copy(), radius_px=float(e.r),
                             covariance=e.covariance.copy(), confidence=float(e.confidence), phase=phase,
                             depth_m=float(self.depth_m), n_votes=int(e.n_votes))


class HoleTrack:
    """A live track of one hole: consumes the camera and arm streams, publishes :class:`TrackEstimate`.

    ``async with await track_hole(...) as track: async for est in track.estimates(): ...``.  A slow
    consumer of ``estimates()`` skips to the newest (bounded queue).  A camera fault, an arm stream that
    stops, a hole lost for ``lost_timeout_s`` or no lock within ``acquire_timeout_s`` end the track with
    :class:`TrackFault` (raised from ``estimates()``, ``wait_found()`` and ``close()`` is safe).
    """

    def __init__(self, camera: EventCamera, arm, model: WorkpieceModel, hole: int, *, E_T_C: ArrayLike,
                 state_latency_s: float, settings: TrackSettings | None = None, kinematics=None,
                 record_dir: str | Path | None = None, record_max_events: int = 20_000_000) -> None:
        self.camera = camera
        self.arm = arm
        self.settings = settings or TrackSettings()
        self.kinematics = kinematics
        self.engine = TrackEngine(model, hole, camera.model, self.settings, E_T_C, state_latency_s,
                                  keep_estimates=record_dir is not None)
        self.record_dir = Path(record_dir) if record_dir is not None else None
        self.record_max_events = record_max_events
        self._recorded_events = 0
        self._ops: list[tuple[str, object]] | None = [] if record_dir is not None else None
        self._subs: set[asyncio.Queue] = set()
        self._tasks: list[asyncio.Task] = []
        self._fault: TrackFault | None = None
        self._closed = False
        self.latest: TrackEstimate | None = None
        self._found = asyncio.Event()
        self.t_start = 0.0
        self.stale_skipped = 0
        self.bundle_path: Path | None = None
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()  # ("events", rows) | ("arm", sample) | None
        self._worker: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def hole(self) -> int:
        return self.engine.hole.index

    @property
    def fault(self) -> TrackFault | None:
        return self._fault

    async def __aenter__(self) -> "HoleTrack":
        if not self._tasks:
            await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def start(self) -> None:
        self.t_start = time.monotonic()
        self._loop = asyncio.get_running_loop()
        self._worker = threading.Thread(target=self._run_engine, name=f"track-{self.hole}-engine", daemon=True)
        self._worker.start()
        self._tasks = [asyncio.create_task(self._events(), name=f"track-{self.hole}-events"),
                       asyncio.create_task(self._states(), name=f"track-{self.hole}-states"),
                       asyncio.create_task(self._watch(), name=f"track-{self.hole}-watch")]

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        self._tasks = []
        if self._worker is not None:
            self._inbox.put(None)
            await asyncio.to_thread(self._worker.join, 10.0)
        for q in self._subs:
            q.put_nowait(None)
        if self.record_dir is not None and self._ops is not None:
            from .bundle import new_bundle_dir, write_track_bundle
            self.bundle_path = new_bundle_dir(self.record_dir, "track")
            await asyncio.to_thread(write_track_bundle, self.bundle_path, self.engine, self._ops,
                                    list(self.engine.estimates), None if self._fault is None else str(self._fault))

    def _fail(self, message: str) -> None:
        if self._fault is None:
            self._fault = TrackFault(message)
            log.error("track_fault", hole=self.hole, message=message)
            for q in self._subs:
                q.put_nowait(None)
            self._found.set()

    def _publish(self, ests: list[TrackEstimate]) -> None:
        if not ests:
            return
        self.latest = ests[-1]
        if any(e.found for e in ests):
            self._found.set()
        for q in self._subs:
            for e in ests:
                if q.full():
                    q.get_nowait()
                q.put_nowait(e)

    # ------------------------------------------------------------------------------ the engine's thread
    def _run_engine(self) -> None:
        """The engine's work (acquisition and tracking: numpy cuts and the Hough kernels, which release the
        GIL) in its own thread: the loop only queues batches and states and publishes the estimates."""
        loop = self._loop
        assert loop is not None
        max_age = self.settings.max_queue_s + 0.05
        while True:
            op = self._inbox.get()
            if op is None:
                return
            if self._fault is not None:
                continue
            kind, item = op
            try:
                if kind == "events":
                    # stale: older than max_queue_s when the engine gets to it (estimates must stay fresh)
                    if item["t_host"][-1] < time.monotonic() - max_age:
                        self.stale_skipped += len(item)
                        continue
                    for i in range(0, len(item), _SLICE_EVENTS * 4):
                        part = item[i:i + _SLICE_EVENTS * 4]
                        self._record("events", part)
                        self.engine.feed_events(part)
                        self._hand_over(self.engine.pump())
                else:
                    self._record("arm", item)
                    self.engine.feed_arm(item)
                    self._hand_over(self.engine.pump())
            except TrackFault as exc:
                loop.call_soon_threadsafe(self._fail, str(exc))
            except Exception as exc:  # noqa: BLE001 - a bug must end the track visibly, not kill the thread silently
                loop.call_soon_threadsafe(self._fail, f"track: hole {self.hole}: engine error: "
                                          f"{type(exc).__name__}: {exc}")

    def _hand_over(self, ests: list[TrackEstimate]) -> None:
        if ests:
            self._loop.call_soon_threadsafe(self._publish, ests)

    def _record(self, kind: str, item) -> None:  # in the engine's thread: the order the engine consumed
        if self._ops is None:
            return
        self._ops.append((kind, item))
        if kind == "events":
            self._recorded_events += len(item)
            if self._recorded_events > self.record_max_events:
                log.warning("track_recording_stopped", hole=self.hole, limit=self.record_max_events,
                            message="the track's recording reached vision.record_max_events; no bundle")
                self._ops = None
                self.engine.keep_estimates = False
                self.engine.estimates.clear()

    async def _events(self) -> None:
        try:
            while self._fault is None:
                fault = getattr(self.camera, "fault", None)
                if fault is not None:  # do not work through a backlog of a camera that has died
                    raise fault
                b = await self.camera.next_batch(timeout=0.5)
                if b is None:
                    if getattr(self.camera, "ended", False):
                        self._fail("track: the camera stream ended")
                        return
                    continue
                ev = b.events
                # stale: from before the track, or older than max_queue_s (estimates must stay fresh)
                if ev["t_host"][-1] < max(self.t_start, time.monotonic() - self.settings.max_queue_s - 0.05):
                    self.stale_skipped += len(ev)
                    continue
                self._inbox.put(("events", ev))
        except CameraFault as exc:
            self._fail(f"track: camera fault: {exc}")

    async def _states(self) -> None:
        try:
            async for st in self.arm.states():
                self._inbox.put(("arm", ArmSample.from_state(st, self.kinematics)))
            self._fail("track: the arm's state stream ended")
        except Exception as exc:  # noqa: BLE001 - the arm driver's fault ends the track
            self._fail(f"track: arm fault: {exc}")

    async def _watch(self) -> None:
        s = self.settings
        while self._fault is None:
            await asyncio.sleep(0.02)
            if self.engine.acquired_at_us is None and time.monotonic() - self.t_start > s.acquire_timeout_s:
                self._fail(f"track: hole {self.hole} not acquired within {s.acquire_timeout_s:g} s "
                           f"({self.engine.counters['events_window']} events near the prediction)")

    async def estimates(self, maxsize: int = 64) -> AsyncIterator[TrackEstimate]:
        """Every estimate from now on (a slow consumer loses the oldest); raises TrackFault at a fault."""
        q: asyncio.Queue = asyncio.Queue(maxsize=maxsize)
        self._subs.add(q)
        try:
            while True:
                if self._fault is not None and q.empty():
                    raise self._fault
                e = await q.get()
                if e is None:
                    if self._fault is not None:
                        raise self._fault
                    return
                yield e
        finally:
            self._subs.discard(q)

    async def wait_found(self, timeout: float | None = None) -> TrackEstimate:
        """Wait until the hole is acquired (phase ``tracking``); TrackFault on a fault or timeout."""
        try:
            async with asyncio.timeout(timeout):  # not wait_for: 3.11's can swallow a cancellation
                await self._found.wait()
        except asyncio.TimeoutError:
            raise TrackFault(f"track: hole {self.hole} not found within {timeout:g} s") from None
        if self._fault is not None:
            raise self._fault
        assert self.latest is not None
        return self.latest


async def track_hole(camera: EventCamera, arm, model: WorkpieceModel, hole: int, *, E_T_C: ArrayLike,
                     state_latency_s: float, config: VisionConfig | None = None, kinematics=None,
                     record_dir: str | Path | None = None) -> HoleTrack:
    """Open and start a track on hole ``hole`` of ``model`` (the camera and arm must be connected).

    Use it as ``async with await track_hole(...) as track:``; ``record_dir`` (or ``vision.record_dir``)
    writes a replay bundle when the track is closed (``cellctl replay track BUNDLE``).
    """
    cfg = config or VisionConfig()
    rd = record_dir if record_dir is not None else cfg.record_dir
    track = HoleTrack(camera, arm, model, hole, E_T_C=E_T_C, state_latency_s=state_latency_s, settings=cfg.track,
                      kinematics=kinematics, record_dir=rd, record_max_events=cfg.record_max_events)
    await track.start()
    return track
