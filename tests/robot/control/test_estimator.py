"""The state estimator: rigid fit of the stance feet, grip states, slip detection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from robot.control._estimator import BasePoseEstimator, rigid_fit

FEET_BASE = {
    "limb_0": np.array([0.22, 0.22, -0.05]),
    "limb_1": np.array([-0.22, 0.22, -0.05]),
    "limb_2": np.array([-0.22, -0.22, -0.05]),
    "limb_3": np.array([0.22, -0.22, -0.05]),
}


def _pose(rotvec, translation):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = translation
    return T


def _apply(T, p):
    return T[:3, :3] @ p + T[:3, 3]


@settings(max_examples=30, deadline=None)
@given(
    rotvec=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
    translation=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
)
def test_rigid_fit_recovers_any_pose_from_three_or_more_feet(rotvec, translation):
    T = _pose(rotvec, translation)
    base = np.array(list(FEET_BASE.values()))
    for count in (3, 4):
        fitted = rigid_fit(base[:count], np.array([_apply(T, p) for p in base[:count]]))
        assert np.allclose(fitted, T, atol=1e-9)


def test_rigid_fit_with_two_feet_keeps_the_prior_rotation_or_uses_gravity():
    T = _pose([0.3, -0.2, 0.1], [0.1, 0.2, 0.3])
    base = np.array([FEET_BASE["limb_0"], FEET_BASE["limb_2"]])
    world = np.array([_apply(T, p) for p in base])
    kept = rigid_fit(base, world, prior_rotation=T[:3, :3])
    assert np.allclose(kept, T, atol=1e-9)
    gravity_world = np.array([0.0, 0.0, -9.81])
    gravity_base = T[:3, :3].T @ gravity_world
    with_imu = rigid_fit(base, world, gravity_base=gravity_base, gravity_world=gravity_world)
    assert np.allclose(with_imu, T, atol=1e-6)


def test_rigid_fit_rejects_mismatched_input():
    with pytest.raises(ValueError):
        rigid_fit(np.zeros((3, 3)), np.zeros((2, 3)))


def test_estimator_tracks_a_base_that_moves_over_fixed_feet():
    T0 = _pose([0.0, 0.0, 0.4], [0.0, 0.3, 0.2])
    estimator = BasePoseEstimator(T0)
    estimator.reset(T0, FEET_BASE)
    # the base moves 3 cm: the feet, fixed in W, appear shifted the other way in B
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.03, 0.01]
    feet_world = {limb: _apply(T0, p) for limb, p in FEET_BASE.items()}
    feet_base = {limb: T1[:3, :3].T @ (w - T1[:3, 3]) for limb, w in feet_world.items()}
    estimate = estimator.update(feet_base)
    assert np.allclose(estimate.T_world_base, T1, atol=1e-9)
    assert max(estimate.drift_m.values()) < 1e-9


def test_a_foot_that_slides_is_seen_drifting_and_left_out_of_the_fit():
    T0 = _pose([0.2, 0.0, 0.0], [0.0, 0.0, 0.0])
    estimator = BasePoseEstimator(T0, slip_threshold_m=0.01)
    estimator.reset(T0, FEET_BASE)
    moved = dict(FEET_BASE)
    moved["limb_1"] = FEET_BASE["limb_1"] + np.array([0.0, -0.04, 0.0])  # slid 4 cm
    estimate = estimator.update(moved)
    assert estimate.drift_m["limb_1"] == pytest.approx(0.04, abs=1e-9)
    assert all(estimate.drift_m[limb] < 1e-9 for limb in ("limb_0", "limb_2", "limb_3"))
    assert np.allclose(estimate.T_world_base, T0, atol=1e-9)


@pytest.mark.parametrize("slider", ["limb_1", "limb_2", "limb_3"])
def test_on_three_feet_the_one_that_slides_is_named_not_another(slider):
    """Mid-swing (limb_0 in the air) one of three anchored feet slides 2 cm: a fit to all
    three spreads its drift, and may show another foot worst; the slider is the foot whose
    distances to the others changed."""
    T0 = _pose([0.2, 0.0, 0.0], [0.0, 0.0, 0.0])
    estimator = BasePoseEstimator(T0, slip_threshold_m=0.01)
    estimator.reset(T0, FEET_BASE)
    estimator.forget("limb_0")
    moved = dict(FEET_BASE)
    moved[slider] = FEET_BASE[slider] + np.array([0.0, 0.02, -0.005])
    estimate = estimator.update(moved)
    assert max(estimate.drift_m, key=estimate.drift_m.__getitem__) == slider
    assert estimate.drift_m[slider] > 0.015
    assert all(estimate.drift_m[limb] < 1e-9 for limb in estimate.drift_m if limb != slider)


def test_only_anchored_feet_fix_the_base():
    T0 = _pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    estimator = BasePoseEstimator(T0)
    estimator.reset(T0, FEET_BASE)
    estimator.forget("limb_0")
    swinging = dict(FEET_BASE)
    swinging["limb_0"] = FEET_BASE["limb_0"] + np.array([0.0, 0.0, 0.05])  # lifted
    estimate = estimator.update(swinging)
    assert np.allclose(estimate.T_world_base, T0, atol=1e-9)
    assert "limb_0" not in estimate.drift_m
    assert np.allclose(estimate.feet_world["limb_0"], swinging["limb_0"])
    estimator.anchor("limb_0", swinging["limb_0"])
    assert np.allclose(estimator.anchors["limb_0"], swinging["limb_0"])
