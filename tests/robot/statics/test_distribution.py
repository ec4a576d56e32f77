"""The torque-aware split of the robot's weight over its grips (robot/statics/_distribution.py):
equilibrium, the grips' capacities, and lower joint loads than least-norm forces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot import RobotDescription, StaticsError
from robot.kinematics import limb_forward
from robot.statics import GRAVITY_WORLD, solve_stance

ALL = ("limb_0", "limb_1", "limb_2", "limb_3")


def _wall_pose(incline_deg: float = 60.0, base_height_m: float = 0.1714) -> np.ndarray:
    a = math.radians(incline_deg)
    x = np.array([0.0, math.cos(a), math.sin(a)])
    z = np.array([0.0, -math.sin(a), math.cos(a)])
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = base_height_m * z
    return T


def _feet(description: RobotDescription, T: np.ndarray, limbs=ALL) -> dict[str, np.ndarray]:
    return {
        limb.name: T[:3, :3] @ limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base
        + T[:3, 3]
        for limb in description.limbs
        if limb.name in limbs
    }


def _ratio(description: RobotDescription, torques: dict[str, float], limbs) -> float:
    return max(
        abs(tau) / description.stall_torque_joint_nm(name)
        for name, tau in torques.items()
        if name.rsplit("_", 1)[0] in limbs
    )


def _balance(sol, feet) -> tuple[np.ndarray, np.ndarray]:
    force = sum(sol.foot_forces_world.values()) + sol.total_mass_kg * GRAVITY_WORLD
    moment = sum(
        np.cross(feet[n] - sol.com_world, f) + sol.foot_moments_world[n]
        for n, f in sol.foot_forces_world.items()
    )
    return force, moment


@pytest.mark.parametrize(
    "stance", [ALL, ("limb_1", "limb_2", "limb_3"), ("limb_0", "limb_2", "limb_3"),
               ("limb_2", "limb_3")]
)
def test_the_split_balances_the_robot_within_the_grips(description, stance) -> None:
    T = _wall_pose()
    feet = _feet(description, T, stance)
    sol = solve_stance(description, T, feet, distribution="torque")
    force, moment = _balance(sol, feet)
    np.testing.assert_allclose(force, 0.0, atol=1e-6)
    np.testing.assert_allclose(moment, 0.0, atol=1e-6)
    assert sol.within_capacity and sol.residual == 0.0
    grip = description.gripper
    rotation = T[:3, :3]
    for name, f in sol.foot_forces_world.items():
        normal = rotation[:, 2]  # nominal palms lie flat on the wall
        m = sol.foot_moments_world[name]
        assert -float(f @ normal) <= grip.holding_force_n + 1e-6
        shear = f - float(f @ normal) * normal
        assert np.linalg.norm(shear) <= grip.holding_force_n + 1e-6
        assert abs(float(m @ normal)) < 1e-6  # the palm's yaw is passive
        assert np.linalg.norm(m) <= grip.holding_moment_nm + 1e-6
    # the reported load ratio is the largest stance-joint |tau| / stall torque
    assert sol.load_ratio == pytest.approx(_ratio(description, sol.joint_torques, stance), rel=1e-4)


@pytest.mark.parametrize("stance", [ALL, ("limb_1", "limb_2", "limb_3"), ("limb_2", "limb_3")])
def test_joints_carry_less_than_with_least_norm_forces(description, stance) -> None:
    T = _wall_pose()
    feet = _feet(description, T, stance)
    torque = solve_stance(description, T, feet, distribution="torque")
    least = solve_stance(description, T, feet, distribution="least_norm")
    assert _ratio(description, torque.joint_torques, stance) < 0.8 * _ratio(
        description, least.joint_torques, stance
    )


def test_least_norm_shears_every_foot_up_the_slope_and_loads_the_yaws(description) -> None:
    """The old split's figures (issue #11): 20.6 N up-slope on each foot, yaw joints the worst."""
    T = _wall_pose()
    feet = _feet(description, T)
    least = solve_stance(description, T, feet, distribution="least_norm")
    up = T[:3, 0]
    for f in least.foot_forces_world.values():
        assert float(f @ up) == pytest.approx(20.6, abs=0.1)
    yaw_least = max(abs(least.joint_torques[f"{n}_yaw"]) for n in ALL)
    torque = solve_stance(description, T, feet, distribution="torque")
    yaw_torque = max(abs(torque.joint_torques[f"{n}_yaw"]) for n in ALL)
    assert yaw_torque < 0.5 * yaw_least


def test_a_weak_grip_is_given_less_and_the_others_take_it(description) -> None:
    T = _wall_pose()
    feet = _feet(description, T)
    weak = {"limb_0": (8.0, 0.5)}
    sol = solve_stance(description, T, feet, distribution="torque", grip_capacity=weak)
    normal = T[:3, 2]
    f0 = sol.foot_forces_world["limb_0"]
    assert -float(f0 @ normal) <= 8.0 + 1e-6
    shear = f0 - float(f0 @ normal) * normal
    assert np.all(np.abs(shear) <= 8.0 + 1e-6)
    assert np.linalg.norm(sol.foot_moments_world["limb_0"]) <= 0.5 + 1e-6
    force, moment = _balance(sol, feet)
    np.testing.assert_allclose(force, 0.0, atol=1e-6)
    np.testing.assert_allclose(moment, 0.0, atol=1e-6)
    assert sol.within_capacity


def test_grips_too_weak_to_hold_are_reported(description) -> None:
    T = _wall_pose()
    feet = _feet(description, T)
    sol = solve_stance(description, T, feet, distribution="torque",
                       grip_capacity=dict.fromkeys(ALL, (5.0, 0.1)))
    assert not sol.within_capacity
    force, moment = _balance(sol, feet)  # still the statics of the robot
    np.testing.assert_allclose(force, 0.0, atol=1e-6)
    np.testing.assert_allclose(moment, 0.0, atol=1e-6)


@pytest.mark.parametrize("stance", [ALL, ("limb_1", "limb_2", "limb_3")])
def test_the_quadratic_split_has_the_least_sum_of_squared_relative_loads(description,
                                                                          stance) -> None:
    """Any other balancing split (the minimax one, least-norm) loads the joints more in sum."""
    T = _wall_pose()
    feet = _feet(description, T, stance)

    def squares(sol) -> float:
        return sum((tau / description.stall_torque_joint_nm(name)) ** 2
                   for name, tau in sol.joint_torques.items()
                   if name.rsplit("_", 1)[0] in stance)

    quadratic = solve_stance(description, T, feet, distribution="torque")
    for other in ("minimax", "least_norm"):
        rival = solve_stance(description, T, feet, distribution=other)  # type: ignore[arg-type]
        assert squares(quadratic) < squares(rival)
    yaw = max(abs(quadratic.joint_torques[f"{n}_yaw"]) for n in stance)
    assert yaw < 1.0  # the unreduced yaw joints are left almost unloaded


def test_bad_arguments_are_refused(description) -> None:
    T = _wall_pose()
    feet = _feet(description, T)
    with pytest.raises(StaticsError, match="distribution"):
        solve_stance(description, T, feet, distribution="fancy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="limb_1: grip capacity"):
        solve_stance(description, T, feet, distribution="torque",
                     grip_capacity={"limb_1": (-1.0, 1.0)})
