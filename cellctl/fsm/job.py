"""The motion job: a YAML list of joint or Cartesian waypoints, each visited through the servo stream
with a dwell — the commissioning job that integrators run (e.g. over the scan poses).

```yaml
name: scan poses
velocity_scale: 0.5          # of the profile's joint limits (the servo stream's ruckig limits)
dwell_s: 0.5                 # default dwell at each waypoint
waypoints:
  - joints: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]     # rad
  - pose: {translation: [0.6, -0.16, 0.4], rotation: [3.1416, 0, 0]}   # B_T_E, m and rotation vector
    dwell_s: 1.0
```

A job becomes a flat list of :class:`Step` s (``move`` then ``dwell`` per waypoint).  Cartesian
waypoints are resolved to joints when the job is planned (IK chained from the arm's current joints), so
an unreachable pose or a joint limit is a clear error before the arm moves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from cellctl.config.base import NonNegativeFloat, Strict, Transform
from cellctl.config.loader import ConfigError, ConfigIssue, _Node, load_yaml, validate
from cellctl.config.robot import RobotProfile

__all__ = ["Waypoint", "MotionJob", "Step", "JobPlan", "load_job", "parse_job", "plan_motion_job", "JobError"]

Six = Annotated[list[float], Field(min_length=6, max_length=6)]


class JobError(ValueError):
    """A job that cannot run on this cell; ``issues`` say which field and why."""

    def __init__(self, issues: list[ConfigIssue]):
        self.issues = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


class Waypoint(Strict):
    joints: Six | None = None
    pose: Transform | None = None
    dwell_s: NonNegativeFloat | None = None  # None: the job's dwell_s

    @model_validator(mode="after")
    def _one_target(self) -> "Waypoint":
        if (self.joints is None) == (self.pose is None):
            raise ValueError("a waypoint needs exactly one of 'joints' (6 angles, rad) or 'pose' (B_T_E)")
        return self


class MotionJob(Strict):
    name: Annotated[str, Field(min_length=1, max_length=200)]
    kind: Literal["motion"] = "motion"
    velocity_scale: Annotated[float, Field(gt=0, le=1)] = 0.5
    dwell_s: NonNegativeFloat = 0.5
    waypoints: Annotated[list[Waypoint], Field(min_length=1, max_length=10000)]


@dataclass(frozen=True)
class Step:
    """One step of a job as the statechart runs it: ``kind`` names the job's sub-state."""

    index: int
    kind: Literal["move", "dwell"]
    waypoint: int
    q: tuple[float, ...] | None = None
    seconds: float = 0.0

    def params(self) -> dict[str, Any]:
        out: dict[str, Any] = {"waypoint": self.waypoint}
        if self.kind == "move":
            out["q"] = list(self.q or ())
        else:
            out["seconds"] = self.seconds
        return out


@dataclass(frozen=True)
class JobPlan:
    job: MotionJob
    steps: tuple[Step, ...]
    source: str | None = None
    spec: dict[str, Any] = field(default_factory=dict)


def parse_job(data: Any, source: str = "<inline job>", node: _Node | None = None) -> MotionJob:
    """Validate a job given as data (e.g. inline in a JSON-RPC request)."""
    if not isinstance(data, dict):
        raise JobError([ConfigIssue(source, "", None, f"a {type(data).__name__}", "a mapping with "
                                    "'name' and 'waypoints'")])
    try:
        return validate(MotionJob, data, source, node or _Node(None))
    except ConfigError as exc:
        raise JobError(exc.issues) from None


def load_job(path: str | Path) -> MotionJob:
    """Load and validate a job file; errors name the file, the key path and the line."""
    try:
        data, node = load_yaml(path)
    except ConfigError as exc:
        raise JobError(exc.issues) from None
    return parse_job(data, str(path), node)


def plan_motion_job(job: MotionJob, profile: RobotProfile, q_start: np.ndarray, kinematics: Any | None = None,
                    source: str | None = None) -> JobPlan:
    """Resolve the waypoints to joint targets and check them against the profile's joint limits.

    ``kinematics`` (a :class:`cellctl.kinematics.UrKinematics`) is needed only for Cartesian waypoints;
    each pose is solved seeded from the previous waypoint's joints, starting at ``q_start``.
    """
    where = source or "<job>"
    issues: list[ConfigIssue] = []
    lo = np.array(profile.limits.position_min)
    hi = np.array(profile.limits.position_max)
    steps: list[Step] = []
    seed = np.asarray(q_start, dtype=float)
    for i, wp in enumerate(job.waypoints):
        key = f"waypoints[{i}]"
        if wp.joints is not None:
            q = np.array(wp.joints, dtype=float)
            bad = [j for j in range(6) if not lo[j] <= q[j] <= hi[j]]
            if bad:
                issues.append(ConfigIssue(where, f"{key}.joints[{bad[0]}]", None, repr(float(q[bad[0]])),
                                          f"a joint angle within [{lo[bad[0]]}, {hi[bad[0]]}] rad"))
                continue
        else:
            assert wp.pose is not None
            if kinematics is None:
                raise ValueError("plan_motion_job: Cartesian waypoints need kinematics")
            try:
                q = np.asarray(kinematics.ik(wp.pose.matrix, seed), dtype=float)
            except ValueError as exc:
                issues.append(ConfigIssue(where, f"{key}.pose", None, repr(wp.pose.translation),
                                          f"a reachable flange pose ({exc})"))
                continue
        seed = q
        steps.append(Step(len(steps), "move", i, tuple(float(v) for v in q)))
        dwell = job.dwell_s if wp.dwell_s is None else wp.dwell_s
        if dwell > 0:
            steps.append(Step(len(steps), "dwell", i, seconds=float(dwell)))
    if issues:
        raise JobError(issues)
    return JobPlan(job, tuple(steps), source, job.model_dump(mode="json"))
