"""Frames and foot paths of the low-level controller, and the last-line goal clip."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from robot.control._joint_controller import clip_goals, implausible_positions
from robot.control._task_space import (
    point_base_to_world,
    point_world_to_base,
    slerp_directions,
    stance_feet_after_base_move,
    swing_foot_path,
    translated,
    vector_world_to_base,
)


@settings(max_examples=30, deadline=None)
@given(
    rotvec=st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    origin=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    point=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
)
def test_world_and_base_frames_are_inverse(rotvec, origin, point):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = origin
    back = point_base_to_world(T, point_world_to_base(T, point))
    assert np.allclose(back, point, atol=1e-9)
    assert np.allclose(T[:3, :3] @ vector_world_to_base(T, point), point, atol=1e-9)


def test_moving_the_base_moves_fixed_feet_the_other_way_in_the_base_frame():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    feet_world = {"limb_0": np.array([0.2, 0.1, 0.0]), "limb_1": np.array([-0.2, 0.1, 0.0])}
    feet_base = {k: point_world_to_base(T, p) for k, p in feet_world.items()}
    displacement_world = np.array([0.0, 0.02, 0.01])
    moved = stance_feet_after_base_move(feet_base, vector_world_to_base(T, displacement_world))
    T_after = translated(T, displacement_world)
    for limb, p in moved.items():
        assert np.allclose(point_base_to_world(T_after, p), feet_world[limb], atol=1e-12)


def test_slerp_turns_evenly_between_directions():
    a, b = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    turned = slerp_directions(a, b, 5)
    assert np.allclose(np.linalg.norm(turned, axis=1), 1.0)
    angles = [math.degrees(math.acos(np.clip(v @ a, -1, 1))) for v in turned]
    assert np.allclose(angles, [0, 22.5, 45, 67.5, 90])
    assert np.allclose(slerp_directions(a, a, 3), a)
    opposite = slerp_directions(a, -a, 3)
    assert np.allclose(opposite[-1], -a) and np.allclose(np.linalg.norm(opposite, axis=1), 1)


def test_swing_path_lifts_along_the_old_normal_and_descends_along_the_new():
    start, n0 = np.array([0.2, 0.2, -0.12]), np.array([0.0, 0.0, 1.0])
    goal, n1 = np.array([0.25, 0.2, -0.10]), np.array([0.0, -0.6, 0.8])
    phases = swing_foot_path(start, n0, goal, n1, clearance_m=0.03, spacing_m=0.005)
    assert [name for name, _, _ in phases] == ["lift", "transfer", "descend"]
    lift, transfer, descend = (feet for _, feet, _ in phases)
    assert np.allclose(lift[0], start) and np.allclose(lift[-1], start + 0.03 * n0)
    assert np.allclose(descend[0], goal + 0.03 * n1) and np.allclose(descend[-1], goal)
    assert np.allclose(transfer[0], lift[-1]) and np.allclose(transfer[-1], descend[0])
    steps = np.linalg.norm(np.diff(np.vstack([lift, transfer, descend]), axis=0), axis=1)
    assert steps.max() <= 0.005 + 1e-9  # IK samples no further apart than asked
    assert np.allclose(phases[2][2], n1) and np.allclose(phases[1][2][-1], n1)


def test_goal_clip_keeps_limits_and_caps_the_step():
    limits = {"a": (-1.0, 1.0)}
    sent = clip_goals({"a": 1.5, "b": 0.3, "c": float("nan")}, {"a": 0.98, "b": 0.0},
                      limits, max_step_rad=0.05)
    assert sent == {"a": 1.0, "b": 0.05}  # limit, step cap, NaN dropped
    assert clip_goals({"a": -0.2}, {}, limits, 0.05) == {"a": -0.2}


def test_implausible_readings_are_the_ones_far_past_the_range():
    ranges = {"a": (-1.0, 1.0), "b": (0.0, 2.0)}
    assert implausible_positions({"a": 1.1, "b": -3.1}, ranges, slack_rad=0.2) == ["b"]
    assert implausible_positions({"a": 0.0, "z": 99.0}, ranges) == []
