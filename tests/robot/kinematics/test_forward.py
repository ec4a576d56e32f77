"""Forward kinematics against configurations whose answer is known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot import RobotDescription
from robot.kinematics import limb_forward


def test_straight_limb_points_along_the_mount(description: RobotDescription) -> None:
    limb = description.limb(0)
    geo = limb.geometry
    fk = limb_forward(limb, [0.0, 0.0, 0.0, 0.0])
    reach = geo.yaw_to_pitch1_m + geo.thigh_m + geo.shank_m + geo.wrist_to_palm_m
    radial = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0])
    np.testing.assert_allclose(fk.foot_in_base, np.array(limb.mount_xyz_in_base_m) + reach * radial)
    np.testing.assert_allclose(fk.palm_normal_in_base, -radial, atol=1e-12)


def test_nominal_stance_palms_face_out_of_the_wall_symmetrically(
    description: RobotDescription,
) -> None:
    feet = []
    for limb in description.limbs:
        fk = limb_forward(limb, limb.nominal_stance.as_array())
        np.testing.assert_allclose(fk.palm_normal_in_base, [0.0, 0.0, 1.0], atol=1e-7)
        feet.append(fk.foot_in_base)
    feet_arr = np.array(feet)
    # the four feet lie on one plane below the base, at the corners of a square
    assert np.ptp(feet_arr[:, 2]) < 1e-12 and feet_arr[0, 2] < -0.1
    np.testing.assert_allclose(np.abs(feet_arr[:, :2]), np.abs(feet_arr[0, 0]), atol=1e-12)
    signs = np.sign(feet_arr[:, :2])
    np.testing.assert_array_equal(signs, [[1, 1], [-1, 1], [-1, -1], [1, -1]])
    # the nominal foot reaches 0.25-0.35 m out from the shoulder, as the brief asks
    mount = np.array(description.limb(0).mount_xyz_in_base_m)
    assert 0.25 <= float(np.linalg.norm(feet_arr[0, :2] - mount[:2])) <= 0.35


def test_yaw_turns_the_foot_about_the_mount(description: RobotDescription) -> None:
    limb = description.limb(1)
    q = limb.nominal_stance.as_array()
    turned = q.copy()
    turned[0] = 0.5
    mount = np.array(limb.mount_xyz_in_base_m)
    a = limb_forward(limb, q).foot_in_base - mount
    b = limb_forward(limb, turned).foot_in_base - mount
    assert a[2] == pytest.approx(b[2])
    angle = math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])
    assert angle == pytest.approx(0.5)


def test_positive_pitch_lifts_the_foot(description: RobotDescription) -> None:
    limb = description.limb(3)
    q = limb.nominal_stance.as_array()
    up = q.copy()
    up[1] += 0.1
    assert limb_forward(limb, up).foot_in_base[2] > limb_forward(limb, q).foot_in_base[2] + 0.01


def test_bad_joint_vector_is_refused(description: RobotDescription) -> None:
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        limb_forward(description.limb(0), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        limb_forward(description.limb(0), [0.0, math.nan, 0.0, 0.0])
