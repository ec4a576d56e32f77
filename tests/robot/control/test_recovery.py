"""Every fault state has a way back to four grips (docs/architecture.md, "Ways back"): the
high-level controller's rules without a bus."""

from __future__ import annotations

import numpy as np
import pytest

from robot.control import commands as cmd
from robot.control._high_level import BusRequest, ControlView, HighLevelController
from robot.control._settings import ControlSettings
from robot.control._system import wall_base_pose
from robot.control._task_space import point_base_to_world
from robot.kinematics import limb_forward

LIMBS = cmd.LIMB_NAMES


def _positions(description):
    positions: dict[str, float] = {}
    for limb in description.limbs:
        positions.update(zip(limb.joint_names, limb.nominal_stance.as_array().tolist(),
                             strict=True))
        positions[limb.gripper_name] = 0.0
    return positions


def _view(description, open_limbs=(), faults=None):
    grip = {limb: ("open" if limb in open_limbs else "verified") for limb in LIMBS}
    return ControlView(0.0, _positions(description), np.asarray(wall_base_pose(description)),
                       grip, faults=faults or {})


def _foothold(description, limb, up_m=0.0):
    T = np.asarray(wall_base_pose(description))
    spec = description.limb(limb)
    foot = point_base_to_world(T, limb_forward(spec, spec.nominal_stance.as_array()).foot_in_base)
    point = foot + up_m * T[:3, 0]
    return cmd.SetFoothold(limb, tuple(point.tolist()), tuple(T[:3, 2].tolist()))


@pytest.fixture
def hlc(description):
    controller = HighLevelController(description, ControlSettings())
    return controller


def test_the_swing_limb_may_regrip_while_a_stance_joint_is_faulted_if_the_others_carry(
    description, hlc
):
    """limb_0 swings, limb_2's pitch1 overloads: limb_1 and limb_3 (a diagonal) carry the
    robot, so limb_0 may swing back and grip, or limb_2 be rebooted first."""
    view = _view(description, ("limb_0",), {"limb_2_pitch1": ("overload",)})
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    swing = hlc.submit(_foothold(description, "limb_0", 0.01), view)
    assert swing.accepted, swing.message
    hlc.motion = None
    jog = hlc.submit(cmd.JogLimb("limb_0", (0.0, 0.0, 0.01)), view)
    assert jog.accepted, jog.message
    hlc.motion = None
    assert hlc.submit(cmd.MoveBase((0.0, 0.01, 0.0)), view).code == "fault"  # the base waits
    reboot = hlc.submit(cmd.RebootJoint("limb_2_pitch1"), view)
    assert reboot.accepted and "limb_1, limb_3 carry the load" in reboot.message
    assert hlc.bus_requests == [BusRequest("reboot", "limb_2_pitch1")]


def test_a_stance_fault_the_others_cannot_carry_is_rebooted_into_the_stance_it_restores(
    description, hlc
):
    """limb_0 swings, limb_1's pitch1 overloads: limb_2 and limb_3 (one side) cannot carry
    the robot, so limb_0 may not move; but limb_1 grips, and once its joint holds again the
    stance limb_1, limb_2, limb_3 carries the robot: the reboot is the way back."""
    view = _view(description, ("limb_0",), {"limb_1_pitch1": ("overload",)})
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    swing = hlc.submit(_foothold(description, "limb_0", 0.01), view)
    assert swing.code == "fault" and "limb_2, limb_3 alone would not hold" in swing.message
    reboot = hlc.submit(cmd.RebootJoint("limb_1_pitch1"), view)
    assert reboot.accepted, reboot.message
    assert "once its torque is back, limb_2, limb_3, limb_1 carry the robot" in reboot.message


def test_a_faulted_swing_limb_is_rebooted_while_the_stance_carries_it(description, hlc):
    view = _view(description, ("limb_0",), {"limb_0_pitch2": ("overload",)})
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    assert hlc.submit(_foothold(description, "limb_0", 0.01), view).code == "fault"
    reboot = hlc.submit(cmd.RebootJoint("limb_0_pitch2"), view)
    assert reboot.accepted and "limb_1, limb_2, limb_3 carry the load" in reboot.message


def test_a_gripper_servo_is_rebooted_at_any_time_its_worm_holds_the_grip(description, hlc):
    view = _view(description, ("limb_0", "limb_1"), {"limb_2_gripper": ("overheating",)})
    reboot = hlc.submit(cmd.RebootJoint("limb_2_gripper"), view)
    assert reboot.accepted and "worm gear holds" in reboot.message


def test_with_a_silent_bus_nothing_moves(description, hlc):
    view = _view(description, ("limb_0",), {"bus": ("no fresh servo readings for 2.1 s",)})
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    refused = hlc.submit(_foothold(description, "limb_0", 0.01), view)
    assert refused.code == "fault" and "bus" in refused.message


def test_a_reboot_with_no_way_back_says_which_grip_to_make_first(description, hlc):
    view = _view(description, ("limb_1", "limb_2"), {"limb_1_pitch1": ("overload",)})
    refused = hlc.submit(cmd.RebootJoint("limb_1_pitch1"), view)
    assert refused.code == "too_few_grips" and "grip limb_2 first" in refused.message
    assert hlc.bus_requests == []
