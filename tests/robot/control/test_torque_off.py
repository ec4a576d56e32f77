"""Torque off is refused while the robot hangs on the wall unless a person holds it (said
explicitly); its flags are real booleans. The high-level controller without a bus."""

from __future__ import annotations

import numpy as np
import pytest

from robot.control import commands as cmd
from robot.control._high_level import BusRequest, ControlView, HighLevelController
from robot.control._settings import ControlSettings
from robot.control._system import wall_base_pose

LIMBS = cmd.LIMB_NAMES


def _view(description, grip, torque_nm=None):
    positions: dict[str, float] = {}
    for limb in description.limbs:
        positions.update(zip(limb.joint_names, limb.nominal_stance.as_array().tolist(),
                             strict=True))
        positions[limb.gripper_name] = 0.0
    torques = ({} if torque_nm is None
               else dict.fromkeys(description.joint_names, float(torque_nm)))
    return ControlView(0.0, positions, np.asarray(wall_base_pose(description)), grip,
                       torques_nm=torques)


@pytest.fixture
def hlc(description):
    return HighLevelController(description, ControlSettings())


@pytest.mark.parametrize("torque_nm", [None, 1.2, -0.4])
def test_torque_off_while_hanging_is_refused_unless_a_person_holds_it(description, hlc,
                                                                      torque_nm):
    view = _view(description, dict.fromkeys(LIMBS, "verified"), torque_nm)
    refused = hlc.submit(cmd.TorqueOff(confirm=True), view)
    assert refused.code == "hanging" and "held_by_person=true" in refused.message
    assert "limb_0, limb_1, limb_2, limb_3" in refused.message
    assert hlc.bus_requests == []
    held = hlc.submit(cmd.TorqueOff(confirm=True, held_by_person=True), view)
    assert held.accepted and "a person holds the robot" in held.message
    assert hlc.bus_requests == [BusRequest("torque_off")]


def test_torque_off_of_a_supported_robot_needs_only_the_confirmation(description, hlc):
    off_the_wall = _view(description, dict.fromkeys(LIMBS, "open"), 1.5)
    assert hlc.submit(cmd.TorqueOff(confirm=True), off_the_wall).accepted
    resting = _view(description, dict.fromkeys(LIMBS, "verified"), 0.05)  # grips carry nothing
    assert hlc.submit(cmd.TorqueOff(confirm=True), resting).accepted
    assert hlc.submit(cmd.TorqueOff(held_by_person=True), resting).code == "not_confirmed"


@pytest.mark.parametrize("flags", [{"confirm": 1}, {"confirm": "true"},
                                   {"confirm": True, "held_by_person": 1}])
def test_torque_off_flags_must_be_booleans(flags):
    with pytest.raises(ValueError, match="must be true or false"):
        cmd.TorqueOff(**flags)


def test_the_release_override_must_be_a_boolean():
    with pytest.raises(ValueError, match="override must be true or false"):
        cmd.Release("limb_0", override=1)  # type: ignore[arg-type]
