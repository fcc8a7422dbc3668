"""The simulated DAVIS346: realism against the real recording, the pixel model, APS frames, ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from .conftest import REAL_RECORDING, straight_traj

from fakes.davis.offline import Recording, simulate
from fakes.davis.scene import Hole, Lighting, Plate, Scene
from fakes.davis.sensor import SensorParams
from fakes.davis.stats import noise_stats

DAYLIGHT_LUX = 10_000.0


@pytest.fixture(scope="module")
def real_stats():
    import dv_processing as dv

    r = dv.io.MonoCameraRecording(str(REAL_RECORDING))
    ev = []
    while (b := r.getNextEventBatch()) is not None:
        ev.append(b.numpy())
    return noise_stats(np.concatenate(ev))


def _within_factor_2(sim: float, real: float) -> bool:
    return real / 2 <= sim <= real * 2


def test_static_daylight_background_activity_matches_real_davis(camera_model, real_stats):
    scene = Scene(plate=Plate(holes=[Hole(0.0, 0.0, 0.0048)]), lighting=Lighting(DAYLIGHT_LUX))
    rec = simulate(scene, camera_model, straight_traj(0.5), duration=2.36, seed=3)
    sim = noise_stats(rec.events)
    assert sim.quiet_pixel_fraction == 1.0  # static: every block is background
    assert _within_factor_2(sim.background_hz_per_px, real_stats.background_hz_per_px), (sim, real_stats)
    assert abs(sim.background_on_fraction - real_stats.background_on_fraction) < 0.1


def test_refractory_statistics_match_real_davis(camera_model, real_stats):
    """Same-pixel intervals need activity: the daylight scene seen by a camera swaying ±5 cm at 0.5 m."""

    def sway(t):
        T = straight_traj(0.5)(t)
        T[:, 0, 3] = 0.05 * np.sin(2 * np.pi * np.asarray(t))
        return T

    scene = Scene(plate=Plate(holes=[Hole(0.0, 0.0, 0.0048)]), lighting=Lighting(DAYLIGHT_LUX))
    sim = noise_stats(simulate(scene, camera_model, sway, duration=1.0, seed=3).events)
    assert _within_factor_2(sim.same_polarity_min_us, real_stats.same_polarity_min_us), (sim, real_stats)
    assert _within_factor_2(sim.same_polarity_p1_us, real_stats.same_polarity_p1_us), (sim, real_stats)
    assert _within_factor_2(sim.opposite_polarity_p1_us, real_stats.opposite_polarity_p1_us), (sim, real_stats)


def test_hole_edges_fire_off_in_front_on_behind(camera_model):
    # a thin sheet: no bore wall in view, the rim is a clean plate (0.6) / table (0.35) edge
    scene = Scene(plate=Plate(texture=0.0, thickness=0.0003, holes=[Hole(0.0, 0.0, 0.0048)]), background="plain",
                  lighting=Lighting(400.0))
    rec = simulate(scene, camera_model, straight_traj(0.075, vx=0.05, x0=0.0), duration=0.1, seed=1)
    e = rec.events
    h = rec.holes_px(e["timestamp"])[:, 0]
    d = np.hypot(e["x"] - h[:, 0], e["y"] - h[:, 1])
    edge = np.abs(d - h[:, 2]) < 2.0
    assert edge.mean() > 0.8  # a texture-free plate: nearly every event is on the hole's rim
    # the camera moves +x, so the hole moves -u: its left rim is a plate→bore (darker) edge → OFF
    left = edge & (e["x"] < h[:, 0] - 0.5 * h[:, 2])
    right = edge & (e["x"] > h[:, 0] + 0.5 * h[:, 2])
    assert (e["polarity"][left] == 0).mean() > 0.9
    assert (e["polarity"][right] == 1).mean() > 0.9
    assert np.all(np.diff(e["timestamp"]) >= 0)


def test_darkness_slows_the_pixels_and_adds_shot_noise(camera_model):
    scene_args = dict(plate=Plate(texture=0.0, holes=[Hole(0.0, 0.0, 0.0048)]))
    traj = straight_traj(0.075, vx=0.05, x0=0.0)
    bright = simulate(Scene(lighting=Lighting(1000.0), **scene_args), camera_model, traj, duration=0.1, seed=1)
    dark = simulate(Scene(lighting=Lighting(2.0), **scene_args), camera_model, traj, duration=0.1, seed=1)

    def rim_lag(rec):
        e = rec.events
        h = rec.holes_px(e["timestamp"])[:, 0]
        rim = np.abs(np.hypot(e["x"] - h[:, 0], e["y"] - h[:, 1]) - h[:, 2]) < 3.0
        off = rim & (e["x"] < h[:, 0])  # leading rim: events trail the true rim (to its right) when slow
        return float(np.median(e["x"][off] - (h[off, 0] - np.sqrt(np.maximum(h[off, 2] ** 2 - (e["y"][off] - h[off, 1]) ** 2, 0)))))

    def off_rim(rec):
        e = rec.events
        h = rec.holes_px(e["timestamp"])[:, 0]
        return int((np.hypot(e["x"] - h[:, 0], e["y"] - h[:, 1]) > h[:, 2] + 6).sum())

    assert rim_lag(dark) > rim_lag(bright) + 0.5  # lower bandwidth in the dark: events lag the edge
    assert off_rim(dark) > 10 * max(off_rim(bright), 1)  # shot noise away from the rim


def test_aps_frames_blur_with_speed_and_darken_in_low_light(camera_model):
    scene = Scene(plate=Plate(texture=0.0, holes=[Hole(0.0, 0.0, 0.0048)]), lighting=Lighting(400.0))

    def sharpness(rec):
        img = rec.frames[1].image.astype(float)
        return float(np.abs(np.diff(img, axis=1)).max())

    slow = simulate(scene, camera_model, straight_traj(0.075, vx=0.0), duration=0.1, aps_rate_hz=25.0, seed=1)
    fast = simulate(scene, camera_model, straight_traj(0.075, vx=0.2, x0=-0.01), duration=0.1, aps_rate_hz=25.0,
                    aps_exposure_s=0.01, seed=1)
    assert len(slow.frames) == 3 and slow.frames[0].image.shape == (260, 346)
    assert sharpness(fast) < 0.5 * sharpness(slow)
    dim = simulate(Scene(plate=scene.plate, lighting=Lighting(5.0)), camera_model, straight_traj(0.075),
                   duration=0.1, aps_rate_hz=25.0, seed=1)
    assert dim.frames[0].exposure_us > slow.frames[0].exposure_us  # auto exposure grows in the dark
    assert dim.frames[0].image.mean() < 0.5 * slow.frames[0].image.mean()


def test_ground_truth_and_save_load_roundtrip(camera_model, tmp_path):
    scene = Scene(plate=Plate(holes=[Hole(0.0, 0.0, 0.0048), Hole(0.01, 0.005, 0.003)]))
    traj = straight_traj(0.075, vx=0.1, x0=-0.005)
    rec = simulate(scene, camera_model, traj, duration=0.05, aps_rate_hz=50.0, seed=9)
    t = rec.events["timestamp"][::97]
    P = rec.pose_at(t)
    assert P.shape == (len(t), 4, 4)
    true = traj((t - rec.camera_epoch_us) / 1e6)
    assert np.abs(P - true).max() < 1e-9  # linear trajectory: interpolation is exact
    h = rec.holes_px(t)
    assert h.shape == (len(t), 2, 3)
    x_cam = true[:, 0, 3]
    assert np.allclose(h[:, 0, 0], 173.0 + 320.0 * (0.0 - x_cam) / 0.075)
    assert np.allclose(h[:, 1, 2], 320.0 * 0.0015 / 0.075)
    p = tmp_path / "rec.aedat4"
    rec.save(p)
    back = Recording.load(p)
    assert np.array_equal(back.events["timestamp"], rec.events["timestamp"])
    assert np.array_equal(back.events["x"], rec.events["x"])
    assert len(back.frames) == len(rec.frames) and np.array_equal(back.frames[0].image, rec.frames[0].image)
    assert np.allclose(back.holes_px(t), h)
    assert rec.camera_epoch_us != 0 and rec.events["timestamp"][0] >= rec.camera_epoch_us


def test_same_seed_same_events_and_clear_errors(camera_model):
    scene = Scene(plate=Plate(holes=[Hole(0.0, 0.0, 0.0048)]))
    a = simulate(scene, camera_model, straight_traj(0.075, vx=0.05), duration=0.03, seed=5)
    b = simulate(scene, camera_model, straight_traj(0.075, vx=0.05), duration=0.03, seed=5)
    assert np.array_equal(a.events, b.events)
    with pytest.raises(ValueError, match="duration"):
        simulate(scene, camera_model, straight_traj(0.075), duration=0.0)
    with pytest.raises(ValueError, match=r"trajectory\(t\) must return poses of shape"):
        simulate(scene, camera_model, lambda t: np.eye(4), duration=0.01)
    with pytest.raises(ValueError, match="Plate.holes\\[0\\].diameter"):
        Plate(holes=[Hole(0, 0, -1.0)])
    with pytest.raises(ValueError, match="SensorParams.refractory_s"):
        SensorParams(refractory_s=-1)


def test_adaptive_steps_follow_image_speed(camera_model):
    from fakes.davis.simulator import EventSimulator

    scene = Scene(plate=Plate(holes=[Hole(0.0, 0.0, 0.0048)]))
    slow = EventSimulator(scene, camera_model, straight_traj(0.075, vx=0.025))
    fast = EventSimulator(scene, camera_model, straight_traj(0.075, vx=0.2))
    slow.advance(0.05)
    fast.advance(0.05)
    # 200 mm/s at 75 mm is 853 px/s: at most 2 px per step → >= 21 steps in 50 ms; 25 mm/s needs far fewer
    assert fast.n_render_steps >= 21
    assert slow.n_render_steps <= 0.05 / slow.steps.max_step_s + 2  # bounded by the longest step
    dts = np.diff(fast.step_times[2:])
    assert np.all(dts * 853.3 <= 2.0 + 1e-6)


def test_region_of_interest_simulates_the_same_events_inside_it(camera_model):
    from fakes.davis.simulator import StepConfig

    scene = Scene(plate=Plate(holes=[Hole(0.0, 0.0, 0.0048)]), lighting=Lighting(400.0))
    traj = straight_traj(0.075, vx=0.05, x0=-0.002)
    roi = (133, 90, 213, 170)
    full = simulate(scene, camera_model, traj, duration=0.05, seed=1)
    part = simulate(scene, camera_model, traj, duration=0.05, seed=1, steps=StepConfig(roi=roi))
    e = full.events
    inside = (e["x"] >= 133) & (e["x"] < 213) & (e["y"] >= 90) & (e["y"] < 170)
    p = part.events
    assert ((p["x"] >= 133) & (p["x"] < 213) & (p["y"] >= 90) & (p["y"] < 170)).all()
    assert abs(len(p) - inside.sum()) <= 0.02 * inside.sum() + 5  # the same pixels fire (noise differs)
    with pytest.raises(ValueError, match=r"StepConfig.roi"):
        simulate(scene, camera_model, traj, duration=0.01, steps=StepConfig(roi=(0, 0, 400, 10)))
