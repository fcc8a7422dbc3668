"""Multi-view workpiece localization end to end: synthetic scans and a scan of the event simulator."""

import numpy as np
import pytest

from cellctl.perception.emvs import PoseTrack
from cellctl.perception.multiview import LocalizationConfig, LocalizationError, localize_workpiece

from _scan_synth import K_DAVIS, RES_DAVIS, CircleScan, SynthScene, plate_pose, synth_events

HOLES_W = np.array([[-0.08, -0.05], [0.0, -0.06], [0.09, -0.04], [-0.04, 0.05], [0.06, 0.05]])
CFG = LocalizationConfig(hole_diameter_min=0.0035, hole_diameter_max=0.0075)


def _match(res, truth_B, radius=0.005):
    est = np.array([h.centre_B for h in res.holes])
    d = np.linalg.norm(est[:, None] - truth_B[None], axis=2)
    return d.min(axis=0), d.min(axis=1)  # per true hole, per estimate


@pytest.fixture(scope="module")
def synthetic_scan():
    W = plate_pose(centre=(0.6, 0.1, 0.2), tilt_deg=10.0, yaw_deg=15.0)
    scene = SynthScene(W, HOLES_W, size=(0.3, 0.2), n_speckles=40, speckle_diameter=0.002, speckle_gain=0.5)
    traj = CircleScan(W, standoff=0.5, radius=0.08, v_max=0.5, ramp=0.1)
    ev = synth_events(scene, traj, dt_us=500.0, events_per_px=1.5, noise_rate_hz=50_000, seed=4)
    track = PoseTrack.from_function(traj, 0, int(ev["duration_us"]), 500.0)
    return W, ev, track


def test_synthetic_plate_with_five_holes_gives_all_five_within_1_mm_and_no_other(synthetic_scan):
    W, ev, track = synthetic_scan
    res = localize_workpiece(ev["u"], ev["v"], ev["t"], track, K_DAVIS, RES_DAVIS, CFG)
    per_true, per_est = _match(res, ev["holes_B"])
    assert len(res.holes) == 5, [r.reason for r in res.rejected[:10]]
    assert per_true.max() < 0.001, per_true
    assert per_est.max() < 0.001  # no spurious hole
    # workpiece frame: z into the plate, x along the principal axis of the true layout
    assert res.B_T_W[:3, 2] @ W[:3, 2] > np.cos(np.radians(0.5))
    q = (ev["holes_B"] - ev["holes_B"].mean(axis=0)) @ W[:3, :2]
    axis_W = np.linalg.svd(q, full_matrices=False)[2][0]
    assert abs(res.B_T_W[:3, 0] @ (W[:3, :2] @ axis_W)) > np.cos(np.radians(2.0))
    for h in res.holes:
        assert np.allclose(h.B_T_h[:3, :3], res.B_T_W[:3, :3]) and np.allclose(h.B_T_h[:3, 3], h.centre_B)
        # (this generator's rounding of a 1.5 px rim to integer pixels inflates the radius; the
        # simulator test below holds the diameter to 0.5 mm)
        assert abs(h.diameter - 0.0048) < 0.0012
        assert np.all(h.centre_std < 0.0005)
    # the speckles (2 mm) and the plate's outline were seen and rejected, not silently absent
    assert any("diameter" in r.reason for r in res.rejected)


def test_holes_are_found_from_a_pose_function_too(synthetic_scan):
    W, ev, track = synthetic_scan
    res = localize_workpiece(ev["u"], ev["v"], ev["t"], track.poses, K_DAVIS, RES_DAVIS, CFG)
    per_true, per_est = _match(res, ev["holes_B"])
    assert len(res.holes) == 5 and per_true.max() < 0.001


def test_simulated_scan_of_a_plate_with_five_holes():
    """The camera engineer's simulator (fakes/davis): photometry, noise, table behind the plate."""
    from fakes.davis.offline import SimCamera, simulate
    from fakes.davis.scene import Hole, Lighting, Plate, Scene

    W = plate_pose(centre=(0.62, 0.08, 0.15), tilt_deg=12.0, yaw_deg=-25.0)
    scene = Scene(plate=Plate(B_T_W=W, holes=[Hole(x, y, 0.0048) for x, y in HOLES_W]),
                  lighting=Lighting(lux=400.0))
    traj = CircleScan(W, standoff=0.5, radius=0.08, v_max=0.5, ramp=0.1)
    rec = simulate(scene, SimCamera(K=K_DAVIS, resolution=RES_DAVIS), lambda t: traj(np.asarray(t) * 1e6),
                   duration=traj.duration_s, seed=3)
    track = PoseTrack.from_poses(rec.gt_t_us, rec.gt_B_T_C)
    ev = rec.events
    res = localize_workpiece(ev["x"].astype(float), ev["y"].astype(float), ev["timestamp"], track, rec.K,
                             rec.resolution, CFG)
    truth = np.c_[rec.holes_W[:, :2], np.zeros(5)] @ W[:3, :3].T + W[:3, 3]
    per_true, per_est = _match(res, truth)
    assert len(res.holes) == 5, [r.reason for r in res.rejected[:10]]
    assert per_true.max() < 0.001 and per_est.max() < 0.001, (per_true, per_est)
    assert res.B_T_W[:3, 2] @ W[:3, 2] > np.cos(np.radians(0.5))
    assert all(abs(h.diameter - 0.0048) < 0.0005 for h in res.holes), [h.diameter for h in res.holes]


def test_a_plate_without_holes_is_an_error_not_a_guess(synthetic_scan):
    W, _, track = synthetic_scan
    scene = SynthScene(W, np.zeros((0, 2)), size=(0.3, 0.2), n_speckles=20)
    traj = CircleScan(W, standoff=0.5, radius=0.08, v_max=0.5, ramp=0.1)
    ev = synth_events(scene, traj, dt_us=1000.0, events_per_px=1.0, noise_rate_hz=20_000, seed=5)
    with pytest.raises(LocalizationError, match=r"found \d hole"):
        localize_workpiece(ev["u"], ev["v"], ev["t"], track, K_DAVIS, RES_DAVIS, CFG)


def test_bad_input_gets_a_clear_error(synthetic_scan):
    _, ev, track = synthetic_scan
    u, v, t = ev["u"][:5000], ev["v"][:5000], ev["t"][:5000]
    with pytest.raises(LocalizationError, match="equal length"):
        localize_workpiece(u, v[:-1], t, track, K_DAVIS, RES_DAVIS)
    with pytest.raises(LocalizationError, match="sorted"):
        localize_workpiece(u, v, t[::-1], track, K_DAVIS, RES_DAVIS)
    with pytest.raises(LocalizationError, match="NaN"):
        localize_workpiece(np.r_[np.nan, u[1:]], v, t, track, K_DAVIS, RES_DAVIS)
    with pytest.raises(LocalizationError, match="3x3"):
        localize_workpiece(u, v, t, track, np.eye(4), RES_DAVIS)
    with pytest.raises(LocalizationError, match="too few"):
        localize_workpiece(u[:10], v[:10], t[:10], track, K_DAVIS, RES_DAVIS)
    with pytest.raises(LocalizationError, match="PoseTrack or a function"):
        localize_workpiece(u, v, t, "poses", K_DAVIS, RES_DAVIS)
    with pytest.raises(ValueError, match=r"LocalizationConfig\.z_min"):
        LocalizationConfig(z_min=0.9, z_max=0.5)
    with pytest.raises(ValueError, match=r"LocalizationConfig\.hole_diameter_min"):
        LocalizationConfig(hole_diameter_min=0.01, hole_diameter_max=0.005)
