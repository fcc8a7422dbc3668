"""Fixtures of the daemon tests: a controller over the fake Arm object (unit tests of the statechart),
and temp configs for the daemon as a subprocess."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any, Callable

import pytest

from cellctl.config import load_cell_config
from cellctl.fsm.controller import CellController, ControllerSettings
from cellctl.journal import Journal

from .fake_arm import FakeArm

REPO = Path(__file__).resolve().parents[2]
HOME = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]


async def until(pred: Callable[[], bool], timeout: float = 5.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        await asyncio.sleep(0.005)


def motion_job(n: int = 2, dwell: float = 0.05, delta: float = 0.1, **extra: Any) -> dict[str, Any]:
    wps = []
    for i in range(n):
        q = list(HOME)
        q[0] = delta * (i + 1) * (1 if i % 2 == 0 else -1)
        wps.append({"joints": q})
    return {"name": "unit", "dwell_s": dwell, "velocity_scale": 1.0, "waypoints": wps, **extra}


@pytest.fixture(scope="session")
def robot_profile() -> Any:
    return load_cell_config(REPO / "config" / "cell.yaml").robot.spec


@pytest.fixture
async def cell(tmp_path: Path, robot_profile: Any):
    """A factory: ``await cell(arm=..., journal=...)`` → a started controller; all are closed at the end."""
    made: list[CellController] = []

    async def make(arm: FakeArm | None = None, journal: Journal | None = None, wait_idle: bool = True,
                   **settings: Any) -> CellController:
        arm = arm or FakeArm(HOME)
        journal = journal or Journal(tmp_path / "journal.sqlite")
        s = ControllerSettings(home_q=tuple(HOME), connect_timeout_s=settings.pop("connect_timeout_s", 0.5),
                               safe_stop_s=1.0, **settings)
        ctl = CellController(arm, journal, s, profile=robot_profile)
        made.append(ctl)
        await ctl.start()
        if wait_idle:
            await until(lambda: ctl.state == "idle", 3.0, "idle")
        return ctl

    yield make
    for ctl in made:
        await ctl.close(timeout=2.0)
        ctl.journal.close()
