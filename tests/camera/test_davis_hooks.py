"""The camera fake's hook channel (``python -m fakes.davis``, a Unix socket named in its ready line), as the
daemon's camera driver sees each hook: dv-processing's NetworkReader in the driver's worker process."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
import yaml

from cellctl.drivers.camera import EVENT_BATCH_DTYPE, CameraFault, DvEventCamera
from fakes.davis.server import RecordingSource
from fakes.davis.simulator import EVENT_DTYPE
from fakes.hooks import HookClient

from .conftest import ROOT, make_config

pytestmark = pytest.mark.timeout(120)


class Cell:
    """``python -m fakes --only davis``: the cell launcher with the camera fake alone."""

    def __init__(self, proc: subprocess.Popen, ready: dict) -> None:
        self.proc = proc
        self.ready = ready
        self.davis = json.loads(ready["fakes"]["davis"])
        self.hooks = HookClient(self.davis["hooks"])

    @property
    def port(self) -> int:
        return int(self.davis["port"])


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cell]:
    world = yaml.safe_load((ROOT / "config" / "sim" / "cell.yaml").read_text())
    world["davis"] = {"args": ["--port", "0"]}  # the cell's 7777 may be taken on a shared machine
    path = tmp_path_factory.mktemp("davis-hooks") / "world.yaml"
    path.write_text(yaml.safe_dump(world))
    proc = subprocess.Popen([sys.executable, "-m", "fakes", "--world", str(path), "--only", "davis"], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line, f"python -m fakes exited ({proc.poll()}) without its ready line"
        c = Cell(proc, json.loads(line))
        yield c
        c.hooks.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def fake(cell: Cell) -> Cell:
    assert cell.proc.poll() is None, "the fake cell died"
    cell.hooks("reset")
    return cell


async def _take(cam: DvEventCamera, until, deadline_s: float) -> np.ndarray:
    """Batches until ``until(events so far)`` holds or the deadline; the events (raw pixels, timestamps)."""
    got: list[np.ndarray] = []
    n = 0
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        b = await cam.next_batch(timeout=0.2)
        if b is not None:
            got.append(b.events)
            n += len(b)
        if until(n):
            break
    return np.concatenate(got) if got else np.zeros(0, dtype=EVENT_BATCH_DTYPE)


async def _fault_within(cam: DvEventCamera, seconds: float) -> tuple[CameraFault, float]:
    """Take batches until the driver raises its fault; (the fault, when it was raised)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            await cam.next_batch(timeout=0.1)
        except CameraFault as exc:
            return exc, time.monotonic()
    raise AssertionError(f"no camera fault within {seconds} s: {cam.health}")


def test_the_cell_launcher_names_the_camera_hook_socket(fake):
    assert Path(fake.davis["hooks"]).is_socket()
    st = fake.hooks("status")
    assert st["frozen"] is False and st["blind"] is False and st["flooding"] is False
    with pytest.raises(RuntimeError, match="unknown hook 'lens_cap'; known: .*'blind'"):
        fake.hooks("lens_cap")


async def test_blind_keeps_the_stream_alive_with_background_only_then_flood_is_counted(fake, cameras):
    cam = cameras(make_config({"kind": "network", "port": fake.port}, liveness_timeout_s=2.0))
    await cam.open()
    t_on = fake.hooks("blind", on=True, rate_hz=50_000)
    ev = await _take(cam, lambda n: n >= 30_000, 10.0)
    assert len(ev) >= 30_000 and cam.fault is None
    ev = ev[ev["t_host"] > t_on + 0.05]  # what was sent after the hook took effect
    st = fake.hooks("status")
    assert st["blind"] and st["blind_events"] >= len(ev)
    # background activity: uniform over the array (8 x 8 cells, chi-square against 63 dof: p < 1e-6 at 125)
    hist, _, _ = np.histogram2d(ev["x"], ev["y"], bins=8, range=[[0, 346], [0, 260]])
    expected = len(ev) / 64
    chi2 = float(((hist - expected) ** 2 / expected).sum())
    assert chi2 < 125, f"blind events are not uniform: chi2 {chi2:.0f} over 64 cells"
    # dated by the camera clock: in order, nothing dropped by the driver, about 50 k/s of camera time
    assert cam.counters.dropped_non_monotonic == 0 and cam.counters.dropped_out_of_range == 0
    span_s = (int(ev["timestamp"][-1]) - int(ev["timestamp"][0])) / 1e6
    assert 30_000 <= len(ev) / span_s <= 70_000, f"{len(ev)} events over {span_s:.3f} s of camera time"
    # off: back to the scene (a still camera at 400 lx: a few hundred noise events/s at most)
    fake.hooks("blind", on=False)
    sent = fake.hooks("status")["events_sent"]
    time.sleep(0.5)
    after = fake.hooks("status")["events_sent"] - sent
    assert after < 10_000, f"{after} events in 0.5 s after blind off"
    # flood: 1 M events at up to 2 M/s on top; every one delivered or counted as dropped, no fault
    before = cam.counters.events + cam.counters.dropped_worker_overflow + cam.counters.dropped_queue_overflow
    fake.hooks("flood", rate_hz=2e6, duration_s=0.5)

    def accounted(_n: int) -> bool:
        c = cam.counters
        return c.events + c.dropped_worker_overflow + c.dropped_queue_overflow - before >= 1_000_000

    await _take(cam, accounted, 15.0)
    assert accounted(0), cam.counters
    assert fake.hooks("status")["flood_events"] == 1_000_000
    assert cam.fault is None


async def test_blind_removes_the_edges_of_the_scene(servers, cameras):
    """A stream of nothing but a hole's rim (radius 20 px): blind, the rim is gone from what the driver gets."""
    rng = np.random.default_rng(3)
    n = 400_000
    ev = np.zeros(n, dtype=EVENT_DTYPE)
    ev["timestamp"] = 5_000_000 + np.sort(rng.integers(0, 20_000_000, n))  # 20 k/s for 20 s
    phi = rng.uniform(0, 2 * np.pi, n)
    ev["x"], ev["y"] = np.rint(173 + 20 * np.cos(phi)), np.rint(130 + 20 * np.sin(phi))
    ev["polarity"] = rng.integers(0, 2, n)
    srv = servers(RecordingSource(ev))
    cam = cameras(make_config({"kind": "network", "port": srv.port}))
    await cam.open()

    def rim_fraction(e: np.ndarray) -> float:
        r = np.hypot(e["x"].astype(float) - 173, e["y"].astype(float) - 130)
        return float(np.mean(np.abs(r - 20) <= 1.5))

    seen = await _take(cam, lambda k: k >= 2_000, 5.0)
    assert len(seen) >= 2_000 and rim_fraction(seen) == 1.0
    srv.blind(True, rate_hz=20_000)
    t_on = time.monotonic()
    seen = await _take(cam, lambda k: k >= 12_000, 5.0)
    seen = seen[seen["t_host"] > t_on + 0.05]
    assert len(seen) >= 5_000 and rim_fraction(seen) < 0.02, rim_fraction(seen)  # the annulus is 0.4 % of the array
    assert srv.stats.blind_suppressed_events > 0 and cam.fault is None
    srv.blind(False)
    t_off = time.monotonic()
    seen = await _take(cam, lambda k: k >= 8_000, 5.0)
    seen = seen[seen["t_host"] > t_off + 0.05]
    assert len(seen) >= 2_000 and rim_fraction(seen) == 1.0
    assert cam.counters.dropped_non_monotonic == 0


async def test_freeze_is_a_liveness_fault_and_unfreezing_serves_a_new_reader(fake, cameras):
    fake.hooks("blind", on=True)  # a steady 50 k/s, as a moving camera gives: silence is the freeze alone
    cam = cameras(make_config({"kind": "network", "port": fake.port}, liveness_timeout_s=0.4))
    await cam.open()
    assert len(await _take(cam, lambda k: k >= 2_000, 5.0)) >= 2_000
    t_freeze = fake.hooks("freeze", on=True)
    exc, t_fault = await _fault_within(cam, 3.0)
    # 0.4 s of silence from the last event before the freeze (up to a packet or two earlier)
    assert "no events" in str(exc) and 0.35 <= t_fault - t_freeze <= 0.4 + 0.6, (str(exc), t_fault - t_freeze)
    st = fake.hooks("status")
    assert st["frozen"] and st["clients"] >= 1  # the connection stayed open: a hung camera, not a closed one
    fake.hooks("freeze", on=False)
    cam2 = cameras(make_config({"kind": "network", "port": fake.port}, liveness_timeout_s=1.0))
    await cam2.open()
    assert len(await _take(cam2, lambda k: k >= 2_000, 5.0)) >= 2_000 and cam2.fault is None


async def test_garbage_is_a_stream_fault_and_drop_ends_the_stream_then_a_reader_connects_again(fake, cameras):
    fake.hooks("blind", on=True)
    cam = cameras(make_config({"kind": "network", "port": fake.port}, liveness_timeout_s=0.5))
    await cam.open()
    await _take(cam, lambda k: k >= 2_000, 5.0)
    fake.hooks("garbage", n_bytes=8192)
    exc, _ = await _fault_within(cam, 3.0)
    assert "stream" in str(exc) or "no events" in str(exc), str(exc)
    assert fake.hooks("status")["garbage_bytes"] >= 8192
    # drop: a fresh reader, then every connection closed under it
    cam2 = cameras(make_config({"kind": "network", "port": fake.port}, liveness_timeout_s=0.5))
    await cam2.open()
    await _take(cam2, lambda k: k >= 2_000, 5.0)
    dropped = fake.hooks("status")["clients_dropped"]
    t_drop = fake.hooks("drop")
    exc, t_fault = await _fault_within(cam2, 3.0)
    assert ("ended" in str(exc) or "no events" in str(exc)) and t_fault - t_drop <= 0.5 + 0.6, str(exc)
    assert fake.hooks("status")["clients_dropped"] > dropped
    cam3 = cameras(make_config({"kind": "network", "port": fake.port}, liveness_timeout_s=1.0))
    await cam3.open()
    assert len(await _take(cam3, lambda k: k >= 2_000, 5.0)) >= 2_000 and cam3.fault is None


async def test_a_camera_back_from_a_hang_sends_what_it_sees_now_not_a_backlog(servers, cameras):
    """Unfrozen, the stream goes on from the camera's present: the frozen span is a gap in the timestamps
    (a real camera that hung does not deliver seconds of old events at once; the fault matrix's restarted
    scan after a hang localized on events 5 s late and found no hole)."""
    rng = np.random.default_rng(4)
    n = 600_000
    ev = np.zeros(n, dtype=EVENT_DTYPE)
    ev["timestamp"] = 1_000_000 + np.sort(rng.integers(0, 30_000_000, n))  # 20 k/s for 30 s
    ev["x"], ev["y"] = rng.integers(0, 346, n), rng.integers(0, 260, n)
    srv = servers(RecordingSource(ev))
    cam = cameras(make_config({"kind": "network", "port": srv.port}, liveness_timeout_s=5.0))
    await cam.open()
    before = await _take(cam, lambda k: k >= 2_000, 5.0)
    assert len(before) >= 2_000
    srv.freeze(True)
    t_frozen = time.monotonic()
    await _take(cam, lambda k: False, 0.3)  # what was on its way before the freeze
    while time.monotonic() - t_frozen < 1.0:  # the hang lasts a known second (measured, not hoped for)
        await _take(cam, lambda k: False, 0.1)
    srv.freeze(False)
    t_back = time.monotonic()
    after = await _take(cam, lambda k: k >= 2_000, 5.0)
    after = after[after["t_host"] >= t_back]
    assert len(after) >= 1_000
    last_before_us = int(before["timestamp"][-1])
    gap_s = (int(after["timestamp"][0]) - last_before_us) * 1e-6
    hung_s = t_back - t_frozen
    assert gap_s >= hung_s - 0.35, (gap_s, hung_s)  # without the skip: ~0 (the backlog follows at once)
    assert cam.counters.dropped_non_monotonic == 0
