"""Torque margins against the servos' stall torques after the reducers."""

from __future__ import annotations

import pytest

from robot import RobotDescription, UnknownNameError
from robot.statics import joint_torque_limits_nm, joint_torque_margins


def test_limits_follow_the_servos_and_the_safety_factor(description: RobotDescription) -> None:
    raw = joint_torque_limits_nm(description, safety_factor=1.0)
    assert raw["limb_0_yaw"] == pytest.approx(10.6)
    assert raw["limb_0_wrist"] == pytest.approx(4.1 * 3.5 * 0.95)
    assert raw["limb_0_pitch1"] == pytest.approx(10.6 * 3.5 * 0.95)
    halved = joint_torque_limits_nm(description, safety_factor=2.0)
    assert halved["limb_2_pitch2"] == pytest.approx(raw["limb_2_pitch2"] / 2)
    default = joint_torque_limits_nm(description)
    assert default["limb_0_yaw"] == pytest.approx(10.6 / description.torque_safety_factor)


def test_margins_run_from_one_to_negative(description: RobotDescription) -> None:
    limit = joint_torque_limits_nm(description, safety_factor=1.5)["limb_1_pitch1"]
    margins = joint_torque_margins(
        description,
        {"limb_1_pitch1": -limit, "limb_1_yaw": 0.0, "limb_1_wrist": 2 * 4.1 * 3.5 * 0.95 / 1.5},
        safety_factor=1.5,
    )
    assert margins["limb_1_pitch1"] == pytest.approx(0.0)
    assert margins["limb_1_yaw"] == pytest.approx(1.0)
    assert margins["limb_1_wrist"] == pytest.approx(-1.0)


def test_bad_input_is_refused(description: RobotDescription) -> None:
    with pytest.raises(UnknownNameError, match="limb_0_yaw"):
        joint_torque_margins(description, {"limb_0_elbow": 1.0})
    with pytest.raises(ValueError, match="safety_factor"):
        joint_torque_limits_nm(description, safety_factor=0.5)
