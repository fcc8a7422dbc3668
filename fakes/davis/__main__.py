"""``python -m fakes.davis --world FILE [--ur-host HOST] [--port 7777] [--hooks SOCK]``: the simulated DAVIS346 on the DV stream.

The camera sees the world's plate (``fakes.world.World.davis_scene``) from ``B_T_C = B_T_E · E_T_C``:
``B_T_E`` is the arm's true flange pose from the fake UR controller's truth stream (``--ur-host``), or,
without it, a fixed pose 0.5 m in front of the plate centre.  ``E_T_C`` is the world's
``hand_eye.E_T_C``.  Events are simulated live (``LiveSimulatorSource``) from the moment a client
connects; the camera clock has its own epoch.  Prints one JSON line ``{"host", "port", "camera"}`` when
ready, then serves until SIGTERM.  When the simulator is slower than real time (see
``bench/camera.py``), the stream falls behind the wall clock (a ``fakes.davis`` warning on stderr from
1 s of lag, at most every 5 s), by at most ``--max-lag-s`` (8 s, below the driver's 10 s forward-jump limit): beyond it
the camera skips ahead to the wall clock (a gap in the event timestamps, no events for the skipped
camera time) and says so on stderr, with the time skipped.  Servoing on fresh events wants a short
bound (``--max-lag-s 0.5``, e.g. in the world file's ``davis: args``).  Timestamps and poses stay consistent (camera time t shows the pose of t).

Test hooks: JSON lines on the Unix socket ``--hooks`` (default: ``hooks.sock`` in a temporary directory of
this process; ``fakes.hooks.HookClient``), its path is ``"hooks"`` in the ready line.  ``freeze(on)``,
``drop()``, ``flood(rate_hz, duration_s)``, ``garbage(n_bytes)``, ``blind(on, rate_hz)``,
``out_of_order(n)``, ``out_of_range(n)``, ``status()``, ``reset()`` — see :func:`hooks` and fakes/README.md.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import tempfile
import threading
import time
from typing import Any, Callable

import numpy as np

from cellctl.perception.pose_history import PoseHistory
from fakes.hooks import HookServer

from .server import DvStreamServer, LiveSimulatorSource
from .simulator import EventSimulator


class WorldTrajectory:
    """Camera poses for the simulator: sim time t → the pose at host time ``start + t`` (clamped)."""

    def __init__(self, server: DvStreamServer, history: PoseHistory | None, fixed_B_T_C: np.ndarray) -> None:
        self.server = server
        self.history = history
        self.fixed = fixed_B_T_C

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.history is None or len(self.history) == 0 or self.server.start_monotonic is None:
            return np.broadcast_to(self.fixed, t.shape + (4, 4)).copy()
        lo, hi = self.history.span
        return self.history.poses_at(np.clip(self.server.start_monotonic + t, lo, hi))


def _follow(history: PoseHistory, host: str, port: int) -> None:
    from fakes.ur.hooks import flange_stream

    def run() -> None:
        try:
            for msg in flange_stream(host, rate_hz=500.0, port=port):
                history.add(float(msg["host_time"]), msg["B_T_E"])
        except Exception as exc:  # noqa: BLE001 - the camera keeps its last pose, and says why
            print(f"fakes.davis: flange stream from {host} ended: {exc}", file=sys.stderr, flush=True)

    threading.Thread(target=run, name="flange-stream", daemon=True).start()


def hooks(server: DvStreamServer) -> dict[str, Callable[..., Any]]:
    """The camera's fault hooks for the hook channel; each fault returns the monotonic time it took effect."""

    def freeze(on: bool = True) -> float:
        """The camera hangs: no packet goes out, every connection stays open (``on=False``: resume)."""
        server.freeze(bool(on))
        return time.monotonic()

    def drop() -> float:
        """Close every client connection (the reader sees the stream end; it may connect again)."""
        server.drop_connections()
        return time.monotonic()

    def flood(rate_hz: float = 12e6, duration_s: float = 1.0) -> float:
        """``rate_hz * duration_s`` uniform random events on top of the scene's, at up to ``rate_hz``."""
        if not (rate_hz > 0 and duration_s > 0):
            raise ValueError(f"flood: rate_hz and duration_s must be > 0, got {rate_hz!r}, {duration_s!r}")
        server.flood(float(rate_hz), float(duration_s))
        return time.monotonic()

    def garbage(n_bytes: int = 4096) -> float:
        """``n_bytes`` random bytes between two packets: the DV framing is lost."""
        server.send_garbage(int(n_bytes))
        return time.monotonic()

    def blind(on: bool = True, rate_hz: float = 50_000.0) -> float:
        """The scene goes dark (lens cover on / light off): background activity only, no plate edges."""
        server.blind(bool(on), float(rate_hz))
        return time.monotonic()

    def out_of_order(n: int = 100) -> float:
        server.send_out_of_order(int(n))
        return time.monotonic()

    def out_of_range(n: int = 100) -> float:
        server.send_out_of_range(int(n))
        return time.monotonic()

    def status() -> dict:
        return {**server.hook_status(), "now": time.monotonic()}

    def reset() -> None:
        """Every hook off (freeze, blind, flood, queued injections); counters stay."""
        server.reset_hooks()

    return {k: v for k, v in locals().items() if callable(v) and k != "server"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fakes.davis", description=__doc__)
    ap.add_argument("--world", required=True, help="world file (fakes/world.py), e.g. config/sim/cell.yaml")
    ap.add_argument("--ur-host", help="follow the true flange pose of the fake UR controller at this address")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=7777, help="DV stream port (config/cell.yaml camera.link.port)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hooks", help="Unix socket of the test hooks (default: a path in a temporary directory)")
    ap.add_argument("--max-lag-s", type=float, default=8.0,
                    help="how far (s) the simulated camera may fall behind the wall clock before it skips "
                         "ahead (no events for the skipped time); 0: never skip, the lag grows without bound")
    a = ap.parse_args(argv)
    if a.max_lag_s < 0:
        ap.error(f"--max-lag-s must be >= 0, got {a.max_lag_s}")
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    from cellctl.foundation.calibration import CameraModel
    from fakes.world import WorldError, load_world

    try:
        world = load_world(a.world)
        scene = world.davis_scene()
    except (WorldError, OSError, ValueError) as exc:
        print(f"fakes.davis: {exc}", file=sys.stderr)
        return 2
    extra = world.model_extra or {}
    E_T_C = world.true_E_T_C()  # hand_eye.E_T_C with the world's hand-eye calibration error (noise)
    cam_cfg = extra.get("camera") or {}
    if "calibration" in cam_cfg:
        from cellctl.foundation.calibration import load_calibration

        camera = load_calibration(cam_cfg["calibration"])
    else:
        camera = CameraModel.pinhole(320.0, 320.0, 173.0, 130.0, (346, 260), name="DAVIS346_00000499")
    standoff = np.eye(4)
    standoff[2, 3] = -0.5
    fixed = scene.plate.B_T_W @ standoff  # 0.5 m in front of the plate centre, looking along its z
    history = PoseHistory(E_T_C=E_T_C) if a.ur_host else None
    server = DvStreamServer(None, host=a.host, port=a.port, camera_name=camera.name,
                            resolution=tuple(camera.resolution))
    sim = EventSimulator(scene, camera, WorldTrajectory(server, history, fixed), seed=a.seed,
                         camera_epoch_us=world.camera_epoch_us())
    server.source = LiveSimulatorSource(sim, clock_drift_ppm=world.noise.camera_clock_drift_ppm,
                                        max_lag_s=a.max_lag_s or None)
    if a.ur_host:
        _follow(history, a.ur_host, world.arm.hook_port)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    own_dir = None if a.hooks else tempfile.mkdtemp(prefix="fake-davis-")
    hooks_path = a.hooks or os.path.join(own_dir, "hooks.sock")
    try:
        hook_server = HookServer(hooks_path, hooks(server))
    except OSError as exc:
        print(f"fakes.davis: cannot listen for hooks on {hooks_path}: {exc}", file=sys.stderr)
        return 2
    server.start()
    hook_server.start()
    print(json.dumps({"host": server.host, "port": server.port, "camera": camera.name,
                      "follows": a.ur_host or None, "hooks": hooks_path}), flush=True)
    stop.wait()
    hook_server.close()
    server.stop()
    if own_dir is not None:
        try:
            os.rmdir(own_dir)
        except OSError:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
