"""The sag feed-forward against the simulated world's own compliant servos."""

from __future__ import annotations

import numpy as np
import pytest

import robot
from robot.control._high_level import joint_compliance_rad_per_nm
from robot.control._sag import free_limb_sag_offset
from robot.sim._compliance import (
    DEFAULT_P_GAIN,
    ClosedChain,
    JointSprings,
    horn_stiffness_nm_per_rad,
)

GRAVITY_WORLD = np.array([0.0, 0.0, -9.81])


def _world_springs(description: robot.RobotDescription, limb: str,
                   q_motor: np.ndarray) -> JointSprings:
    """The world's springs, from its own stiffness model (not the controller's compliance)."""
    spec = description.limb(limb)
    stiffness, limits = [], []
    for name in spec.joint_names:
        joint = description.joint(name)
        stall = description.servo_model(joint.model).stall_torque_nm
        horn = horn_stiffness_nm_per_rad(stall, DEFAULT_P_GAIN)
        stiffness.append(horn * joint.reduction ** 2 * joint.efficiency)
        limits.append(stall * joint.reduction * joint.efficiency)
    return JointSprings(np.asarray(q_motor, dtype=float), np.array(stiffness), np.array(limits))


@pytest.mark.parametrize("limb", ["limb_0", "limb_3"])
@pytest.mark.parametrize("tilt_deg", [0.0, 60.0, 90.0])
def test_an_offset_goal_lands_the_free_limb_on_the_wanted_angles(
    description: robot.RobotDescription, limb: str, tilt_deg: float
) -> None:
    tilt = np.radians(tilt_deg)
    R_world_base = np.array([[np.cos(tilt), 0.0, np.sin(tilt)], [0.0, 1.0, 0.0],
                             [-np.sin(tilt), 0.0, np.cos(tilt)]])
    world = ClosedChain(description, GRAVITY_WORLD)
    wanted = np.array([0.1, 0.5, -1.4, -0.6])
    spec = description.limb(limb)
    sagged, _, _ = world.swing_angles(spec, _world_springs(description, limb, wanted),
                                      R_world_base)
    offset = free_limb_sag_offset(description, limb, joint_compliance_rad_per_nm(description),
                                  R_world_base.T @ GRAVITY_WORLD)
    landed, _, _ = world.swing_angles(
        spec, _world_springs(description, limb, wanted + offset(wanted)), R_world_base)
    sag = np.abs(sagged - wanted).max()
    assert sag > 2e-3  # without it the unreduced yaw or a pitch sags by mrad (a cm of foot)
    assert np.abs(landed - wanted).max() < 0.05 * sag
