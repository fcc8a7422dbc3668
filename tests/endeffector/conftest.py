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


@pytest.fixture(scope="module")
def world_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One aluminium plate 4 mm thick with two reference holes; the ground truth goes beside it."""
    d = tmp_path_factory.mktemp("world")
    w = {"plate": {"B_T_W": {"translation": [0.8, 0.1, 0.3], "rotation": [3.14159265, 0.0, 0.0]},
                   "thickness_m": 0.004, "material": "al2024", "nutplate_offset_m": 0.0085,
                   "holes": [{"x": 0.0, "y": 0.0, "diameter": 0.0048}, {"x": 0.05, "y": 0.02, "diameter": 0.0048}]},
         "tool": {"hole": 0, "offset_m": [0.0, 0.0], "standoff_m": 0.001},
         "ground_truth": str(d / "drilled.jsonl")}
    p = d / "world.yaml"
    p.write_text(yaml.safe_dump(w))
    return p


def _shared(module: str, args: list[str]) -> Iterator[Fake]:
    f = start_fake(module, args)
    try:
        yield f
    finally:
        stop_fake(f)


def _reset(f: Fake) -> Fake:
    if f.proc.poll() is not None:
        raise RuntimeError(f"the shared fake died (exit {f.proc.returncode}): {f.proc.stderr.read()[-2000:]}")
    f.hooks("reset")
    return f


# One fake of each kind per test module (starting one costs ~1 s on this machine); every test gets it
# reset to its power-on state.  Tests that kill a fake take their own (own_drill_fake, own_mandrel_fake).
@pytest.fixture(scope="module")
def _shared_drill(world_file: Path) -> Iterator[Fake]:
    yield from _shared("fakes.drill", ["--world", str(world_file)])


@pytest.fixture(scope="module")
def _shared_mandrel(world_file: Path) -> Iterator[Fake]:
    yield from _shared("fakes.mandrel", ["--world", str(world_file), "--port", "0"])


@pytest.fixture
def drill_fake(_shared_drill: Fake) -> Fake:
    return _reset(_shared_drill)


@pytest.fixture
def mandrel_fake(_shared_mandrel: Fake) -> Fake:
    return _reset(_shared_mandrel)


@pytest.fixture
def own_drill_fake(world_file: Path) -> Iterator[Fake]:
    yield from _shared("fakes.drill", ["--world", str(world_file)])


@pytest.fixture
def own_mandrel_fake(world_file: Path) -> Iterator[Fake]:
    yield from _shared("fakes.mandrel", ["--world", str(world_file), "--port", "0"])


def drill_config(fake: Fake, **kw) -> DrillConfig:
    # the machine is shared (2 cores, several engineers): supervision not under test gets slack
    kw = {"link_timeout_s": 0.5, "request_timeout_s": 0.1, **kw}
    return DrillConfig(port=fake.info["pty"], **kw)


def mandrel_config(fake: Fake, **kw) -> MandrelConfig:
    # the machine is shared: supervision not under test gets slack (tests of it pass their own values)
    kw = {"pdo_timeout_s": 0.5, "heartbeat_misses": 6, "sdo_timeout_s": 1.0, **kw}
    return MandrelConfig(interface="socketcand", channel="can0", host=fake.info["host"], port=fake.info["port"],
                         eds=EDS, **kw)


@pytest.fixture
def drill_cfg(drill_fake: Fake) -> Callable[..., DrillConfig]:
    return lambda **kw: drill_config(drill_fake, **kw)


@pytest.fixture
def mandrel_cfg(mandrel_fake: Fake) -> Callable[..., MandrelConfig]:
    return lambda **kw: mandrel_config(mandrel_fake, **kw)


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
