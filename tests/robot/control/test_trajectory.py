"""Joint trajectories: quintic time scaling that respects velocity and acceleration limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot.control._trajectory import (
    QUINTIC_PEAK_ACCELERATION,
    QUINTIC_PEAK_VELOCITY,
    plan_joint_path,
    quintic_scaling,
    straight_line,
)


def _finite_differences(path, dt=1e-3):
    times = np.arange(0.0, path.duration_s + 3 * dt, dt)
    q = np.array([path.sample(t)[0] for t in times])
    qd = np.diff(q, axis=0) / dt
    qdd = np.diff(qd, axis=0) / dt
    return times, q, qd, qdd


def test_quintic_scaling_is_rest_to_rest_and_peaks_where_stated():
    assert quintic_scaling(0.0) == (0.0, 0.0, 0.0)
    s1, ds1, dds1 = quintic_scaling(1.0)
    assert s1 == pytest.approx(1.0) and ds1 == pytest.approx(0.0) and dds1 == pytest.approx(0.0)
    taus = np.linspace(0, 1, 20001)
    values = np.array([quintic_scaling(t) for t in taus])
    assert np.all(np.diff(values[:, 0]) >= 0)  # monotone: never runs backwards
    assert values[:, 1].max() == pytest.approx(QUINTIC_PEAK_VELOCITY, rel=1e-6)
    assert np.abs(values[:, 2]).max() == pytest.approx(QUINTIC_PEAK_ACCELERATION, rel=1e-4)
    # clamped outside [0, 1]
    assert quintic_scaling(-1.0)[0] == 0.0 and quintic_scaling(2.0)[0] == 1.0


@settings(max_examples=40, deadline=None)
@given(
    start=st.lists(st.floats(-2, 2), min_size=4, max_size=4),
    delta=st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4),
    v_max=st.floats(0.2, 3.0),
    a_max=st.floats(0.5, 10.0),
)
def test_straight_joint_motion_respects_limits_and_arrives(start, delta, v_max, a_max):
    goal = np.add(start, delta)
    path = plan_joint_path(np.array([start, goal]), v_max, a_max)
    _, q, qd, qdd = _finite_differences(path)
    assert np.allclose(q[0], start) and np.allclose(path.sample(path.duration_s)[0], goal)
    assert np.abs(qd).max() <= v_max * 1.001
    assert np.abs(qdd).max() <= a_max * 1.01
    # tight: one joint actually uses its velocity or acceleration budget
    if np.abs(delta).max() > 1e-3:
        used = max(np.abs(qd).max() / v_max, np.abs(qdd).max() / a_max)
        assert used > 0.9


def test_per_joint_limits_the_slowest_joint_sets_the_duration():
    path = plan_joint_path([[0.0, 0.0], [1.0, 1.0]], [10.0, 0.5], [100.0, 100.0])
    assert path.duration_s == pytest.approx(QUINTIC_PEAK_VELOCITY * 1.0 / 0.5)
    _, _, qd, _ = _finite_differences(path)
    assert np.abs(qd[:, 1]).max() <= 0.5 * 1.001


def test_polyline_velocity_stays_within_limits():
    waypoints = np.column_stack([np.sin(np.linspace(0, 3, 30)), np.linspace(0, 1, 30) ** 2])
    path = plan_joint_path(waypoints, 0.8, 4.0)
    _, q, qd, _ = _finite_differences(path)
    assert np.abs(qd).max() <= 0.8 * 1.01
    assert np.allclose(path.sample(path.duration_s)[0], waypoints[-1])
    # the reported velocity matches the motion
    mid = path.duration_s * 0.37
    q_a, qd_a = path.sample(mid)
    q_b, _ = path.sample(mid + 1e-6)
    assert np.allclose((q_b - q_a) / 1e-6, qd_a, atol=1e-3)


def test_min_duration_stretches_and_holds_ends():
    path = plan_joint_path([[0.0], [0.1]], 5.0, 50.0, min_duration_s=2.0)
    assert path.duration_s == 2.0
    assert path.sample(-1.0)[0][0] == 0.0 and path.sample(5.0)[0][0] == pytest.approx(0.1)
    assert path.sample(5.0)[1][0] == 0.0
    assert path.progress(1.0) == pytest.approx(0.5) and path.progress(9.0) == 1.0


def test_zero_motion_has_zero_duration():
    path = plan_joint_path([[0.3, 0.2], [0.3, 0.2]], 1.0, 1.0)
    assert path.duration_s == 0.0
    q, qd = path.sample(0.1)
    assert np.allclose(q, [0.3, 0.2]) and np.allclose(qd, 0.0)


@pytest.mark.parametrize(
    ("waypoints", "v", "a", "match"),
    [
        ([[0.0, np.nan]], 1.0, 1.0, "finite"),
        ([[0.0], [1.0]], 0.0, 1.0, "positive"),
        ([[0.0], [1.0]], 1.0, -1.0, "positive"),
    ],
)
def test_bad_input_raises(waypoints, v, a, match):
    with pytest.raises(ValueError, match=match):
        plan_joint_path(waypoints, v, a)


def test_straight_line_endpoints_and_spacing():
    points = straight_line([0, 0, 0], [0.0, 0.0, 0.1], 11)
    assert points.shape == (11, 3)
    assert np.allclose(np.diff(points[:, 2]), 0.01)
    with pytest.raises(ValueError):
        straight_line([0], [1], 1)
