"""A free foot that sags sideways into a taller rock's flank stops where it touches it."""

from __future__ import annotations

import numpy as np
import pytest

from robot import load_robot_description
from robot.kinematics import limb_chain
from robot.sim import ClimbingModel
from robot.sim._compliance import ClosedChain

_DESCRIPTION = load_robot_description()


@pytest.mark.parametrize("stone_m", [0.03, 0.008])
def test_a_sag_into_a_stones_flank_stops_at_the_flank_instead_of_lifting_the_foot(
    stone_m: float,
) -> None:
    """limb_0, let go on the flat 60° wall, sags about 10 mm, mostly along the wall. With a
    stone ``stone_m`` tall half way along that sag, the foot must stop at the stone's side: not
    be pushed out onto its top (30 mm: the pitch joints at their stall torque, an overload
    fault on seed 0's 3 m wall; 8 mm: lifted 7.6 mm and slid 6 mm, as limb_1 slid 40 mm from
    5.4 mm deep on seed 1's), nor be left inside it."""
    model = ClimbingModel(_DESCRIPTION)
    T = model.base_pose_world()
    R, o = T[:3, :3], T[:3, 3]
    limb = _DESCRIPTION.limb("limb_0")
    springs = model._springs["limb_0"]  # the servos holding the start pose
    normal = np.asarray(model._surface.normal, dtype=float)
    q_sagged, _, chain = ClosedChain(_DESCRIPTION, model.gravity_world).swing_angles(
        limb, springs, R, o)
    held = R @ limb_chain(limb, springs.q_motor).foot_in_base + o
    sag = R @ chain.foot_in_base + o - held
    along = sag - float(sag @ normal) * normal
    assert float(np.linalg.norm(along)) > 0.006  # the free limb's weight moves its foot

    base_height = float(held @ normal) - 0.0005  # the motors hold the foot just above it

    def height(point: np.ndarray) -> float:
        past = float((point - held) @ along) / float(along @ along)
        return base_height + (stone_m if past > 0.5 else 0.0)

    stepped = ClosedChain(_DESCRIPTION, model.gravity_world, floor=(normal, height))
    q, tau, rested = stepped.swing_angles(limb, springs, R, o)
    foot = R @ rested.foot_in_base + o
    depth = height(foot) - float(foot @ normal)
    assert depth < 1e-3  # not inside the stone
    assert float((foot - held) @ normal) < 0.002  # not lifted onto it
    stall = np.array([_DESCRIPTION.stall_torque_joint_nm(j) for j in limb.joint_names])
    assert np.all(np.abs(tau) < 0.5 * stall)  # the stone carries the rest of the weight
    # it went part of the way, then touched
    assert 0.0 < float((foot - held) @ along) / float(along @ along) <= 0.5
    assert not np.allclose(q, q_sagged)
