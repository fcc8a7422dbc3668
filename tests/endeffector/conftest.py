"""Fixtures of the end-effector tests: the fakes as subprocesses speaking the real protocols (a pty for the
drill, socketcand on loopback for the mandrel), their test hooks, and the real drivers' configs."""

from __future__ import annotations

import json
import selectors
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import pytest
import yaml

from cellctl.config.drill import DrillConfig
from cellctl.config.mandrel import MandrelConfig
from fakes.drill.hooks import HookClient

ROOT = Path(__file__).resolve().parents[2]
EDS = ROOT / "config" / "eds" / "mandrel.eds"


@dataclass
class Fake:
    proc: subprocess.Popen
    info: dict
    hooks: HookClient

    def kill(self) -> float:
        """SIGKILL (no clean-up: the link just dies); returns the monotonic time of the kill."""
        t = time.monotonic()
        self.proc.kill()
        self.proc.wait(timeout=5)
        return t


def start_fake(module: str, args: list[str], timeout: float = 15.0) -> Fake:
    proc = subprocess.Popen([sys.executable, "-m", module, *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    try:
        if not sel.select(timeout) or proc.poll() is not None:
            raise RuntimeError(f"{module} did not start within {timeout} s: {proc.stderr.read() if proc.poll() is not None else ''}")
        info = json.loads(proc.stdout.readline())
        return Fake(proc, info, HookClient(info["hooks"]))
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    finally:
        sel.close()


def stop_fake(f: Fake) -> None:
    try:
        f.hooks.close()
    except OSError:
        pass
    if f.proc.poll() is None:
        f.proc.terminate()
        try:
            f.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            f.proc.kill()
            f.proc.wait()
    for s in (f.proc.stdout, f.proc.stderr):
        s.close()


@pytest.fixture
def world_file(tmp_path: Path) -> Path:
    """One aluminium plate 4 mm thick with two reference holes; the ground truth goes to tmp_path."""
    w = {"plate": {"B_T_W": {"translation": [0.8, 0.1, 0.3], "rotation": [3.14159265, 0.0, 0.0]},
                   "thickness_m": 0.004, "material": "al2024", "nutplate_offset_m": 0.0085,
                   "holes": [{"x": 0.0, "y": 0.0, "diameter": 0.0048}, {"x": 0.05, "y": 0.02, "diameter": 0.0048}]},
         "tool": {"hole": 0, "offset_m": [0.0, 0.0], "standoff_m": 0.001},
         "ground_truth": str(tmp_path / "drilled.jsonl")}
    p = tmp_path / "world.yaml"
    p.write_text(yaml.safe_dump(w))
    return p


@pytest.fixture
def drill_fake(world_file: Path) -> Iterator[Fake]:
    f = start_fake("fakes.drill", ["--world", str(world_file)])
    try:
        yield f
    finally:
        stop_fake(f)


@pytest.fixture
def mandrel_fake(world_file: Path) -> Iterator[Fake]:
    f = start_fake("fakes.mandrel", ["--world", str(world_file), "--port", "0"])
    try:
        yield f
    finally:
        stop_fake(f)


@pytest.fixture
def drill_cfg(drill_fake: Fake) -> Callable[..., DrillConfig]:
    def make(**kw) -> DrillConfig:
        # the machine is shared (2 cores, several engineers): supervision not under test gets slack
        kw = {"link_timeout_s": 0.5, **kw}
        return DrillConfig(port=drill_fake.info["pty"], **kw)
    return make


@pytest.fixture
def mandrel_cfg(mandrel_fake: Fake) -> Callable[..., MandrelConfig]:
    def make(**kw) -> MandrelConfig:
        # the machine is shared: supervision not under test gets slack (tests of it pass their own values)
        kw = {"pdo_timeout_s": 0.5, "heartbeat_misses": 6, **kw}
        return MandrelConfig(interface="socketcand", channel="can0", host=mandrel_fake.info["host"],
                             port=mandrel_fake.info["port"], eds=EDS, **kw)
    return make


def wait_until(pred: Callable[[], object], timeout: float, what: str, period: float = 0.005) -> object:
    """Poll ``pred`` until truthy, with a deadline (never sleep-and-hope)."""
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout} s")
        time.sleep(period)


async def await_until(pred: Callable[[], object], timeout: float, what: str, period: float = 0.005,
                      task=None) -> object:
    """Async twin of :func:`wait_until` (keeps the event loop, and the drivers, running). With ``task``:
    a task that ends first (e.g. with an error) ends the wait with its result or exception."""
    import asyncio
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if task is not None and task.done():
            task.result()  # raises the task's exception
            raise AssertionError(f"the task ended before {what}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout} s")
        await asyncio.sleep(period)
