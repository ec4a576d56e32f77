"""Stability on fewer than three grips (the release override's check): the line and point
margins, against the polygon margin and the statics of the nominal stance on 60°."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import robot
from robot.control._prediction import StancePredictor
from robot.control._support import stance_support_margin_m, support_margin_m
from robot.control._system import wall_base_pose
from robot.statics import robot_com_world

LIMBS = ("limb_0", "limb_1", "limb_2", "limb_3")


@pytest.fixture(scope="module")
def nominal():
    description = robot.load_robot_description()
    T = wall_base_pose(description)
    predictor = StancePredictor(description, (0.0, 0.0, -9.81))
    q = {limb.name: limb.nominal_stance.as_array() for limb in description.limbs}
    return predictor, T, q


def margin(nominal, stance):
    predictor, T, q = nominal
    return stance_support_margin_m(predictor, T, q, stance)


def test_three_grips_or_more_is_the_polygon_margin(nominal):
    predictor, T, q = nominal
    for stance in itertools.combinations(LIMBS, 3):
        assert margin(nominal, stance) == predictor.margin_m(T, q, stance)


def test_two_grips_hold_on_the_diagonals_and_the_rear_pair_not_on_a_side_or_the_front(nominal):
    """Diagonal: gravity's moment about the line (6.4 N·m) is under the two grips' counted
    moments (2 x 5 N·m); on a side pair the body's weight off the line is not."""
    assert margin(nominal, ("limb_0", "limb_2")) == pytest.approx(0.0383, abs=5e-4)
    assert margin(nominal, ("limb_1", "limb_3")) == pytest.approx(0.0383, abs=5e-4)
    assert margin(nominal, ("limb_1", "limb_2")) > 0.05
    assert margin(nominal, ("limb_2", "limb_3")) < 0
    assert margin(nominal, ("limb_0", "limb_1")) < 0
    assert margin(nominal, ("limb_0", "limb_3")) < -0.1


def test_two_grip_margin_is_the_worst_axis_by_hand(nominal):
    predictor, T, q = nominal
    feet = predictor.feet_world(T, q, ["limb_0", "limb_2"])
    com, mass = robot_com_world(predictor.description, T, q)
    weight = mass * np.array([0.0, 0.0, -9.81])
    along = feet["limb_2"] - feet["limb_0"]
    along /= np.linalg.norm(along)
    about_line = float(np.cross(com - feet["limb_0"], weight) @ along)
    by_hand = (2 * predictor.holding_moment_nm - abs(about_line)) / np.linalg.norm(weight)
    assert margin(nominal, ("limb_0", "limb_2")) == pytest.approx(by_hand, rel=1e-9)


def test_one_grip_never_holds_the_robot_and_none_is_minus_infinity(nominal):
    for limb in LIMBS:
        assert margin(nominal, (limb,)) < 0
    assert support_margin_m(np.zeros((0, 3)), np.zeros(3), 9.7, gravity_world=(0, 0, -9.81),
                            outward_world=(0, 0, 1), holding_force_n=75,
                            holding_moment_nm=5) == -math.inf


def test_on_a_level_floor_one_grip_under_the_com_holds_by_its_moment():
    level = support_margin_m(np.array([[0.0, 0.0, 0.0]]), np.array([0.0, 0.0, 0.1]), 10.0,
                             gravity_world=(0, 0, -9.81), outward_world=(0, 0, 1),
                             holding_force_n=75, holding_moment_nm=5)
    assert level == pytest.approx(5 / 98.1)
