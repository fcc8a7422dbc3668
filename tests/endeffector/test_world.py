"""The end-effector fakes' world: tool placement geometry and the true flange pose from the fake arm."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from fakes.drill.world import load_world

from .conftest import ROOT, start_fake, stop_fake, wait_until
from fakes.ur.addresses import free_loopback_host as _free_host


def test_place_at_hole_puts_the_mandrel_axis_where_asked(world_file):
    w = load_world(world_file)
    w.tool.place_at_hole(w.workpiece, 1, (0.0002, -0.0001), standoff_m=0.003)
    hit = w.tool.axis_hit(w.workpiece, "S")
    assert (hit.x, hit.y) == pytest.approx((0.05 + 0.0002, 0.02 - 0.0001), abs=1e-12)
    assert hit.distance == pytest.approx(0.003) and hit.cos_tilt == pytest.approx(1.0)
    i, e = hit.nearest_hole(w.workpiece)
    assert i == 1 and e == pytest.approx(np.hypot(0.0002, 0.0001))
    # the drill tip sits 8.5 mm along x of the flange: over the +x nutplate position
    d = w.tool.axis_hit(w.workpiece, "D")
    assert (d.x, d.y) == pytest.approx((0.05 + 0.0085 + 0.0002, 0.02 - 0.0001), abs=1e-9)


def test_bad_world_file_names_the_key(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text("plate: {B_T_W: {rotation: [0, 0, 0]}}\n")
    with pytest.raises(ValueError, match=r"plate\.B_T_W: expected \{translation"):
        load_world(p)


def test_drill_fake_follows_the_true_flange_pose_of_the_fake_arm(world_file):
    from fakes.ur.hooks import flange_stream
    host = _free_host()
    ur = subprocess.Popen([sys.executable, "-m", "fakes.ur", "--host", host, "--profile", "ur10"], cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    drill = None
    try:
        deadline = time.monotonic() + 20
        while not ur.stdout.readline().startswith(b"fakes.ur ready"):
            assert ur.poll() is None and time.monotonic() < deadline, "fake UR controller did not start"
        drill = start_fake("fakes.drill", ["--world", str(world_file), "--ur-host", host])
        truth = next(flange_stream(host))["B_T_E"]
        wait_until(lambda: np.allclose(np.array(drill.hooks("tool_pose")), truth, atol=1e-9), 5,
                   "drill fake tracking the arm's flange")
        assert not np.allclose(truth, load_world(world_file).tool.B_T_E, atol=1e-3)  # it did move the tool
    finally:
        if drill is not None:
            stop_fake(drill)
        ur.terminate()
        try:
            ur.wait(5)
        except subprocess.TimeoutExpired:
            ur.kill()
            ur.wait()
        ur.stdout.close()


def test_the_shared_world_file_reads_the_same_in_the_end_effector_fakes():
    """config/sim/cell.yaml (fakes/world.py, `python -m fakes`) gives the end-effector fakes the same plate."""
    from fakes.world import load_world as load_shared
    path = ROOT / "config" / "sim" / "cell.yaml"
    shared, ours = load_shared(path), load_world(path)
    wp = ours.workpiece
    assert np.allclose(wp.B_T_W, shared.B_T_W())
    assert wp.thickness == shared.plate.thickness_m and wp.material == shared.plate.material
    assert [(h.x, h.y, h.diameter) for h in wp.holes] == [(h.x, h.y, h.diameter) for h in shared.plate.holes]
    assert wp.nutplate_offset == shared.plate.nutplate_offset_m
    he = shared.model_extra["hand_eye"]
    assert np.allclose(ours.tool.E_T_D[:3, 3], he["E_T_D"]["translation"])
