"""The gripping tumble stability margin, and the stance predictions built on statics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot.control._grip_stability import grip_stability_margin
from robot.control._prediction import StancePredictor
from robot.statics import solve_stance

SQUARE = np.array([[0.2, 0.2, 0.0], [-0.2, 0.2, 0.0], [-0.2, -0.2, 0.0], [0.2, -0.2, 0.0]])
DOWN = np.array([0.0, 0.0, -9.81])
UP = np.array([0.0, 0.0, 1.0])


def _margin(feet, com, *, gravity=DOWN, force=0.0, moment=0.0):
    return grip_stability_margin(feet, com, 10.0, gravity_world=gravity, outward_world=UP,
                                 holding_force_n=force, holding_moment_nm=moment)


def test_without_grip_on_a_floor_it_is_the_classic_tumble_margin():
    assert _margin(SQUARE, [0.0, 0.0, 0.1]) == pytest.approx(0.2)
    assert _margin(SQUARE, [0.15, 0.0, 0.1]) == pytest.approx(0.05)
    assert _margin(SQUARE, [0.3, 0.0, 0.1]) == pytest.approx(-0.1)  # outside: it tips


def test_grips_pulling_into_the_surface_add_margin():
    com_outside = [0.3, 0.0, 0.1]
    # tipping over the x = 0.2 edge is resisted by the two far feet, 0.4 m inside, pulling
    with_pull = _margin(SQUARE, com_outside, force=20.0)
    assert with_pull == pytest.approx(-0.1 + 2 * 20.0 * 0.4 / (10 * 9.81))
    assert with_pull > 0
    assert _margin(SQUARE, com_outside, moment=1.0) == pytest.approx(-0.1 + 4 / 98.1)


def test_on_a_vertical_wall_only_the_grips_hold():
    wall = SQUARE[:, [0, 2, 1]]  # the feet on a vertical wall (the x-z plane), out along +y
    wall_up = np.array([0.0, 1.0, 0.0])
    com = np.array([0.0, 0.15, 0.0])  # 15 cm out of the wall
    bare = grip_stability_margin(wall, com, 10.0, gravity_world=DOWN, outward_world=wall_up,
                                 holding_force_n=0.0, holding_moment_nm=0.0)
    assert bare == pytest.approx(-0.15)  # the weight's lever about the top edge
    gripped = grip_stability_margin(wall, com, 10.0, gravity_world=DOWN, outward_world=wall_up,
                                    holding_force_n=75.0, holding_moment_nm=5.0)
    assert gripped > 0.5


def test_fewer_than_three_feet_have_no_margin():
    assert math.isnan(_margin(SQUARE[:2], [0, 0, 0.1]))
    assert math.isnan(_margin(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), [0, 0, 0.1]))


def test_predicted_torques_are_the_statics_solution_with_the_given_angles(description):
    predictor = StancePredictor(description, DOWN)
    T = np.eye(4)
    q = {limb.name: limb.nominal_stance.as_array() for limb in description.limbs}
    stance = ["limb_0", "limb_1", "limb_2", "limb_3"]
    feet = predictor.feet_world(T, q, stance)
    expected = solve_stance(description, T, feet, DOWN, joint_positions=q,
                            distribution="torque").joint_torques
    assert predictor.torques_nm(T, q, stance) == pytest.approx(expected)
    margins = predictor.margins_nm(expected)
    for name, tau in expected.items():
        assert margins[name] == pytest.approx(description.stall_torque_joint_nm(name) - abs(tau))
    # on a level floor, standing on four feet, the grip and the plain margin agree in sign
    assert predictor.margin_m(T, q, stance) > 0 and predictor.tumble_margin_m(T, q, stance) > 0
    assert math.isnan(predictor.margin_m(T, q, stance[:2]))
