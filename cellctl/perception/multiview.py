"""Event-based multi-view workpiece localization (paper sec. 4): holes in B and the workpiece pose B_T_W.

Pipeline (``docs/emvs.md`` has the formulation and where it departs from the paper):

1. **Coarse sweep** — a DSI over the whole depth range ``[z_min, z_max]`` of a reference view at the
   scan's mean pose, voted by a subsample of the events; its semi-dense depth map (plate edges, holes,
   texture) gives the plate's plane by RANSAC.
2. **Plate-facing sweep** — a second DSI whose reference view looks along the plate normal, with depth
   planes only within ``±plate_margin`` of the plate: every event votes, each into a few planes.
3. **Candidates** — blob-shaped local maxima of its confidence map (a ring of rim rays focuses into a
   blob; a straight edge into a ridge, rejected by the Hessian test).
4. **Clusters** — the events whose rays pass through each candidate's voxel (:func:`gate_events`).
5. **Per cluster** — DLT (eqs. 10–13, :mod:`dlt`) and a rim circle fitted to the rays
   (:mod:`circle3d`); hole or not by radius, residual, angular coverage and balance.
6. **Plane** — RANSAC + SVD through the hole centres (:mod:`plane`); off-plane holes are rejected,
   the circles are refitted with the plane's normal, and ``B_T_W`` and every ``B_T_h_i`` follow.

The number of holes and their layout are not known in advance.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cellctl.perception.circle3d import RimFit, fit_rim_circle
from cellctl.perception.dlt import DltError, triangulate_rays
from cellctl.perception.emvs import DisparitySpaceImage, PoseTrack, ReferenceView, event_rays, gate_events
from cellctl.perception.plane import Plane, PlaneFitError, fit_plane_ransac, hole_frames, workpiece_frame

__all__ = ["LocalizationConfig", "LocalizationError", "LocalizedHole", "WorkpieceLocalization",
           "RejectedCandidate", "localize_workpiece"]

Array = NDArray[np.float64]


class LocalizationError(RuntimeError):
    """The scan does not determine a workpiece (no plate plane, fewer than 3 holes, bad input)."""


@dataclass(frozen=True)
class LocalizationConfig:
    """Parameters of :func:`localize_workpiece` (SI units; timestamps in the events' own unit)."""

    z_min: float = 0.25            # depth range of the coarse sweep along the mean view axis (m)
    z_max: float = 1.0
    coarse_planes: int = 48
    coarse_events: int = 150_000   # events that vote into the coarse DSI (a subsample)
    coarse_scale: float = 0.5      # coarse DSI focal length / camera focal length
    plate_margin: float = 0.02     # the fine DSI spans the plate plane ± this (m)
    plate_plane_step: float = 0.004  # spacing of the fine DSI's planes at the plate (m)
    fine_scale: float = 1.0        # fine DSI focal length / camera focal length
    max_dsi_size: int = 1200       # pixels, per side of a DSI
    pose_step: float = 500.0       # spacing of pose samples (timestamp units; µs → 0.5 ms)
    hole_diameter_min: float = 0.002
    hole_diameter_max: float = 0.014
    min_separation: float = 0.008  # two holes are at least this far apart, centre to centre (m)
    max_candidates: int = 96
    min_peak_fraction: float = 0.03  # candidate density ≥ this × the strongest blob's
    min_roundness: float = 0.2
    max_fit_events: int = 4000     # rays per cluster used in the fits (evenly subsampled)
    min_hole_events: int = 40
    min_sectors: int = 9           # of 12 angular sectors around the centre that must hold rim rays
    max_balance: float = 0.35
    max_relative_rms: float = 0.35
    plane_threshold: float = 0.003  # hole centres farther than this from the plane are outliers (m)
    pixel_noise: float = 0.7       # expected event position error (px), sets the fits' residual scale

    def __post_init__(self) -> None:
        checks = [
            ("z_min", 0 < self.z_min < self.z_max, "0 < z_min < z_max"),
            ("hole_diameter_min", 0 < self.hole_diameter_min < self.hole_diameter_max,
             "0 < hole_diameter_min < hole_diameter_max"),
            ("coarse_planes", self.coarse_planes >= 3, ">= 3"),
            ("plate_margin", self.plate_margin > 0, "> 0"),
            ("plate_plane_step", 0 < self.plate_plane_step < self.plate_margin, "0 < step < plate_margin"),
            ("pose_step", self.pose_step > 0, "> 0"),
            ("plane_threshold", self.plane_threshold > 0, "> 0"),
            ("min_sectors", 0 <= self.min_sectors <= 12, "in [0, 12]"),
        ]
        for key, ok, what in checks:
            if not ok:
                raise ValueError(f"LocalizationConfig.{key}: expected {what}, got {getattr(self, key)!r}")


@dataclass(frozen=True)
class LocalizedHole:
    """A reference hole: centre on the plate plane in B, normal (into the plate), diameter, uncertainty."""

    centre_B: Array
    normal_B: Array
    diameter: float
    diameter_std: float
    centre_std: Array   # formal 1σ of the rim fit (m), B axes
    B_T_h: Array
    dlt_point_B: Array  # the paper's estimate (eq. 13) from the same cluster, for comparison
    n_events: int
    rms: float          # robust residual of the rim fit (m)
    off_plane: float    # signed distance of the fitted centre from the plate plane (m)


@dataclass(frozen=True)
class RejectedCandidate:
    point_B: Array
    reason: str


@dataclass
class WorkpieceLocalization:
    """Result of :func:`localize_workpiece`."""

    holes: list[LocalizedHole]
    B_T_W: Array
    plane: Plane
    rejected: list[RejectedCandidate] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    n_events: int = 0


def _as_track(poses, t: NDArray, step: float) -> PoseTrack:
    if isinstance(poses, PoseTrack):
        return poses
    if callable(poses):
        return PoseTrack.from_function(poses, t[0], t[-1] if t[-1] > t[0] else t[0] + step, step)
    raise LocalizationError("poses: expected a PoseTrack or a function timestamps -> (N, 4, 4) B_T_C")


def _facing_rotation(normal: Array, x_hint: Array) -> Array:
    z = normal / np.linalg.norm(normal)
    x = x_hint - (x_hint @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _fit_cluster(C: Array, d: Array, start: Array, normal: Array, scale: float,
                 cfg: LocalizationConfig) -> tuple[RimFit | None, str]:
    try:
        fit = fit_rim_circle(C, d, start, normal, scale)
    except ValueError as exc:
        return None, f"rim fit: {exc}"
    r = fit.radius
    if not fit.converged:
        return fit, "rim fit did not converge"
    if not (0.5 * cfg.hole_diameter_min <= r <= 0.5 * cfg.hole_diameter_max):
        return fit, f"diameter {2e3 * r:.1f} mm outside [{1e3 * cfg.hole_diameter_min:.1f}, " \
                    f"{1e3 * cfg.hole_diameter_max:.1f}] mm"
    if fit.n_inliers < cfg.min_hole_events:
        return fit, f"{fit.n_inliers} rim rays < {cfg.min_hole_events}"
    if fit.sectors < cfg.min_sectors:
        return fit, f"rim rays in {fit.sectors}/12 sectors < {cfg.min_sectors} (not a closed contour)"
    if fit.balance > cfg.max_balance:
        return fit, f"rim rays unbalanced ({fit.balance:.2f} > {cfg.max_balance})"
    if fit.rms > cfg.max_relative_rms * r + scale:
        return fit, f"residual {1e3 * fit.rms:.2f} mm > {cfg.max_relative_rms} × radius + " \
                    f"{1e3 * scale:.2f} mm"
    return fit, ""


def localize_workpiece(u: ArrayLike, v: ArrayLike, t: ArrayLike,
                       poses: PoseTrack | Callable[[NDArray], ArrayLike], K: ArrayLike,
                       resolution: tuple[int, int], config: LocalizationConfig | None = None
                       ) -> WorkpieceLocalization:
    """Holes and workpiece pose from a scan's events.

    ``u, v``: undistorted event coordinates (px, float); ``t``: timestamps (sorted; any unit, µs for
    dv-processing); ``poses``: :class:`PoseTrack` or ``pose_at(t) -> (N, 4, 4)`` ``B_T_C`` in the same
    time unit; ``K``: intrinsics of the undistorted image; ``resolution``: (width, height).
    """
    cfg = config or LocalizationConfig()
    tm: dict[str, float] = {}
    t_start = time.perf_counter()
    uu = np.ascontiguousarray(u, dtype=np.float64)
    vv = np.ascontiguousarray(v, dtype=np.float64)
    tt = np.asarray(t)
    if not (uu.ndim == vv.ndim == tt.ndim == 1 and uu.size == vv.size == tt.size):
        raise LocalizationError(f"events: u, v, t must be 1-D of equal length, got {uu.shape}, {vv.shape}, "
                                f"{tt.shape}")
    if uu.size < 100:
        raise LocalizationError(f"events: {uu.size} events are too few for a localization")
    if not (np.all(np.isfinite(uu)) and np.all(np.isfinite(vv))):
        raise LocalizationError("events: u, v contain NaN or infinite values")
    if np.any(np.diff(tt) < 0):
        raise LocalizationError("events: timestamps must be sorted (non-decreasing)")
    Km = np.asarray(K, dtype=float)
    if Km.shape != (3, 3):
        raise LocalizationError(f"K: expected a 3x3 intrinsic matrix, got shape {Km.shape}")
    track = _as_track(poses, tt, cfg.pose_step)
    tm["poses"] = time.perf_counter() - t_start

    # 1. coarse sweep → plate plane
    t0 = time.perf_counter()
    view0 = ReferenceView.covering(track, Km, resolution, cfg.z_min, cfg.z_max, scale=cfg.coarse_scale,
                                   max_size=cfg.max_dsi_size // 2)
    dsi0 = DisparitySpaceImage(view0, cfg.z_min, cfg.z_max, cfg.coarse_planes)
    stride = max(1, int(np.ceil(uu.size / cfg.coarse_events)))
    dsi0.vote(uu, vv, tt, track, Km, stride=stride)
    pk0 = dsi0.peaks(blob_sigma_px=1.0, min_separation_px=2.0, min_density=0.0, min_roundness=-1.0,
                     max_peaks=600)
    if len(pk0) < 10:
        raise LocalizationError("coarse sweep: too few dense voxels to find the plate "
                                f"({len(pk0)}); is the plate within [{cfg.z_min}, {cfg.z_max}] m?")
    dens0 = np.array([p.density for p in pk0])
    strong = dens0 >= 0.2 * dens0.max()
    pts = np.array([p.point_B for p in pk0])[strong]
    z_mid = float(np.median([p.z for p in pk0]))
    tol = float(np.clip(z_mid ** 2 * (dsi0.inv_z[0] - dsi0.inv_z[1]), 0.006, 0.03))
    try:
        plate0 = fit_plane_ransac(pts, threshold=tol, iterations=300, weights=dens0[strong])
    except PlaneFitError as exc:
        raise LocalizationError(f"coarse sweep: no plate plane ({exc})") from exc
    n0 = plate0.normal if (plate0.centroid - track.C.mean(axis=0)) @ plate0.normal > 0 else -plate0.normal
    tm["coarse_dsi"] = time.perf_counter() - t0

    # 2. plate-facing sweep
    t0 = time.perf_counter()
    x_hint = track.R[track.R.shape[0] // 2][:, 0]
    B_R_R = _facing_rotation(n0, x_hint)
    C_mean = track.C.mean(axis=0)
    depth = float((plate0.centroid - C_mean) @ n0)
    if depth <= cfg.plate_margin:
        raise LocalizationError(f"coarse sweep: plate plane {depth:.3f} m from the cameras; not in front")
    zf0, zf1 = depth - cfg.plate_margin, depth + cfg.plate_margin
    n_fine = int(np.ceil(2 * cfg.plate_margin / cfg.plate_plane_step)) + 1
    view = ReferenceView.covering(track, Km, resolution, zf0, zf1, scale=cfg.fine_scale,
                                  max_size=cfg.max_dsi_size, B_R_R=B_R_R)
    dsi = DisparitySpaceImage(view, zf0, zf1, n_fine)
    dsi.vote(uu, vv, tt, track, Km)
    tm["fine_dsi"] = time.perf_counter() - t0

    # 3. candidates
    t0 = time.perf_counter()
    pitch = depth / view.f  # metres per reference pixel at the plate
    r_mid = 0.25 * (cfg.hole_diameter_min + cfg.hole_diameter_max)
    peaks = dsi.peaks(blob_sigma_px=max(1.0, 0.7 * r_mid / pitch),
                      min_separation_px=max(2.0, 0.5 * cfg.min_separation / pitch),
                      min_density=0.0, min_roundness=cfg.min_roundness, max_peaks=4 * cfg.max_candidates)
    if peaks:
        top = peaks[0].density
        peaks = [p for p in peaks if p.density >= cfg.min_peak_fraction * top][:cfg.max_candidates]
    tm["peaks"] = time.perf_counter() - t0
    if not peaks:
        raise LocalizationError("plate sweep: no blob-like dense voxels (no hole candidates)")

    # 4. clusters
    t0 = time.perf_counter()
    X = np.array([p.point_B for p in peaks])
    gate = 0.5 * cfg.hole_diameter_max + 2.0 * pitch
    gate = min(gate, 0.5 * cfg.min_separation + pitch) if cfg.min_separation > 0 else gate
    clusters = gate_events(uu, vv, tt, track, Km, dsi, X, gate)
    tm["gate"] = time.perf_counter() - t0

    # 5. fits per cluster
    t0 = time.perf_counter()
    rejected: list[RejectedCandidate] = []
    fits: list[tuple[RimFit, Array, NDArray]] = []
    scale = cfg.pixel_noise * depth / float(0.5 * (Km[0, 0] + Km[1, 1]))
    for p, idx in zip(peaks, clusters):
        if idx.size < cfg.min_hole_events:
            rejected.append(RejectedCandidate(p.point_B, f"{idx.size} rays in the cluster"))
            continue
        if idx.size > cfg.max_fit_events:
            idx = idx[np.linspace(0, idx.size - 1, cfg.max_fit_events).astype(np.int64)]
        Cr, dr = event_rays(uu[idx], vv[idx], tt[idx], track, Km)
        try:
            p_dlt = triangulate_rays(Cr, dr)
        except DltError as exc:
            rejected.append(RejectedCandidate(p.point_B, str(exc)))
            continue
        fit, why = _fit_cluster(Cr, dr, p.point_B, n0, scale, cfg)
        if why:
            rejected.append(RejectedCandidate(p.point_B if fit is None else fit.centre, why))
            continue
        fits.append((fit, p_dlt, idx))
    # duplicates: two candidates on one rim
    fits.sort(key=lambda f: -f[0].n_inliers)
    unique: list[tuple[RimFit, Array, NDArray]] = []
    for f in fits:
        if any(np.linalg.norm(f[0].centre - g[0].centre) < max(0.5 * cfg.min_separation, 2 * g[0].radius)
               for g in unique):
            rejected.append(RejectedCandidate(f[0].centre, "duplicate of a stronger hole"))
            continue
        unique.append(f)
    tm["fits"] = time.perf_counter() - t0

    # 6. plane through the centres, refit with its normal, frames
    t0 = time.perf_counter()
    if len(unique) < 3:
        raise LocalizationError(f"found {len(unique)} hole(s); the workpiece plane needs at least 3 "
                                f"({len(rejected)} candidates rejected)")
    centres = np.array([f[0].centre for f in unique])
    try:
        plane = fit_plane_ransac(centres, threshold=cfg.plane_threshold)
    except PlaneFitError as exc:
        raise LocalizationError(f"hole centres: {exc}") from exc
    n = plane.normal if (plane.centroid - C_mean) @ plane.normal > 0 else -plane.normal
    kept: list[tuple[RimFit, Array, NDArray]] = []
    for f, inl in zip(unique, plane.inliers):
        if not inl:
            rejected.append(RejectedCandidate(f[0].centre, f"off the plate plane by "
                                              f"{1e3 * plane.distance(f[0].centre)[0]:.1f} mm"))
            continue
        idx = f[2]
        Cr, dr = event_rays(uu[idx], vv[idx], tt[idx], track, Km)
        fit2, why = _fit_cluster(Cr, dr, f[0].centre, n, scale, cfg)
        kept.append((fit2 if fit2 is not None and not why else f[0], f[1], idx))
    if len(kept) < 3:
        raise LocalizationError(f"{len(kept)} holes on the plate plane; at least 3 are needed")
    centres = np.array([k[0].centre for k in kept])
    try:
        plane = fit_plane_ransac(centres, threshold=cfg.plane_threshold)
    except PlaneFitError as exc:
        raise LocalizationError(f"hole centres: {exc}") from exc
    B_T_W = workpiece_frame(plane, centres, C_mean, x_hint)
    n = B_T_W[:3, 2]
    on_plane = plane.project(centres)
    frames = hole_frames(B_T_W, on_plane)
    holes = []
    for k, (f, p_dlt, idx) in enumerate(kept):
        holes.append(LocalizedHole(
            centre_B=on_plane[k], normal_B=n.copy(), diameter=2 * f.radius, diameter_std=2 * f.radius_std,
            centre_std=f.centre_std, B_T_h=frames[k], dlt_point_B=p_dlt, n_events=int(idx.size),
            rms=f.rms, off_plane=float(plane.distance(f.centre)[0])))
    tm["plane"] = time.perf_counter() - t0
    tm["total"] = time.perf_counter() - t_start
    return WorkpieceLocalization(holes=holes, B_T_W=B_T_W, plane=plane, rejected=rejected, timings=tm,
                                 n_events=int(uu.size))
