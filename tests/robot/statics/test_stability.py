"""Tumble stability margin on support polygons whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot import StaticsError
from robot.statics import tumble_stability_margin

_SQUARE = np.array([[0.2, 0.2, 0.0], [-0.2, 0.2, 0.0], [-0.2, -0.2, 0.0], [0.2, -0.2, 0.0]])
_DOWN = np.array([0.0, 0.0, -9.81])


def test_centred_com_has_half_the_side() -> None:
    assert tumble_stability_margin(_SQUARE, [0.0, 0.0, 0.15], _DOWN) == pytest.approx(0.2)


def test_off_centre_com_is_nearer_one_edge() -> None:
    assert tumble_stability_margin(_SQUARE, [0.15, 0.05, 0.3], _DOWN) == pytest.approx(0.05)


def test_com_outside_is_negative() -> None:
    assert tumble_stability_margin(_SQUARE, [0.5, 0.0, 0.1], _DOWN) == pytest.approx(-0.3)
    # outside past a corner: the distance to the corner
    assert tumble_stability_margin(_SQUARE, [0.5, 0.6, 0.1], _DOWN) == pytest.approx(-0.5)


def test_tilted_gravity_shifts_the_projection_downhill() -> None:
    tilt = math.radians(30.0)
    g = 9.81 * np.array([math.sin(tilt), 0.0, -math.cos(tilt)])
    height = 0.15
    margin = tumble_stability_margin(_SQUARE, [0.0, 0.0, height], g)
    assert margin == pytest.approx(0.2 - height * math.tan(tilt))


def test_point_order_and_triangles() -> None:
    shuffled = _SQUARE[[2, 0, 3, 1]]
    assert tumble_stability_margin(shuffled, [0.0, 0.0, 0.1], _DOWN) == pytest.approx(0.2)
    triangle = _SQUARE[:3]
    # the hypotenuse runs through the centre: the COM sits on an edge
    assert tumble_stability_margin(triangle, [0.0, 0.0, 0.1], _DOWN) == pytest.approx(
        0.0, abs=1e-12
    )
    assert tumble_stability_margin(triangle, [-0.1, 0.1, 0.1], _DOWN) == pytest.approx(0.1)


def test_fewer_than_three_feet_give_no_positive_margin() -> None:
    two = _SQUARE[[0, 2]]
    assert tumble_stability_margin(two, [0.0, 0.0, 0.1], _DOWN) == pytest.approx(0.0, abs=1e-12)
    assert tumble_stability_margin(two, [0.1, -0.1, 0.1], _DOWN) == pytest.approx(
        -0.1 * math.sqrt(2)
    )
    assert tumble_stability_margin(_SQUARE[:1], [0.2, 0.0, 0.1], _DOWN) == pytest.approx(-0.2)


def test_gravity_in_the_support_plane_is_minus_infinity() -> None:
    assert tumble_stability_margin(_SQUARE, [0.0, 0.0, 0.1], [0.0, -9.81, 0.0]) == -math.inf


def test_bad_input_is_refused() -> None:
    with pytest.raises(StaticsError, match="n>=1"):
        tumble_stability_margin(np.zeros((0, 3)), [0.0, 0.0, 0.0], _DOWN)
    with pytest.raises(StaticsError, match="gravity"):
        tumble_stability_margin(_SQUARE, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
