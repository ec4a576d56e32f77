"""Stance statics with answers known in advance: symmetry, force and moment balance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot import RobotDescription, StaticsError, UnknownNameError, UnreachableError
from robot.kinematics import limb_chain, limb_forward, limb_link_masses
from robot.statics import GRAVITY_WORLD, solve_stance


def _wall_pose(incline_deg: float, base_height_m: float) -> np.ndarray:
    """Base on the architecture's wall: x up-slope, z along the outward normal."""
    a = math.radians(incline_deg)
    x = np.array([0.0, math.cos(a), math.sin(a)])
    z = np.array([0.0, -math.sin(a), math.cos(a)])
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = base_height_m * z
    return T


def _nominal_feet_world(description: RobotDescription, T: np.ndarray) -> dict[str, np.ndarray]:
    return {
        limb.name: T[:3, :3] @ limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base
        + T[:3, 3]
        for limb in description.limbs
    }


def _skew_moment(points: dict[str, np.ndarray], forces: dict[str, np.ndarray], about: np.ndarray):
    return sum(np.cross(points[n] - about, forces[n]) for n in forces)


def test_symmetric_flat_stance_shares_the_weight_equally(description: RobotDescription) -> None:
    T = np.eye(4)
    sol = solve_stance(description, T, _nominal_feet_world(description, T),
                       distribution="least_norm")
    weight = description.total_mass_kg * 9.81
    for force in sol.foot_forces_world.values():
        np.testing.assert_allclose(force, [0.0, 0.0, weight / 4], atol=1e-9)
    for suffix in ("yaw", "pitch1", "pitch2", "wrist"):
        values = [sol.joint_torques[f"limb_{i}_{suffix}"] for i in range(4)]
        np.testing.assert_allclose(values, values[0], atol=1e-9)
    assert sol.joint_torques["limb_0_yaw"] == pytest.approx(0.0, abs=1e-9)
    assert sol.residual < 1e-9


@pytest.mark.parametrize(
    "feet_used", [("limb_0", "limb_1", "limb_2", "limb_3"), ("limb_0", "limb_2", "limb_3")]
)
def test_forces_and_moments_balance_on_the_wall(
    description: RobotDescription, feet_used: tuple[str, ...]
) -> None:
    T = _wall_pose(60.0, 0.1714)
    feet = {n: p for n, p in _nominal_feet_world(description, T).items() if n in feet_used}
    sol = solve_stance(description, T, feet, GRAVITY_WORLD)
    total = sum(sol.foot_forces_world.values())
    np.testing.assert_allclose(total, -description.total_mass_kg * GRAVITY_WORLD, atol=1e-9)
    moment = _skew_moment(feet, sol.foot_forces_world, sol.com_world) + sum(
        sol.foot_moments_world.values()
    )
    np.testing.assert_allclose(moment, 0.0, atol=1e-7)
    assert set(sol.foot_forces_world) == set(feet_used)
    assert sol.total_mass_kg == pytest.approx(description.total_mass_kg)


def test_two_feet_need_grip_moments_never_about_the_palm_normal(
    description: RobotDescription,
) -> None:
    T = _wall_pose(60.0, 0.1714)
    feet = {
        n: p for n, p in _nominal_feet_world(description, T).items() if n in ("limb_0", "limb_2")
    }
    sol = solve_stance(description, T, feet, distribution="least_norm")
    assert sol.residual < 1e-9
    moment = _skew_moment(feet, sol.foot_forces_world, sol.com_world) + sum(
        sol.foot_moments_world.values()
    )
    np.testing.assert_allclose(moment, 0.0, atol=1e-9)
    wall_normal = T[:3, 2]
    for name in feet:
        assert np.linalg.norm(sol.foot_moments_world[name]) > 0.1
        assert float(sol.foot_moments_world[name] @ wall_normal) == pytest.approx(0.0, abs=1e-9)


def test_joint_torques_by_virtual_work(description: RobotDescription) -> None:
    """tau . dq = -(F . dfoot) - sum(m g . dcom_k) for each stance limb, by finite differences."""
    T = _wall_pose(60.0, 0.1714)
    sol = solve_stance(description, T, _nominal_feet_world(description, T),
                       distribution="least_norm")
    assert all(np.linalg.norm(m) == 0.0 for m in sol.foot_moments_world.values())
    rotation = T[:3, :3]
    g_base = rotation.T @ GRAVITY_WORLD
    h = 1e-6
    for limb in description.limbs:
        q = sol.joint_positions[limb.name]
        force_base = rotation.T @ sol.foot_forces_world[limb.name]
        tau = np.array([sol.joint_torques[n] for n in limb.joint_names])
        for j in range(4):
            dq = np.zeros(4)
            dq[j] = h

            def work(qq: np.ndarray) -> float:
                chain = limb_chain(limb, qq)
                gravity = sum(m * (g_base @ p) for m, p, _ in limb_link_masses(limb, chain))
                return float(force_base @ chain.foot_in_base + gravity)

            expected = -(work(q + dq) - work(q - dq)) / (2 * h)
            assert tau[j] == pytest.approx(expected, abs=1e-6)


def test_ik_is_used_when_no_joint_angles_are_given(description: RobotDescription) -> None:
    T = _wall_pose(60.0, 0.1714)
    feet = _nominal_feet_world(description, T)
    q = {limb.name: limb.nominal_stance.as_array() for limb in description.limbs}
    a = solve_stance(description, T, feet)
    b = solve_stance(description, T, feet, joint_positions=q)
    for name in description.joint_names:
        assert a.joint_torques[name] == pytest.approx(b.joint_torques[name], abs=1e-5)


def test_pitch_torques_on_the_wall_are_within_the_servo_limits(
    description: RobotDescription,
) -> None:
    T = _wall_pose(60.0, 0.1714)
    sol = solve_stance(description, T, _nominal_feet_world(description, T))
    worst = max(
        abs(sol.joint_torques[n]) / description.stall_torque_joint_nm(n) for n in sol.joint_torques
    )
    assert 0.0 < worst < 1.0


def test_bad_input_is_refused(description: RobotDescription) -> None:
    T = np.eye(4)
    feet = _nominal_feet_world(description, T)
    with pytest.raises(StaticsError, match="no stance foot"):
        solve_stance(description, T, {})
    with pytest.raises(UnknownNameError, match="limb_0"):
        solve_stance(description, T, {"limb_9": feet["limb_0"]})
    with pytest.raises(StaticsError, match="4x4"):
        solve_stance(description, np.eye(3), feet)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(StaticsError, match="rotation"):
        solve_stance(description, bad, feet)
    with pytest.raises(UnreachableError, match="limb_1"):
        solve_stance(description, T, {**feet, "limb_1": np.array([-2.0, 2.0, -0.17])})
