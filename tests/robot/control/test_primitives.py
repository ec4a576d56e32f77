"""Primitives as pure state machines: joint paths, jog expiry, grip and release."""

from __future__ import annotations

import numpy as np
import pytest

from robot.control._primitives import (
    GripperPrimitive,
    JogPrimitive,
    JointPathPrimitive,
    ServoReading,
)
from robot.control._trajectory import plan_joint_path


def test_joint_path_primitive_runs_segments_in_order_and_reports_progress():
    lift = plan_joint_path([[0.0, 0.0], [0.1, 0.0]], 1.0, 10.0)
    move = plan_joint_path([[0.1, 0.0], [0.1, 0.3]], 1.0, 10.0)
    primitive = JointPathPrimitive("swing", "limb_0", ["a", "b"], [("lift", lift), ("move", move)],
                                   start_s=10.0)
    goals = primitive.step(10.0 + lift.duration_s / 2, {})
    assert primitive.phase == "lift" and 0 < goals["a"] < 0.1 and goals["b"] == 0.0
    assert 0.0 < primitive.progress(10.0 + lift.duration_s / 2) < 0.5
    goals = primitive.step(10.0 + lift.duration_s + move.duration_s / 2, {})
    assert primitive.phase == "move" and goals["a"] == pytest.approx(0.1) and 0 < goals["b"] < 0.3
    goals = primitive.step(100.0, {})
    assert primitive.finished and goals == pytest.approx({"a": 0.1, "b": 0.3})
    assert primitive.progress(100.0) == 1.0


def test_joint_path_primitive_finishes_only_when_the_joints_have_arrived():
    path = plan_joint_path([[0.0], [0.2]], 1.0, 10.0)
    primitive = JointPathPrimitive("swing", "limb_0", ["a"], [("move", path)], start_s=0.0,
                                   settle_timeout_s=1.0)
    late = path.duration_s + 0.1
    assert primitive.step(late, {"a": ServoReading(0.15)}) == {"a": pytest.approx(0.2)}
    assert not primitive.finished and primitive.phase == "settling"
    primitive.step(late + 0.1, {"a": ServoReading(0.195)})
    assert primitive.finished and primitive.failure is None
    stuck = JointPathPrimitive("swing", "limb_0", ["a"], [("move", path)], start_s=0.0,
                               settle_timeout_s=1.0)
    stuck.step(path.duration_s + 1.5, {"a": ServoReading(0.1)})
    assert stuck.finished and "a is still 0.100 rad from its goal" in (stuck.failure or "")


def test_joint_path_primitive_rejects_mismatched_segments():
    with pytest.raises(ValueError):
        JointPathPrimitive("x", None, ["a"], [("p", plan_joint_path([[0, 0], [1, 1]], 1, 1))], 0)


def _linear_jog(expiry_s=0.5):
    # "IK" of a 1-DOF toy: q = foot x
    return JogPrimitive(
        "limb_0", ["q"], solve=lambda foot, normal: np.array([foot[0]]),
        unreachable=ValueError, foot_start_base=np.zeros(3), normal_base=np.array([0, 0, 1.0]),
        velocity_base=np.array([0.02, 0, 0]), start_s=0.0, expiry_s=expiry_s,
    )


def test_jog_moves_at_the_reference_velocity_and_expires_after_half_a_second():
    jog = _linear_jog()
    measured = {"q": ServoReading(0.0)}
    for t in np.arange(0.0, 0.3, 0.01):
        goals = jog.step(float(t), measured)
    assert goals["q"] == pytest.approx(0.02 * 0.29, abs=1e-9)
    assert not jog.finished
    goals = jog.step(0.8, measured)
    assert jog.finished and jog.phase == "expired"
    assert goals["q"] == pytest.approx(0.02 * 0.5, abs=1e-9)  # moved only until the expiry


def test_a_renewed_jog_keeps_going_with_the_new_velocity():
    jog = _linear_jog()
    measured = {"q": ServoReading(0.0)}
    jog.step(0.4, measured)
    jog.renew(np.array([-0.01, 0, 0]), 0.4)
    goals = jog.step(0.8, measured)
    assert not jog.finished
    assert goals["q"] == pytest.approx(0.02 * 0.4 - 0.01 * 0.4, abs=1e-9)
    jog.step(0.95, measured)
    assert jog.finished


def test_a_jog_into_an_unreachable_region_stops_at_the_edge():
    def solve(foot, normal):
        if foot[0] > 0.005:
            raise ValueError("out of reach")
        return np.array([foot[0]])

    jog = JogPrimitive(
        "limb_0", ["q"], solve=solve, unreachable=ValueError, foot_start_base=np.zeros(3),
        normal_base=np.array([0, 0, 1.0]), velocity_base=np.array([0.02, 0, 0]), start_s=0.0,
        expiry_s=0.5,
    )
    for t in np.arange(0.0, 0.45, 0.01):
        goals = jog.step(float(t), {"q": ServoReading(0.0)})
    assert goals["q"] <= 0.005 and jog.blocked == "out of reach"


def _gripper(name="grip", **kwargs):
    defaults = dict(target_rad=0.0, speed_rad_s=0.2, tolerance_rad=0.02, start_s=0.0)
    defaults.update(kwargs)
    return GripperPrimitive(name, "limb_0", "g", **defaults)


def test_grip_ramps_the_goal_and_stops_at_the_current_threshold():
    grip = _gripper(stop_current_a=1.0)
    goal = grip.step(0.0, {"g": ServoReading(-1.0, 0.0)})["g"]
    assert goal == pytest.approx(-1.0)
    goal = grip.step(1.0, {"g": ServoReading(-0.85, 0.1)})["g"]
    assert goal == pytest.approx(-0.8)  # 0.2 rad/s for 1 s
    assert 0.15 < grip.progress(1.0) < 0.25
    held = grip.step(1.5, {"g": ServoReading(-0.7, 1.2)})["g"]  # spines bite: current rises
    assert grip.finished and grip.failure is None and held == pytest.approx(-0.7)
    assert grip.phase == "holding"


def test_release_ends_at_the_open_position_and_fails_when_stuck():
    release = _gripper(name="release", target_rad=-1.0)
    release.step(0.0, {"g": ServoReading(0.0)})
    release.step(2.0, {"g": ServoReading(-0.4)})
    assert not release.finished
    assert release.step(6.0, {"g": ServoReading(-0.99)})["g"] == pytest.approx(-1.0)
    assert release.finished and release.failure is None
    stuck = _gripper(name="release", target_rad=-1.0, timeout_s=3.0)
    stuck.step(0.0, {"g": ServoReading(0.0)})
    stuck.step(3.5, {"g": ServoReading(-0.1)})
    assert stuck.finished and "did not reach" in (stuck.failure or "")
