"""Plane fit through the hole centres and the workpiece frame (paper sec. 4, last paragraph).

The paper assumes only that the workpiece is flat: a plane through the estimated hole positions gives
its orientation, and the fit removes outliers.  Here: RANSAC on minimal 3-point samples, then a total
least-squares (SVD) refit on the inliers.  The workpiece frame ``B_T_W`` then has

* z along the plane normal, pointing away from the camera (the drilling direction, into the plate);
* x along the principal axis of the hole layout (largest spread of the centres in the plane), signed so
  that it points the way the scan's mean camera x axis does (a layout has no intrinsic sign);
* origin at the centroid of the hole centres, projected onto the plane.

Each hole frame ``B_T_h_i`` has the orientation of W and its origin at the hole's centre on the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Plane", "PlaneFitError", "fit_plane_svd", "fit_plane_ransac", "fit_planes_sequential",
           "workpiece_frame", "hole_frames"]

Array = NDArray[np.float64]


class PlaneFitError(ValueError):
    """Too few or degenerate (collinear) points for a plane."""


@dataclass(frozen=True)
class Plane:
    """``n · x = offset`` with unit normal ``n``; ``centroid`` of the points it was fitted to."""

    normal: Array
    offset: float
    centroid: Array
    inliers: NDArray[np.bool_]
    rms: float

    def distance(self, points: ArrayLike) -> Array:
        """Signed distances of points (N, 3) from the plane."""
        return np.atleast_2d(np.asarray(points, dtype=float)) @ self.normal - self.offset

    def project(self, points: ArrayLike) -> Array:
        """Orthogonal projection of points (N, 3) onto the plane."""
        P = np.atleast_2d(np.asarray(points, dtype=float))
        return P - np.outer(self.distance(P), self.normal)


def fit_plane_svd(points: ArrayLike, weights: ArrayLike | None = None) -> Plane:
    """Total least-squares plane through ≥ 3 non-collinear points (smallest singular vector)."""
    P = np.atleast_2d(np.asarray(points, dtype=float))
    if P.ndim != 2 or P.shape[1] != 3:
        raise PlaneFitError(f"plane fit: points must be (N, 3), got {P.shape}")
    if P.shape[0] < 3:
        raise PlaneFitError(f"plane fit: at least 3 points are needed, got {P.shape[0]}")
    w = np.ones(P.shape[0]) if weights is None else np.asarray(weights, dtype=float)
    c = (w[:, None] * P).sum(axis=0) / w.sum()
    _, s, Vt = np.linalg.svd(np.sqrt(w)[:, None] * (P - c), full_matrices=False)
    if s[1] <= 1e-9 * max(s[0], 1e-300):
        raise PlaneFitError("plane fit: the points are collinear (or coincident)")
    n = Vt[2]
    d = P @ n - c @ n
    return Plane(normal=n, offset=float(c @ n), centroid=c, inliers=np.ones(P.shape[0], bool),
                 rms=float(np.sqrt(np.mean(d * d))))


def fit_plane_ransac(points: ArrayLike, threshold: float, iterations: int = 200, seed: int = 0,
                     weights: ArrayLike | None = None, axis: ArrayLike | None = None,
                     max_angle_deg: float = 90.0) -> Plane:
    """RANSAC (3-point samples, inlier if ``|distance| < threshold`` m) then an SVD refit on the inliers.

    The sample with the most inliers (or the largest inlier weight) wins (ties: smaller inlier
    residual); the refit is iterated on the refit's own inliers.  With ``axis``, only planes whose
    normal is within ``max_angle_deg`` of it (either sign) are considered.
    """
    P = np.atleast_2d(np.asarray(points, dtype=float))
    if P.ndim != 2 or P.shape[1] != 3:
        raise PlaneFitError(f"plane fit: points must be (N, 3), got {P.shape}")
    n_pts = P.shape[0]
    if n_pts < 3:
        raise PlaneFitError(f"plane fit: at least 3 points are needed, got {n_pts}")
    if not threshold > 0:
        raise PlaneFitError(f"plane fit: the inlier threshold must be > 0 m, got {threshold}")
    rng = np.random.default_rng(seed)
    if n_pts <= 12:
        from itertools import combinations
        samples = np.array(list(combinations(range(n_pts), 3)))
    else:
        samples = np.array([rng.choice(n_pts, 3, replace=False) for _ in range(iterations)])
    a, b, c = P[samples[:, 0]], P[samples[:, 1]], P[samples[:, 2]]
    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1)
    ok = ln > 1e-12
    if not np.any(ok):
        raise PlaneFitError("plane fit: all points are collinear")
    nrm = nrm[ok] / ln[ok, None]
    a_ok = a[ok]
    if axis is not None:
        ax = np.asarray(axis, dtype=float)
        ax = ax / np.linalg.norm(ax)
        in_cone = np.abs(nrm @ ax) >= np.cos(np.radians(max_angle_deg))
        if not np.any(in_cone):
            raise PlaneFitError(f"plane fit: no plane within {max_angle_deg} deg of the expected normal")
        nrm, a_ok = nrm[in_cone], a_ok[in_cone]
    off = np.einsum("ij,ij->i", nrm, a_ok)
    dist = np.abs(P @ nrm.T - off)  # (N, S)
    inl = dist < threshold
    w = None if weights is None else np.asarray(weights, dtype=float)
    wv = np.ones(n_pts) if w is None else w
    score = (wv[:, None] * inl).sum(axis=0) - 1e-3 * np.where(inl, dist, 0).sum(axis=0) / threshold
    best = int(np.argmax(score))
    mask = inl[:, best]
    for _ in range(2):
        if mask.sum() < 3:
            break
        pl = fit_plane_svd(P[mask], None if w is None else w[mask])
        new_mask = np.abs(P @ pl.normal - pl.offset) < threshold
        if new_mask.sum() < 3 or np.array_equal(new_mask, mask):
            mask = new_mask if new_mask.sum() >= 3 else mask
            break
        mask = new_mask
    pl = fit_plane_svd(P[mask], None if w is None else w[mask])
    d = P[mask] @ pl.normal - pl.offset
    return Plane(normal=pl.normal, offset=pl.offset, centroid=pl.centroid, inliers=mask,
                 rms=float(np.sqrt(np.mean(d * d))))


def fit_planes_sequential(points: ArrayLike, threshold: float, max_planes: int = 3, min_points: int = 10,
                          iterations: int = 200, seed: int = 0, weights: ArrayLike | None = None,
                          axis: ArrayLike | None = None,
                          max_angle_deg: float = 90.0) -> list[tuple[Plane, NDArray[np.int64]]]:
    """Sequential RANSAC: the dominant plane, then the dominant plane of what is left, and so on.

    Returns ``(plane, indices of its inliers in points)`` for up to ``max_planes`` planes that each hold
    at least ``min_points`` points.
    """
    P = np.atleast_2d(np.asarray(points, dtype=float))
    w = None if weights is None else np.asarray(weights, dtype=float)
    left = np.arange(P.shape[0])
    out: list[tuple[Plane, NDArray[np.int64]]] = []
    for k in range(max_planes):
        if left.size < max(3, min_points):
            break
        try:
            pl = fit_plane_ransac(P[left], threshold, iterations, seed + k, None if w is None else w[left],
                                  axis=axis, max_angle_deg=max_angle_deg)
        except PlaneFitError:
            break
        if pl.inliers.sum() < min_points:
            break
        out.append((pl, left[pl.inliers]))
        left = left[~pl.inliers]
    return out


def workpiece_frame(plane: Plane, centres: ArrayLike, camera_centre: ArrayLike,
                    camera_x_axis: ArrayLike) -> Array:
    """``B_T_W`` from the fitted plane and the hole centres in B (module docstring for the axes)."""
    P = plane.project(np.atleast_2d(np.asarray(centres, dtype=float)))
    n = plane.normal.copy()
    if (P.mean(axis=0) - np.asarray(camera_centre, dtype=float)) @ n < 0:
        n = -n  # z into the plate: away from the camera
    o = P.mean(axis=0)
    Q = P - o
    M = Q - np.outer(Q @ n, n)
    if P.shape[0] >= 2 and np.linalg.norm(M) > 1e-9:
        _, _, Vt = np.linalg.svd(M, full_matrices=False)
        x = Vt[0] - (Vt[0] @ n) * n
    else:
        x = np.asarray(camera_x_axis, dtype=float) - (np.asarray(camera_x_axis, dtype=float) @ n) * n
    x /= np.linalg.norm(x)
    if x @ np.asarray(camera_x_axis, dtype=float) < 0:
        x = -x
    y = np.cross(n, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, n, o
    return T


def hole_frames(B_T_W: ArrayLike, centres_on_plane: ArrayLike) -> Array:
    """``B_T_h_i`` (N, 4, 4): W's orientation at each hole centre."""
    W = np.asarray(B_T_W, dtype=float)
    P = np.atleast_2d(np.asarray(centres_on_plane, dtype=float))
    T = np.repeat(W[None], P.shape[0], axis=0)
    T[:, :3, 3] = P
    return T
