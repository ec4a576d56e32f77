"""The safety rules as pure functions: each refusal, its code, and what it says."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot.control import safety
from robot.control.commands import REFUSAL_CODES, CommandResult
from robot.errors import UnreachableError

LIMITS = safety.SafetyLimits(torque_safety_factor=1.5, min_stability_margin_m=0.02)
ALL = ("limb_0", "limb_1", "limb_2", "limb_3")


def test_release_with_four_grips_and_margin_is_accepted():
    result = safety.check_release("limb_0", ALL, 0.05, LIMITS)
    assert result.accepted and result.code == "ok"


def test_release_refused_below_three_grips_unless_overridden():
    three = ("limb_0", "limb_1", "limb_2")
    refused = safety.check_release("limb_0", three, 0.05, LIMITS)
    assert not refused.accepted and refused.code == "too_few_grips"
    assert "2 grip" in refused.message and "override" in refused.message
    overridden = safety.check_release("limb_0", three, 0.05, LIMITS, override=True)
    assert overridden.accepted and "5.0 cm" in overridden.message


@pytest.mark.parametrize("margin", [0.019, -0.03, math.nan])
def test_the_override_never_skips_the_stability_check(margin):
    three = ("limb_0", "limb_1", "limb_2")
    refused = safety.check_release("limb_0", three, margin, LIMITS, override=True)
    assert refused.code == "stability"
    assert "even with the override" in refused.message and "limb_1, limb_2" in refused.message


def test_release_of_the_last_grip_is_refused_even_with_override():
    result = safety.check_release("limb_2", ("limb_2",), math.nan, LIMITS, override=True)
    assert result.code == "too_few_grips" and "no grip" in result.message


@pytest.mark.parametrize("margin", [0.019, -0.01, math.nan])
def test_release_refused_when_the_remaining_stance_is_not_stable_enough(margin):
    result = safety.check_release("limb_3", ALL, margin, LIMITS)
    assert result.code == "stability" and "without limb_3" in result.message


def test_release_of_an_open_limb_is_refused():
    result = safety.check_release("limb_1", ("limb_0", "limb_2", "limb_3"), 0.05, LIMITS)
    assert result.code == "limb_not_gripping"


def test_joint_limits_refusal_names_the_joint_in_degrees():
    limits = {"limb_0_yaw": (-1.0, 1.0), "limb_0_wrist": (-2.0, 2.0)}
    assert safety.check_joint_limits({"limb_0_yaw": 0.99, "limb_0_wrist": 0.0}, limits).accepted
    result = safety.check_joint_limits({"limb_0_yaw": 0.99}, limits, margin_rad=0.02)
    assert result.code == "joint_limit" and "limb_0_yaw" in result.message and "°" in result.message
    assert safety.check_joint_limits({"limb_0_yaw": math.nan}, limits).code == "joint_limit"


def test_torque_check_uses_the_safety_factor():
    limits = {"a": 30.0, "b": 6.0}
    assert safety.check_torques({"a": 19.9, "b": -3.9}, limits, 1.5).accepted
    result = safety.check_torques({"a": 19.9, "b": -4.1}, limits, 1.5, "during the swing")
    assert result.code == "torque_limit"
    assert "b would need 4.10 N·m during the swing" in result.message
    assert safety.torque_margins_nm({"a": -10.0}, limits) == {"a": 20.0}


def test_faults_stop_motion_with_the_flags_named():
    assert safety.check_no_faults({}).accepted
    result = safety.check_no_faults({"limb_2_pitch2": ("overload",)})
    assert result.code == "fault" and "limb_2_pitch2 (overload)" in result.message


def test_jog_speed_limit():
    assert safety.check_jog_speed(0.05, LIMITS).accepted
    assert safety.check_jog_speed(0.051, LIMITS).code == "too_fast"


def test_reach_check_turns_an_ik_failure_into_a_refusal():
    def bad():
        raise UnreachableError("0.52 m from the shoulder, reach is 0.37 m")

    result, q = safety.check_reach("limb_0", bad, UnreachableError)
    assert result.code == "unreachable" and "0.52 m" in result.message and q is None
    result, q = safety.check_reach("limb_0", lambda: np.zeros(4), UnreachableError)
    assert result.accepted and q is not None


def test_limb_helpers():
    assert safety.limb_of("limb_3_gripper") == "limb_3"
    with pytest.raises(ValueError, match="limb_0"):
        safety.limb_of("base_imu")
    assert safety.check_limb("limb_4").code == "unknown_limb"


def test_every_refusal_code_is_declared_and_results_are_consistent():
    for code in ("unreachable", "joint_limit", "torque_limit", "stability", "too_few_grips",
                 "limb_not_selected", "limb_gripping", "busy", "fault", "not_confirmed",
                 "unknown_limb"):
        assert code in REFUSAL_CODES
    with pytest.raises(ValueError):
        CommandResult(True, "fault", "inconsistent")
    with pytest.raises(ValueError):
        CommandResult(False, "no_such_code", "")


def test_first_refusal_picks_the_first_failing_check():
    a = CommandResult.refuse("stability", "x")
    b = CommandResult.refuse("fault", "y")
    assert safety.first_refusal(CommandResult.ok(), a, b) is a
    assert safety.first_refusal(CommandResult.ok()).accepted


@pytest.mark.parametrize(
    "kwargs",
    [{"torque_safety_factor": 0.9}, {"min_stability_margin_m": -1}, {"min_grips": 0},
     {"max_jog_speed_m_s": 0}],
)
def test_limits_validate(kwargs):
    with pytest.raises(ValueError):
        safety.SafetyLimits(**kwargs)
