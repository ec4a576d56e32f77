"""The one rigid fit (Kabsch)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robot.kinematics import rigid_fit


def test_recovers_a_pose_exactly() -> None:
    rng = np.random.default_rng(1)
    src = rng.normal(size=(6, 3))
    rotation = Rotation.from_rotvec([0.3, -0.5, 1.1]).as_matrix()
    t = np.array([0.1, -0.2, 0.3])
    T = rigid_fit(src, src @ rotation.T + t)
    np.testing.assert_allclose(T[:3, :3], rotation, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], t, atol=1e-12)


def test_never_a_reflection() -> None:
    src = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    T = rigid_fit(src, src * np.array([1.0, 1.0, -1.0]))  # a mirror image
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_degenerate_points_keep_the_prior_rotation() -> None:
    prior = Rotation.from_rotvec([0.0, 0.0, 0.4]).as_matrix()
    T = rigid_fit([[0.0, 0, 0], [1, 0, 0]], [[1.0, 0, 0], [2, 0, 0]], prior_rotation=prior)
    np.testing.assert_allclose(T[:3, :3], prior)


def test_gravity_pair_fixes_two_points() -> None:
    rotation = Rotation.from_rotvec([0.2, 0.1, 0.0]).as_matrix()
    src = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    g = np.array([0.0, 0.0, -1.0])
    T = rigid_fit(src, src @ rotation.T, gravity_base=g, gravity_world=rotation @ g)
    np.testing.assert_allclose(T[:3, :3], rotation, atol=1e-9)


def test_mismatched_points_are_refused() -> None:
    with pytest.raises(ValueError, match="matching"):
        rigid_fit(np.zeros((3, 3)), np.zeros((2, 3)))
