"""JointServo (ruckig) offline: smooth, time-optimal re-targeting, velocity mode, joint limits."""

from __future__ import annotations

import numpy as np
import pytest

from cellctl.config import load_robot_profile
from cellctl.control.servo import JointLimitError, JointServo, ServoLimits

from .conftest import ROOT

PROFILE = load_robot_profile(ROOT / "config" / "robots" / "ur10.yaml")


@pytest.mark.parametrize("dt", [0.008, 0.002])
def test_retarget_mid_motion_keeps_acceleration_and_jerk_within_limits(dt):
    lim = ServoLimits.from_profile(PROFILE.limits)
    servo = JointServo(lim, dt)
    q0 = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    servo.reset(q0)
    servo.set_position_target(q0 + np.array([0.8, -0.5, 0.6, 0.4, 0.3, -0.6]))
    second = q0 + np.array([-0.3, 0.2, -0.2, 0.0, 0.6, 0.4])
    qdd, n = [], 0
    while True:
        s = servo.step()
        qdd.append(s.qdd)
        n += 1
        if n == int(0.4 / dt):
            servo.set_position_target(second)  # mid-motion, at speed
        if s.finished:
            break
        assert n < 10 / dt
    qdd = np.array(qdd)
    assert np.allclose(s.q, second, atol=1e-9) and np.allclose(s.qd, 0, atol=1e-9)
    assert np.all(np.abs(qdd) <= lim.acceleration + 1e-6)
    jerk = np.abs(np.diff(qdd, axis=0)) / dt
    assert np.all(jerk <= lim.jerk * 1.001 + 1e-6), "the re-target jumped in acceleration"


def test_velocity_mode_stops_at_the_joint_limit():
    lim = ServoLimits.from_profile(PROFILE.limits)
    servo = JointServo(lim, 0.008)
    q0 = np.array([6.0, -1.57, 1.57, -1.57, -1.57, 0.0])  # 0.28 rad below joint 0's +2π limit
    servo.reset(q0)
    servo.set_velocity_target([1.5, 0, 0, 0, 0, 0])
    qs = [servo.step().q[0] for _ in range(1000)]
    assert max(qs) <= lim.position_max[0] - lim.margin + 1e-9
    assert servo.velocity[0] == pytest.approx(0.0, abs=1e-9)


def test_targets_outside_the_limits_are_refused_with_the_joint_named():
    servo = JointServo(ServoLimits.from_profile(PROFILE.limits), 0.008)
    servo.reset(np.zeros(6))
    with pytest.raises(JointLimitError, match="joint 3 = -6.5000 rad"):
        servo.set_position_target([0, 0, 0, -6.5, 0, 0])
    with pytest.raises(ValueError, match="velocity_scale"):
        servo.set_position_target(np.zeros(6), velocity_scale=1.5)
