"""Scan localization in the live cell: the camera stream and the arm's measured poses → a WorkpieceModel.

While the arm moves along a scan path, :class:`ScanCollector` takes every event batch from the
:class:`~cellctl.drivers.camera.EventCamera` (already on the host clock: the driver's clock-offset
estimator maps camera µs to host seconds, ``t_host``) and every measured arm state from the
:class:`~cellctl.drivers.arm.Arm` (receive time, ``B_T_E``).  :func:`localize_scan_data` puts both on one
time axis (host µs, poses at ``receive − robot.state_latency_s``, ``B_T_C = B_T_E · E_T_C`` with the
*configured* hand-eye transform) and runs the multi-view localization of the paper's sec. 4
(:func:`cellctl.perception.multiview.localize_workpiece`).  :func:`localize_scan` runs that in a worker
process so that the asyncio loop is never stalled by it; the events reach the worker through shared
memory (no pickling of millions of rows on the loop's thread).

Public entry points: :func:`scan_workpiece` (move along a path and localize) and :class:`ScanCollector`
+ :func:`localize_scan` (for a caller that drives the arm itself, e.g. a PBVS scan).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field, replace
from multiprocessing import shared_memory
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import structlog
from numpy.typing import ArrayLike, NDArray

from cellctl.foundation.calibration import CameraModel
from cellctl.config.vision import ScanSettings, VisionConfig
from cellctl.drivers.camera import EVENT_BATCH_DTYPE, CameraFault, EventCamera
from cellctl.foundation.geometry import matrix_to_pose
from cellctl.perception.emvs import PoseTrack, first_events
from cellctl.perception.multiview import LocalizationConfig, LocalizationError, localize_workpiece
from cellctl.perception.plane import fit_plane_svd, workpiece_frame

from .egomotion import ARM_SAMPLE_DTYPE, ArmSample, samples_to_array
from .model import HoleEstimate, HoleEvidence, ScanFailed, WorkpieceModel
from .timebase import Alignment, align_events_to_motion, arm_host_times

__all__ = ["ScanData", "ScanCollector", "scan_workpiece", "localize_scan", "localize_scan_data",
           "localization_config"]

log = structlog.get_logger("cellctl.vision.scan")


@dataclass
class ScanData:
    """Everything a scan consumed: enough to localize it again offline (a replay bundle holds this)."""

    events: NDArray                 # EVENT_BATCH_DTYPE rows, in arrival order (t_host, undistorted u, v)
    arm: NDArray                    # ARM_SAMPLE_DTYPE rows, in arrival order
    E_T_C: NDArray[np.float64]      # the configured hand-eye transform used
    state_latency_s: float          # robot.state_latency_s used
    camera: CameraModel
    settings: ScanSettings
    clock: dict[str, float] = field(default_factory=dict)  # the camera driver's offset / drift when taken
    meta: dict[str, Any] = field(default_factory=dict)


def localization_config(s: ScanSettings) -> LocalizationConfig:
    """The perception parameters a scan section implies (timestamps in µs of host time)."""
    return LocalizationConfig(z_min=s.z_min_m, z_max=s.z_max_m, hole_diameter_min=s.hole_diameter_min_m,
                              hole_diameter_max=s.hole_diameter_max_m, min_separation=s.min_separation_m,
                              min_relative_events=s.min_relative_events)


def _pose_covariance(centres: NDArray, stds: NDArray, B_T_W: NDArray, C_mean: NDArray, x_hint: NDArray,
                     n: int = 200, seed: int = 0) -> NDArray:
    """6×6 covariance of ``B_T_W`` ([t, rotation vector] in B) by propagating the hole centres' 1σ
    through the plane fit and frame construction (a fixed-seed Monte Carlo: deterministic)."""
    rng = np.random.default_rng(seed)
    d = np.empty((n, 6))
    R0 = B_T_W[:3, :3]
    for k in range(n):
        P = centres + rng.standard_normal(centres.shape) * stds
        T = workpiece_frame(fit_plane_svd(P), P, C_mean, x_hint)
        d[k, :3] = T[:3, 3] - B_T_W[:3, 3]
        Td = np.eye(4)
        Td[:3, :3] = T[:3, :3] @ R0.T
        d[k, 3:] = matrix_to_pose(Td)[3:]
    return np.cov(d, rowvar=False)


def localize_scan_data(data: ScanData) -> WorkpieceModel:
    """Pure: the workpiece model of a scan's events and arm samples (no I/O; used by replay too)."""
    ev = data.events
    s = data.settings
    if len(ev) < s.min_events:
        raise ScanFailed(f"scan: {len(ev)} events collected, at least {s.min_events} needed "
                         "(camera silent, lens covered, or the arm did not move?)")
    arm = data.arm
    if len(arm) < 2:
        raise ScanFailed(f"scan: {len(arm)} arm states collected; the arm's state stream did not run")
    t0 = time.perf_counter()
    cam = data.camera
    # one time axis: host time in integer µs (the localization's latency search works in whole units)
    ta = arm_host_times(arm["receive_host"], arm["controller_time"], data.state_latency_s)
    # the pose history keeps strictly increasing times: each kept state later than every one before it
    keep = ta > np.maximum.accumulate(np.concatenate([[-np.inf], ta[:-1]]))
    ta, Te = ta[keep], arm["B_T_E"][keep]
    T_C = Te @ np.asarray(data.E_T_C, dtype=float)
    t_ev = _event_host_times(ev)
    order = np.argsort(t_ev, kind="stable")
    t_ev = t_ev[order]
    u = ev["u"][order].astype(np.float64)
    v = ev["v"][order].astype(np.float64)
    align = Alignment(0.0, 0.0, False, "scan.max_clock_offset_s = 0")
    if s.max_clock_offset_s > 0:
        # the first event of each pixel's burst: its lag behind the edge is the shortest (dim light)
        first = first_events(u, v, np.rint(t_ev * 1e6).astype(np.int64), tuple(cam.resolution), 6000)
        align = align_events_to_motion(t_ev[first], ta, T_C, depth_m=0.5 * (s.z_min_m + s.z_max_m),
                                       focal_px=float(cam.K[0, 0]), max_offset_s=s.max_clock_offset_s)
        if align.applied:
            t_ev = t_ev - align.offset_s
        else:
            log.warning("scan_clock_not_aligned", reason=align.reason)
    t_us = np.rint(t_ev * 1e6).astype(np.int64)
    ta_us = ta * 1e6
    inside = (t_us >= ta_us[0]) & (t_us <= ta_us[-1])
    if np.count_nonzero(inside) < s.min_events:
        raise ScanFailed(f"scan: only {np.count_nonzero(inside)} of {len(ev)} events fall within the arm "
                         f"states' time span [{ta[0]:.3f}, {ta[-1]:.3f}] s (clocks not synchronized?)")
    t_us, u, v = t_us[inside], u[inside], v[inside]
    track = PoseTrack.from_poses(ta_us, T_C)
    lcfg = localization_config(s)
    if align.applied:
        lcfg = replace(lcfg, min_event_latency=-1e6 * s.residual_latency_s)
    try:
        loc = localize_workpiece(u, v, t_us, track, cam.K, tuple(cam.resolution), lcfg)
    except LocalizationError as exc:
        raise ScanFailed(f"scan: localization failed: {exc} (events aligned to the arm's motion: "
                         f"{_align_text(align)})") from None
    B_T_W = loc.B_T_W
    # holes in the order of the plate's x axis (a stable order for the job's path planning)
    xw = [float((h.centre_B - B_T_W[:3, 3]) @ B_T_W[:3, 0]) for h in loc.holes]
    holes = []
    for i, k in enumerate(np.argsort(xw, kind="stable")):
        h = loc.holes[int(k)]
        holes.append(HoleEstimate(
            index=i, centre_B=np.asarray(h.centre_B), normal_B=np.asarray(h.normal_B), diameter_m=float(h.diameter),
            diameter_std_m=float(h.diameter_std), centre_cov_B=np.diag(np.asarray(h.centre_std) ** 2),
            B_T_h=np.asarray(h.B_T_h),
            evidence=HoleEvidence(n_events=int(h.n_events), rim_rms_m=float(h.rms), off_plane_m=float(h.off_plane),
                                  dlt_point_B=np.asarray(h.dlt_point_B))))
    centres = np.array([h.centre_B for h in holes])
    stds = np.array([np.maximum(h.centre_std_m, 1e-6) for h in holes])
    C_mean = track.C.mean(axis=0)
    x_hint = track.R[track.R.shape[0] // 2][:, 0]
    cov = _pose_covariance(centres, stds, B_T_W, C_mean, x_hint)
    plane_rms = float(np.sqrt(np.mean(loc.plane.distance(centres) ** 2)))
    tm = dict(loc.timings)
    tm["scan_total"] = time.perf_counter() - t0
    return WorkpieceModel(B_T_W=B_T_W, pose_cov=cov, holes=tuple(holes), plane_normal_B=B_T_W[:3, 2].copy(),
                          plane_rms_m=plane_rms,
                          rejected=tuple((np.asarray(r.point_B), r.reason) for r in loc.rejected),
                          n_events=int(loc.n_events), event_latency_s=float(loc.latency) * 1e-6,
                          clock={**data.clock, "event_offset_s": align.offset_s, "alignment_score": align.score,
                                 "aligned": float(align.applied)},
                          timings_s=tm, created_host=0.0)


def _event_host_times(ev: NDArray) -> NDArray[np.float64]:
    """Host seconds of the events on one straight line of their camera timestamps.

    The driver maps each batch with its clock estimate *at the time* (``t_host``); when that estimate
    moves during a scan (a lower minimum found), ``t_host`` jumps and events interleave out of order.  A
    scan lasts seconds: one offset (the median of the driver's) with the camera's own rate is as good
    as the driver's drift (≤ 0.1 ms at 30 ppm over ±3 s) and has no jump; the remaining offset is
    measured against the arm's motion (:func:`~cellctl.vision.timebase.align_events_to_motion`).
    """
    ts = ev["timestamp"].astype(np.int64)
    if ts.size == 0 or np.any(np.diff(ts) < 0) or ts[-1] == ts[0]:
        return ev["t_host"].astype(np.float64)  # no usable camera clock: the driver's mapping as is
    rel = (ts - ts[0]) * 1e-6
    c = float(np.median(ev["t_host"] - rel))
    return rel + c


def _align_text(a: Alignment) -> str:
    if not a.applied:
        return f"not applied, {a.reason}"
    return f"{1e3 * a.offset_s:+.1f} ms, correlation {a.score:.2f}"


# ------------------------------------------------------------------------------------ worker process

def _worker_localize(shm_name: str, n: int, rest: ScanData) -> WorkpieceModel:  # runs in the worker
    shm = shared_memory.SharedMemory(name=shm_name)
    try:
        ev = np.ndarray((n,), dtype=EVENT_BATCH_DTYPE, buffer=shm.buf).copy()
    finally:
        shm.close()
    return localize_scan_data(replace(rest, events=ev))


def _warm() -> int:  # loads numba's cached kernels in the worker before the first scan
    import cellctl.perception.multiview  # noqa: F401
    return 0


def _lower_priority(nice: int) -> None:  # runs in the worker: the daemon's loop gets the CPU first
    try:
        os.nice(nice)
    except OSError:
        pass


def make_executor(nice: int = 10) -> concurrent.futures.ProcessPoolExecutor:
    """A one-process pool (spawned, ``nice`` lower priority) for localizations; keep one for the
    daemon's lifetime."""
    return concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"),
                                                  initializer=_lower_priority, initargs=(nice,))


async def localize_scan(data: ScanData, executor: concurrent.futures.Executor | None = None,
                        timeout_s: float | None = None) -> WorkpieceModel:
    """:func:`localize_scan_data` in a worker process; the loop only copies the events into shared memory.

    Raises :class:`ScanFailed` (localization failed, the worker died, or ``timeout_s`` passed).
    """
    own = executor is None
    ex = make_executor() if own else executor
    timeout = data.settings.localize_timeout_s if timeout_s is None else timeout_s
    n = len(data.events)
    shm = shared_memory.SharedMemory(create=True, size=max(1, n * EVENT_BATCH_DTYPE.itemsize))
    try:
        dst = np.ndarray((n,), dtype=EVENT_BATCH_DTYPE, buffer=shm.buf)
        # copied in slices (100 k rows, 3.3 MB: about 1-2 ms of CPU each) so no step holds the loop long
        step = 100_000
        for i in range(0, n, step):
            dst[i:i + step] = data.events[i:i + step]
            await asyncio.sleep(0)
        loop = asyncio.get_running_loop()
        rest = replace(data, events=np.zeros(0, dtype=EVENT_BATCH_DTYPE))
        fut = loop.run_in_executor(ex, _worker_localize, shm.name, n, rest)
        try:
            async with asyncio.timeout(timeout):  # not wait_for (gh-86296)
                model = await fut
        except asyncio.TimeoutError:
            raise ScanFailed(f"scan: localization did not finish within {timeout:g} s") from None
        except concurrent.futures.process.BrokenProcessPool as exc:
            raise ScanFailed(f"scan: the localization worker died: {exc}") from None
        return replace(model, created_host=time.monotonic())
    finally:
        del dst
        shm.close()
        shm.unlink()
        if own:
            ex.shutdown(wait=False, cancel_futures=True)


# ------------------------------------------------------------------------------------ collection

class ScanCollector:
    """Collects the camera's events and the arm's states while the caller moves the arm.

    ``async with ScanCollector(camera, arm, ...) as scan: <move>`` then ``scan.data()``.  Stale batches
    queued in the camera before the start are skipped.  A camera fault ends the collection: ``data()``
    then raises :class:`ScanFailed` naming it.  At most ``settings.max_events`` events are kept.
    """

    def __init__(self, camera: EventCamera, arm, *, E_T_C: ArrayLike, state_latency_s: float,
                 settings: ScanSettings | None = None, kinematics=None) -> None:
        self.camera = camera
        self.arm = arm
        self.E_T_C = np.asarray(E_T_C, dtype=float)
        self.state_latency_s = float(state_latency_s)
        self.settings = settings or ScanSettings()
        self.kinematics = kinematics
        self._chunks: list[NDArray] = []
        self._n = 0
        self._samples: list[ArmSample] = []
        self._tasks: list[asyncio.Task] = []
        self._fault: BaseException | None = None
        self.dropped_events = 0
        self.skipped_stale = 0
        self.t_start = 0.0
        self.t_stop = 0.0
        self.newest_event_host = -np.inf

    async def wait_events_until(self, host_time: float, timeout_s: float) -> bool:
        """Wait until the events received cover ``host_time`` (a camera stream runs behind the arm's);
        False if ``timeout_s`` passed first or the collection faulted."""
        deadline = time.monotonic() + timeout_s
        while self.newest_event_host < host_time and self._fault is None and time.monotonic() < deadline:
            await asyncio.sleep(0.02)
        return self.newest_event_host >= host_time

    async def __aenter__(self) -> "ScanCollector":
        await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.stop()

    async def start(self) -> None:
        self.t_start = time.monotonic()
        self._tasks = [asyncio.create_task(self._events(), name="scan-events"),
                       asyncio.create_task(self._states(), name="scan-states")]

    async def stop(self) -> None:
        self.t_stop = time.monotonic()
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except asyncio.CancelledError:
                pass
            except Exception as exc:  # noqa: BLE001 - kept and raised by data()
                self._fault = self._fault or exc
        self._tasks = []

    @property
    def fault(self) -> BaseException | None:
        return self._fault

    @property
    def n_events(self) -> int:
        return self._n

    async def _events(self) -> None:
        try:
            while True:
                fault = getattr(self.camera, "fault", None)
                if fault is not None:  # a dead camera ends the scan now, not after its backlog
                    raise fault
                b = await self.camera.next_batch(timeout=1.0)
                if b is None:
                    if getattr(self.camera, "ended", False):
                        return
                    continue
                ev = b.events
                if ev["t_host"][-1] < self.t_start - self.settings.event_margin_s:
                    self.skipped_stale += len(ev)
                    continue
                room = self.settings.max_events - self._n
                if room <= 0:
                    self.dropped_events += len(ev)
                    continue
                if len(ev) > room:
                    self.dropped_events += len(ev) - room
                    ev = ev[:room]
                self._chunks.append(ev)
                self._n += len(ev)
                self.newest_event_host = max(self.newest_event_host, float(ev["t_host"][-1]))
        except CameraFault as exc:
            self._fault = exc
            log.error("scan_camera_fault", message=str(exc))

    async def _states(self) -> None:
        try:
            async for st in self.arm.states():
                self._samples.append(ArmSample.from_state(st, self.kinematics))
        except Exception as exc:  # noqa: BLE001 - the arm driver's fault ends the scan
            self._fault = self._fault or exc
            log.error("scan_arm_fault", message=str(exc))

    def data(self) -> ScanData:
        if self._fault is not None:
            raise ScanFailed(f"scan: collection ended by a fault: {self._fault}") from None
        ev = np.concatenate(self._chunks) if self._chunks else np.zeros(0, dtype=EVENT_BATCH_DTYPE)
        arm = samples_to_array(self._samples) if self._samples else np.zeros(0, dtype=ARM_SAMPLE_DTYPE)
        clock = {"offset_s": float(getattr(self.camera, "clock_offset_s", None) or 0.0),
                 "drift_ppm": float(getattr(self.camera, "clock_drift_ppm", 0.0) or 0.0)}
        return ScanData(events=ev, arm=arm, E_T_C=self.E_T_C, state_latency_s=self.state_latency_s,
                        camera=self.camera.model, settings=self.settings, clock=clock,
                        meta={"t_start": self.t_start, "t_stop": self.t_stop, "dropped_events": self.dropped_events,
                              "skipped_stale": self.skipped_stale})


async def scan_workpiece(camera: EventCamera, arm, path: Sequence[ArrayLike], *, E_T_C: ArrayLike,
                         state_latency_s: float, config: VisionConfig | None = None,
                         speed_m_s: float | None = None, executor: concurrent.futures.Executor | None = None,
                         record_dir: str | Path | None = None, kinematics=None) -> WorkpieceModel:
    """Move through ``path`` (flange poses ``B_T_E``, linear moves at the scan speed) while collecting,
    then localize the workpiece off the loop.  Raises :class:`ScanFailed` with the reason.

    ``record_dir``: also write a replay bundle there (``cellctl replay scan BUNDLE``).
    """
    cfg = config or VisionConfig()
    s = cfg.scan
    speed = s.speed_m_s if speed_m_s is None else float(speed_m_s)
    if len(path) < 1:
        raise ScanFailed("scan: the path has no poses")
    col = ScanCollector(camera, arm, E_T_C=E_T_C, state_latency_s=state_latency_s, settings=s, kinematics=kinematics)

    async def move() -> None:
        for B_T_E in path:
            await arm.move_linear(np.asarray(B_T_E, dtype=float), speed=speed, acceleration=s.acceleration_m_s2)
            if col.fault is not None:
                return
        await asyncio.sleep(s.settle_s)

    async with col:
        mover = asyncio.create_task(move(), name="scan-move")
        t_end = None
        try:
            while not mover.done():
                await asyncio.wait({mover}, timeout=0.05)
                if col.fault is not None:
                    mover.cancel()
                    break
                if time.monotonic() - col.t_start > s.timeout_s:
                    mover.cancel()
                    raise ScanFailed(f"scan: not finished within scan.timeout_s = {s.timeout_s:g} s")
        finally:
            if not mover.done():
                mover.cancel()
            try:
                await mover
            except asyncio.CancelledError:
                pass
        if col.fault is None and mover.exception() is None if mover.done() and not mover.cancelled() else False:
            t_end = time.monotonic()
            # the still arm after the motion is part of what aligns the two clocks (timebase.py)
            if not await col.wait_events_until(t_end + s.event_margin_s, s.max_camera_lag_s):
                log.warning("scan_camera_behind", lag_s=round(t_end - col.newest_event_host, 3),
                            message="the events do not cover the end of the scan motion; localizing what came")
    data = col.data()
    log.info("scan_collected", events=len(data.events), arm_states=len(data.arm),
             seconds=round(col.t_stop - col.t_start, 3), dropped=col.dropped_events)
    bundle = None
    if record_dir is not None or cfg.record_dir is not None:
        from .bundle import new_bundle_dir, write_scan_bundle
        bundle = new_bundle_dir(Path(record_dir or cfg.record_dir), "scan")
    try:
        model = await localize_scan(data, executor)
    except ScanFailed as exc:
        if bundle is not None:  # written off the loop (tens of MB, and dv's AEDAT4 writer)
            await asyncio.to_thread(write_scan_bundle, bundle, data, None, str(exc))
        raise
    if bundle is not None:
        await asyncio.to_thread(write_scan_bundle, bundle, data, model)
        log.info("scan_recorded", bundle=str(bundle))
    log.info("scan_localized", holes=len(model.holes), seconds=round(model.timings_s.get("scan_total", 0.0), 3))
    return model
