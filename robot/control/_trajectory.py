"""Smooth joint trajectories within velocity and acceleration limits (quintic time scaling).

A path is a polyline of joint waypoints parametrised by ``s`` in [0, 1]; the time scaling
``s(t)`` is the rest-to-rest quintic ``10 τ³ - 15 τ⁴ + 6 τ⁵`` (zero velocity and acceleration at
both ends). The duration is the shortest one for which no joint exceeds its velocity or
acceleration limit along the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

QUINTIC_PEAK_VELOCITY = 15.0 / 8.0
"""max ds/dτ of the quintic scaling (at τ = 1/2)."""

QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
"""max |d²s/dτ²| of the quintic scaling (at τ = 1/2 ± √3/6)."""


def quintic_scaling(tau: float) -> tuple[float, float, float]:
    """``(s, ds/dτ, d²s/dτ²)`` of the rest-to-rest quintic at normalised time ``tau``, clamped."""
    t = min(max(tau, 0.0), 1.0)
    s = t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    ds = 30.0 * t * t * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


def minimum_duration(
    path_derivative_max: NDArray[np.float64],
    path_curvature_max: NDArray[np.float64],
    velocity_limit: NDArray[np.float64],
    acceleration_limit: NDArray[np.float64],
) -> float:
    """Shortest duration [s] keeping every joint within its limits along a quintic-timed path.

    With ``q(s(t))``: ``q̇ = q' ṡ`` and ``q̈ = q' s̈ + q'' ṡ²``. ``path_derivative_max`` is
    ``max |q'|`` per joint [rad per unit s], ``path_curvature_max`` ``max |q''|``; limits in rad/s
    and rad/s².
    """
    if np.any(velocity_limit <= 0) or np.any(acceleration_limit <= 0):
        raise ValueError("velocity and acceleration limits must be positive")
    t_velocity = float(np.max(QUINTIC_PEAK_VELOCITY * path_derivative_max / velocity_limit))
    accel_per_t2 = (
        QUINTIC_PEAK_ACCELERATION * path_derivative_max
        + QUINTIC_PEAK_VELOCITY**2 * path_curvature_max
    )
    t_acceleration = float(np.max(np.sqrt(accel_per_t2 / acceleration_limit)))
    return max(t_velocity, t_acceleration)


@dataclass(frozen=True)
class JointPath:
    """A timed joint path: ``waypoints`` (M, n) [rad] at uniform ``s``, run over ``duration_s``.

    ``sample(t)`` gives the joint positions [rad] and velocities [rad/s] at ``t`` seconds from
    the start; before 0 and after ``duration_s`` it holds the end points at rest.
    """

    waypoints: NDArray[np.float64]
    duration_s: float

    @property
    def start(self) -> NDArray[np.float64]:
        """Joint positions [rad] at the start, (n,)."""
        return self.waypoints[0].copy()

    @property
    def goal(self) -> NDArray[np.float64]:
        """Joint positions [rad] at the end, (n,)."""
        return self.waypoints[-1].copy()

    def sample(self, t_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Joint positions [rad] and velocities [rad/s], each (n,), at ``t_s`` from the start."""
        if self.duration_s <= 0.0:
            return self.goal, np.zeros(self.waypoints.shape[1])
        s, ds_dtau, _ = quintic_scaling(t_s / self.duration_s)
        segments = self.waypoints.shape[0] - 1
        if segments == 0:
            return self.goal, np.zeros(self.waypoints.shape[1])
        x = s * segments
        index = min(int(x), segments - 1)
        frac = x - index
        a, b = self.waypoints[index], self.waypoints[index + 1]
        q = a + frac * (b - a)
        qd = (b - a) * segments * ds_dtau / self.duration_s
        return q, qd

    def progress(self, t_s: float) -> float:
        """Fraction of the duration elapsed at ``t_s``, in [0, 1]."""
        if self.duration_s <= 0.0:
            return 1.0
        return min(max(t_s / self.duration_s, 0.0), 1.0)


def plan_joint_path(
    waypoints: ArrayLike,
    velocity_limit_rad_s: ArrayLike,
    acceleration_limit_rad_s2: ArrayLike,
    *,
    min_duration_s: float = 0.0,
) -> JointPath:
    """Time a joint polyline (M, n) [rad] to respect per-joint limits (n,) [rad/s, rad/s²].

    Waypoints are taken at uniform ``s``; the derivative bounds come from finite differences,
    so dense, evenly spaced waypoints (e.g. IK along a straight foot path) time it tightly.
    """
    points = np.atleast_2d(np.asarray(waypoints, dtype=float))
    if points.ndim != 2 or points.shape[0] < 1:
        raise ValueError(f"waypoints must be (M, n) with M >= 1, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("waypoints must be finite")
    n = points.shape[1]
    v_max = np.broadcast_to(np.asarray(velocity_limit_rad_s, dtype=float), (n,))
    a_max = np.broadcast_to(np.asarray(acceleration_limit_rad_s2, dtype=float), (n,))
    if min_duration_s < 0 or not math.isfinite(min_duration_s):
        raise ValueError(f"min_duration_s must be a finite number >= 0, got {min_duration_s}")
    if points.shape[0] == 1:
        return JointPath(points.copy(), float(min_duration_s))
    segments = points.shape[0] - 1
    first = np.diff(points, axis=0) * segments  # dq/ds per segment
    derivative_max = np.max(np.abs(first), axis=0)
    if segments >= 2:
        # the kink between linear segments, spread over one segment, bounds |q''|
        curvature_max = np.max(np.abs(np.diff(first, axis=0)), axis=0) * segments
    else:
        curvature_max = np.zeros(n)
    duration = minimum_duration(derivative_max, curvature_max, v_max, a_max)
    return JointPath(points.copy(), max(duration, float(min_duration_s)))


def straight_line(start: ArrayLike, end: ArrayLike, samples: int) -> NDArray[np.float64]:
    """``samples`` evenly spaced points (samples, d) from ``start`` to ``end`` inclusive."""
    if samples < 2:
        raise ValueError(f"samples must be >= 2, got {samples}")
    a = np.asarray(start, dtype=float)
    b = np.asarray(end, dtype=float)
    weights = np.linspace(0.0, 1.0, samples)[:, None]
    return np.asarray(a[None, :] * (1.0 - weights) + b[None, :] * weights)
