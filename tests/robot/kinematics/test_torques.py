"""Static joint torques: J^T f by virtual work, and the limb's weight by its potential energy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot import RobotDescription, load_robot_description
from robot.kinematics import (
    limb_chain,
    limb_com_in_base,
    limb_forward,
    limb_gravity_torques,
    limb_joint_torques,
    limb_link_masses,
)

_DESCRIPTION = load_robot_description()
_G = np.array([0.0, 0.0, -9.81])


def test_straight_limb_pitch_torque_by_hand(description: RobotDescription) -> None:
    limb = description.limb(0)
    geo = limb.geometry
    q = np.zeros(4)
    lever = geo.thigh_m + geo.shank_m + geo.wrist_to_palm_m
    # the foot pushes 10 N down on the world: the reaction lifts the foot, pitch1 must push down
    tau = limb_joint_torques(limb, q, [0.0, 0.0, -10.0])
    assert tau[1] == pytest.approx(-10.0 * lever)
    assert tau[2] == pytest.approx(-10.0 * (geo.shank_m + geo.wrist_to_palm_m))
    assert tau[3] == pytest.approx(-10.0 * geo.wrist_to_palm_m)
    assert tau[0] == pytest.approx(0.0, abs=1e-12)


def test_own_weight_of_a_straight_limb_by_hand(description: RobotDescription) -> None:
    limb = description.limb(0)
    m, geo = limb.masses, limb.geometry
    tau = limb_gravity_torques(limb, np.zeros(4), _G)
    moment = 9.81 * (
        m.thigh_kg * 0.5 * geo.thigh_m
        + m.shank_kg * (geo.thigh_m + 0.5 * geo.shank_m)
        + m.wrist_kg * (geo.thigh_m + geo.shank_m)
        + m.gripper_kg * (geo.thigh_m + geo.shank_m + 0.5 * geo.wrist_to_palm_m)
    )
    assert tau[1] == pytest.approx(moment)  # pitch1 lifts the limb: positive
    assert tau[3] == pytest.approx(9.81 * m.gripper_kg * 0.5 * geo.wrist_to_palm_m)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 3),
    st.lists(st.floats(-2.5, 2.5), min_size=4, max_size=4),
    st.lists(st.floats(-50, 50), min_size=3, max_size=3),
)
def test_foot_force_torques_by_virtual_work(
    limb_index: int, angles: list[float], force: list[float]
) -> None:
    limb = _DESCRIPTION.limbs[limb_index]
    q, f = np.array(angles), np.array(force)
    tau = limb_joint_torques(limb, q, f)
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        dp = limb_forward(limb, q + dq).foot_in_base - limb_forward(limb, q - dq).foot_in_base
        assert tau[j] == pytest.approx(f @ dp / (2 * h), abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 3), st.lists(st.floats(-2.5, 2.5), min_size=4, max_size=4))
def test_gravity_torques_are_the_potential_energy_gradient(
    limb_index: int, angles: list[float]
) -> None:
    limb = _DESCRIPTION.limbs[limb_index]
    q = np.array(angles)

    def potential(qq: np.ndarray) -> float:
        parts = limb_link_masses(limb, limb_chain(limb, qq))
        return float(sum(-mass * (_G @ pos) for mass, pos, _ in parts))

    tau = limb_gravity_torques(limb, q, _G)
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        assert tau[j] == pytest.approx((potential(q + dq) - potential(q - dq)) / (2 * h), abs=1e-6)


def test_limb_com_lies_between_shoulder_and_foot(description: RobotDescription) -> None:
    limb = description.limb(0)
    q = limb.nominal_stance.as_array()
    com = limb_com_in_base(limb, q)
    mount = np.array(limb.mount_xyz_in_base_m)
    foot = limb_forward(limb, q).foot_in_base
    assert 0.0 < np.linalg.norm(com[:2] - mount[:2]) < np.linalg.norm(foot[:2] - mount[:2])
