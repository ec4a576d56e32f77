"""The Jacobians against finite differences of FK, at random configurations."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from robot import load_robot_description
from robot.kinematics import limb_angular_jacobian, limb_forward, limb_jacobian

_DESCRIPTION = load_robot_description()
_ANGLES = st.lists(st.floats(-2.5, 2.5), min_size=4, max_size=4)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 3), _ANGLES)
def test_foot_jacobian_matches_finite_differences(limb_index: int, angles: list[float]) -> None:
    limb = _DESCRIPTION.limbs[limb_index]
    q = np.array(angles)
    jac = limb_jacobian(limb, q)
    h = 1e-6
    numeric = np.zeros((3, 4))
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        numeric[:, j] = (
            limb_forward(limb, q + dq).foot_in_base - limb_forward(limb, q - dq).foot_in_base
        ) / (2 * h)
    np.testing.assert_allclose(jac, numeric, atol=1e-8)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 3), _ANGLES)
def test_angular_jacobian_turns_the_palm_normal(limb_index: int, angles: list[float]) -> None:
    limb = _DESCRIPTION.limbs[limb_index]
    q = np.array(angles)
    normal = limb_forward(limb, q).palm_normal_in_base
    jac_w = limb_angular_jacobian(limb, q)
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        numeric = (
            limb_forward(limb, q + dq).palm_normal_in_base
            - limb_forward(limb, q - dq).palm_normal_in_base
        ) / (2 * h)
        np.testing.assert_allclose(np.cross(jac_w[:, j], normal), numeric, atol=1e-8)
