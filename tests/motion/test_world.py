"""The shared fake world: its config model, and `python -m fakes` serving the arm's true flange pose."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from fakes.ur.hooks import HookClient, flange_stream
from fakes.world import WorldError, load_world

from .conftest import ROOT, _free_host

pytestmark = pytest.mark.timeout(60)


def test_the_sim_world_matches_the_cell_config_and_gives_the_contact_geometry():
    world = load_world(ROOT / "config" / "sim" / "cell.yaml")
    cell = yaml.safe_load((ROOT / "config" / "cell.yaml").read_text())
    assert world.arm.host == cell["robot"]["host"]
    assert world.arm.profile == cell["robot"]["profile"]
    planes = world.contact_planes()
    assert [p["name"] for p in planes] == ["plate"]
    T = world.B_T_W()
    assert np.allclose(planes[0]["normal"], -T[:3, 2])  # out of the plate, towards the arm
    holes = world.holes_in_base()
    assert holes.shape == (4, 3)
    assert np.allclose(holes[:, 2], T[2, 3])  # on the near surface


def test_a_bad_world_file_names_the_key(tmp_path):
    bad = tmp_path / "w.yaml"
    bad.write_text("plate: {B_T_W: {translation: [0, 0]}, material: wood}\n")
    with pytest.raises(WorldError) as info:
        load_world(bad)
    msg = str(info.value)
    assert "plate.B_T_W.translation" in msg and "plate.material" in msg and str(bad) in msg


def test_python_m_fakes_serves_the_true_flange_pose(tmp_path):
    world = yaml.safe_load((ROOT / "config" / "sim" / "cell.yaml").read_text())
    host = _free_host()
    world["arm"]["host"] = host
    path = tmp_path / "world.yaml"
    path.write_text(yaml.safe_dump(world))
    proc = subprocess.Popen([sys.executable, "-m", "fakes", "--world", str(path), "--only", "ur"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        summary = json.loads(proc.stdout.readline())
        assert summary["arm_host"] == host and summary["fakes"]["ur"].startswith("fakes.ur ready")
        with HookClient(host) as hooks:
            truth = hooks.state()
            assert [p["name"] for p in truth["planes"]] == ["plate"]
        stream = flange_stream(host, rate_hz=50.0)
        msgs = [next(stream) for _ in range(5)]
        stream.close()
        T = msgs[-1]["B_T_E"]
        assert T.shape == (4, 4) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        assert np.linalg.norm(T[:3, 3] - np.array(truth["B_T_E"][:3])) < 1e-3
        assert msgs[-1]["controller_time"] > msgs[0]["controller_time"]
    finally:
        proc.terminate()
        proc.wait(10)
    assert proc.returncode == 0
