"""Inverse kinematics: IK(FK(q)) = q across the workspace, and clear refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from robot import LimbDescription, RobotDescription, UnreachableError, load_robot_description
from robot.kinematics import limb_forward, limb_inverse

_DESCRIPTION = load_robot_description()


@st.composite
def limb_and_q(draw: st.DrawFn) -> tuple[LimbDescription, np.ndarray]:
    limb = _DESCRIPTION.limbs[draw(st.integers(0, 3))]
    q = np.array(
        [draw(st.floats(float(lo), float(hi))) for lo, hi in zip(limb.lower_rad, limb.upper_rad)]
    )
    return limb, q


@settings(max_examples=400, deadline=None)
@given(limb_and_q())
def test_ik_inverts_fk_across_the_workspace(case: tuple[LimbDescription, np.ndarray]) -> None:
    limb, q = case
    fk = limb_forward(limb, q)
    rel = fk.foot_in_base - np.array(limb.mount_xyz_in_base_m)
    assume(math.hypot(rel[0], rel[1]) > 1e-3)  # on the yaw axis the yaw is undefined
    solved = limb_inverse(limb, fk.foot_in_base, fk.palm_normal_in_base)
    np.testing.assert_allclose(solved, q, atol=1e-6)


def test_normal_out_of_the_limb_plane_gives_the_closest_palm(description: RobotDescription) -> None:
    limb = description.limb(0)
    foot = limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base
    tangential = np.array([-math.sin(math.pi / 4), math.cos(math.pi / 4), 0.0])
    normal = np.array([0.0, 0.0, 1.0]) + 0.7 * tangential  # tilted sideways, out of the plane
    q = limb_inverse(limb, foot, normal)
    fk = limb_forward(limb, q)
    np.testing.assert_allclose(fk.foot_in_base, foot, atol=1e-9)
    np.testing.assert_allclose(fk.palm_normal_in_base, [0.0, 0.0, 1.0], atol=1e-9)


def test_tilted_in_plane_normal_is_met_exactly(description: RobotDescription) -> None:
    limb = description.limb(2)
    foot = limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base
    radial = np.array([math.cos(limb.mount_yaw_rad), math.sin(limb.mount_yaw_rad), 0.0])
    normal = np.array([0.0, 0.0, 1.0]) + 0.4 * radial
    normal /= np.linalg.norm(normal)
    fk = limb_forward(limb, limb_inverse(limb, foot, normal))
    np.testing.assert_allclose(fk.palm_normal_in_base, normal, atol=1e-9)


def test_far_target_says_out_of_reach(description: RobotDescription) -> None:
    limb = description.limb(0)
    with pytest.raises(UnreachableError, match=r"limb_0: .*beyond the limb's reach"):
        limb_inverse(limb, [0.6, 0.6, -0.17], [0.0, 0.0, 1.0])


def test_target_past_a_joint_limit_names_the_joint(description: RobotDescription) -> None:
    limb = description.limb(0)
    # straight sideways from the front-left mount: yaw would need +pi/4 + pi/2 past its 1.3 rad
    mount = np.array(limb.mount_xyz_in_base_m)
    target = mount + np.array([-0.2, 0.0, -0.17])
    pattern = r"limb_0_yaw would be .* limits \[-1\.300, 1\.300\]"
    with pytest.raises(UnreachableError, match=pattern):
        limb_inverse(limb, target, [0.0, 0.0, 1.0])


def test_target_above_the_pitch1_range_names_pitch1(description: RobotDescription) -> None:
    limb = description.limb(1)
    # pitch1 at 1.9 rad (limit 1.6): the knee-up solution breaks pitch1, knee-down breaks pitch2
    fk = limb_forward(limb, [0.0, 1.9, -0.5, 0.0])
    with pytest.raises(UnreachableError, match=r"limb_1_pitch1 would be 1\.900 rad"):
        limb_inverse(limb, fk.foot_in_base, fk.palm_normal_in_base)
    q = limb_inverse(limb, fk.foot_in_base, fk.palm_normal_in_base, check_limits=False)
    np.testing.assert_allclose(q, [0.0, 1.9, -0.5, 0.0], atol=1e-9)


def test_normal_perpendicular_to_the_limb_plane_is_refused(description: RobotDescription) -> None:
    limb = description.limb(0)
    foot = limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base
    tangential = [-math.sin(math.pi / 4), math.cos(math.pi / 4), 0.0]
    with pytest.raises(UnreachableError, match="perpendicular to the limb plane"):
        limb_inverse(limb, foot, tangential)


def test_degenerate_inputs_are_refused(description: RobotDescription) -> None:
    limb = description.limb(0)
    with pytest.raises(UnreachableError, match="zero length"):
        limb_inverse(limb, [0.2, 0.2, -0.1], [0.0, 0.0, 0.0])
    with pytest.raises(UnreachableError, match="yaw axis"):
        limb_inverse(limb, [*limb.mount_xyz_in_base_m[:2], -0.1], [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="foot_in_base"):
        limb_inverse(limb, [0.2, 0.2], [0.0, 0.0, 1.0])
