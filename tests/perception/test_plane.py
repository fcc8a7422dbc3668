"""Plane fit with outlier rejection (RANSAC + SVD) and the workpiece / hole frames."""

import numpy as np
import pytest

from cellctl.perception.plane import (PlaneFitError, fit_plane_ransac, fit_plane_svd, fit_planes_sequential,
                                      hole_frames, workpiece_frame)

N_TRUE = np.array([0.1, -0.2, 0.97]) / np.linalg.norm([0.1, -0.2, 0.97])


def _plane_points(n, seed=0, noise=0.0002):
    rng = np.random.default_rng(seed)
    a = np.cross(N_TRUE, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(N_TRUE, a)
    s = rng.uniform(-0.15, 0.15, (n, 2))
    o = np.array([0.6, 0.1, 0.2])
    return o + s[:, :1] * a + s[:, 1:] * b + rng.normal(0, noise, (n, 1)) * N_TRUE


def _angle(n1, n2):
    return np.degrees(np.arccos(min(1.0, abs(float(n1 @ n2)))))


def test_svd_fit_of_exact_points():
    P = _plane_points(20, noise=0.0)
    pl = fit_plane_svd(P)
    assert _angle(pl.normal, N_TRUE) < 1e-6
    assert np.abs(pl.distance(P)).max() < 1e-12


def test_ransac_with_30_percent_outliers():
    inl = _plane_points(70, seed=1)
    rng = np.random.default_rng(2)
    out = inl[:30] + rng.choice([-1, 1], (30, 1)) * rng.uniform(0.01, 0.05, (30, 1)) * N_TRUE \
        + rng.normal(0, 0.01, (30, 3))
    P = np.concatenate([inl, out])
    pl = fit_plane_ransac(P, threshold=0.002, iterations=300, seed=0)
    assert _angle(pl.normal, N_TRUE) < 0.2
    off_plane = np.abs((out - inl.mean(axis=0)) @ N_TRUE) > 0.002
    assert pl.inliers[:70].all()
    assert not pl.inliers[70:][off_plane].any()
    assert pl.rms < 0.0005
    # a plain SVD fit through everything is visibly worse: the rejection matters
    assert _angle(fit_plane_svd(P).normal, N_TRUE) > 5 * _angle(pl.normal, N_TRUE)


def test_ransac_restricted_to_a_cone_of_normals():
    P = np.concatenate([_plane_points(40, seed=3), _plane_points(60, seed=4) @ np.array(
        [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], dtype=float)])  # a bigger, steep plane
    pl = fit_plane_ransac(P, 0.002, 300, axis=N_TRUE, max_angle_deg=30)
    assert _angle(pl.normal, N_TRUE) < 0.5
    with pytest.raises(PlaneFitError, match="within"):
        fit_plane_ransac(P[40:], 0.002, 100, axis=[0, 0, 1], max_angle_deg=1e-3)


def test_sequential_ransac_finds_two_parallel_planes():
    a = _plane_points(60, seed=5)
    b = _plane_points(40, seed=6) + 0.1 * N_TRUE
    planes = fit_planes_sequential(np.concatenate([a, b]), threshold=0.003, max_planes=3, min_points=10)
    assert len(planes) == 2
    offs = sorted(float(pl.centroid @ N_TRUE) for pl, _ in planes)
    assert abs(abs(offs[1] - offs[0]) - 0.1) < 0.002


def test_too_few_or_collinear_points_are_refused():
    with pytest.raises(PlaneFitError, match="at least 3"):
        fit_plane_svd(np.zeros((2, 3)))
    with pytest.raises(PlaneFitError, match="collinear"):
        fit_plane_svd(np.outer(np.linspace(0, 1, 5), [1.0, 2.0, 3.0]))
    with pytest.raises(PlaneFitError, match=r"\(N, 3\)"):
        fit_plane_ransac(np.zeros((5, 2)), 0.01)
    with pytest.raises(PlaneFitError, match="threshold"):
        fit_plane_ransac(np.zeros((5, 3)), 0.0)


def test_workpiece_frame_axes():
    # holes spread mostly along a direction in the plane: x must follow it, z must point away from the camera
    pl_pts = _plane_points(200, seed=7, noise=0.0)
    pl = fit_plane_svd(pl_pts)
    a = np.cross(N_TRUE, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(N_TRUE, a)
    o = pl_pts.mean(axis=0)
    centres = o + np.outer([-0.2, -0.1, 0.0, 0.1, 0.2], a) + np.outer([0.01, -0.01, 0.0, 0.01, -0.01], b)
    camera = o - 0.5 * N_TRUE
    T = workpiece_frame(pl, centres, camera, camera_x_axis=a)
    R = T[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
    assert T[:3, 2] @ N_TRUE > 0.9999  # z into the plate (away from the camera)
    assert T[:3, 0] @ a > 0.999  # x along the principal axis, signed like the camera's x
    assert np.linalg.norm(T[:3, 3] - centres.mean(axis=0)) < 1e-9
    T_flip = workpiece_frame(pl, centres, camera, camera_x_axis=-a)
    assert T_flip[:3, 0] @ a < -0.999
    H = hole_frames(T, centres)
    assert H.shape == (5, 4, 4)
    assert np.allclose(H[:, :3, :3], R) and np.allclose(H[:, :3, 3], centres)
