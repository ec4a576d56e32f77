"""The terrain as the robot knows it: graspability at a foothold, and where the rock's surface is.

Both come from what the robot was given, the scored map (``graspability.ScoredTerrain``) and
the wall's incline, never from the simulated world.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]


class GraspabilityLookup:
    """Nearest scored terrain point to a foothold, within ``radius_m`` [m].

    ``terrain`` is a ``graspability.ScoredTerrain`` (its ``points_input`` (K, 3) [m, the
    terrain's frame, W for the simulated wall], ``score`` (K,) percent and ``graspable`` (K,)).
    """

    def __init__(self, terrain: Any, radius_m: float) -> None:
        points = np.asarray(terrain.points_input, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise ValueError(f"terrain.points_input must be (K>0, 3), got {points.shape}")
        self._tree = cKDTree(points)
        self._score = np.asarray(
            getattr(terrain, "score_float", None)
            if getattr(terrain, "score_float", None) is not None
            else terrain.score,
            dtype=float,
        )
        self._graspable = np.asarray(terrain.graspable, dtype=bool)
        self.radius_m = radius_m

    def at(self, point_world: ArrayLike) -> tuple[float | None, bool | None]:
        """``(score, graspable)`` of the nearest scored point, or ``(None, None)`` if none is
        within the radius (an unscanned spot is not known to be graspable)."""
        distance, index = self._tree.query(np.asarray(point_world, dtype=float), k=1)
        if not np.isfinite(distance) or distance > self.radius_m:
            return None, None
        return float(self._score[index]), bool(self._graspable[index])


SCAN_COVER_M = 0.15
"""A point with a scanned point this close [m] in the wall plane lies inside the scan (between
rocks the bare wall is the floor); farther from every scanned point it is off the scan. The
simulated world uses the same rule (``robot/sim/_climbing.py``)."""


def wall_frame(incline_deg: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """W's x, the up-slope ``u`` and the outward wall normal ``n`` of the wall through W's origin
    at ``incline_deg`` [deg] (docs/architecture.md, "World frame W")."""
    a = math.radians(incline_deg)
    return (np.array([1.0, 0.0, 0.0]), np.array([0.0, math.cos(a), math.sin(a)]),
            np.array([0.0, -math.sin(a), math.cos(a)]))


def box_corners(size_m: ArrayLike) -> FloatArray:
    """The 8 corners (8, 3) [m] of a box of edges ``size_m`` centred on its frame's origin."""
    half = 0.5 * np.asarray(size_m, dtype=float).reshape(3)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return np.asarray(signs * half, dtype=float)


class KnownSurface:
    """The rock's surface as the robot knows it: the wall plane and the scored map.

    The wall plane passes through W's origin at ``incline_deg`` (the frame the robot was placed
    in); nothing lies below it. ``terrain`` (a ``graspability.ScoredTerrain`` in W, or None for a
    bare wall) adds the scanned rock: its candidate points sit on the rock's surface. Heights
    are [m] along the wall's outward normal ``n`` from the wall plane. Nothing here reads the
    simulated world: it is what the robot was given.

    Parameters
    ----------
    incline_deg : the wall's incline [deg].
    terrain : the scored map (``points_input`` (K, 3) [m, W]), or None.
    palm_radius_m : the palm's reach on the rock [m]: the surface under a foot is the highest
        rock within this distance in the wall plane (the gripper's grasp search radius).
    """

    def __init__(self, incline_deg: float, terrain: Any = None, *, palm_radius_m: float) -> None:
        if not palm_radius_m > 0:
            raise ValueError(f"palm_radius_m must be > 0, got {palm_radius_m}")
        self.x_axis, self.up_slope, self.normal = wall_frame(incline_deg)
        self.palm_radius_m = float(palm_radius_m)
        self.scanned = terrain is not None
        self._height = np.zeros(0)
        self._tree: cKDTree | None = None
        if terrain is not None:
            points = np.asarray(terrain.points_input, dtype=float)
            if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
                raise ValueError(f"terrain.points_input must be (K>0, 3), got {points.shape}")
            self._points = points
            self._height = points @ self.normal
            self._tree = cKDTree(np.stack([points @ self.x_axis, points @ self.up_slope], axis=1))

    def _in_plane(self, point_world: FloatArray) -> list[float]:
        return [float(point_world @ self.x_axis), float(point_world @ self.up_slope)]

    def height_of(self, point_world: ArrayLike) -> float:
        """Height [m] of a point above the wall plane (along ``n``)."""
        return float(np.asarray(point_world, dtype=float) @ self.normal)

    def height_under(self, point_world: ArrayLike) -> float | None:
        """Surface height [m, along n] under a point, or None off the scan.

        The highest scanned rock within the palm radius (in the wall plane); over a hollow the
        lowest candidate within four radii bounds the floor from above; between rocks (no
        candidate that close but some within :data:`SCAN_COVER_M`) the wall plane (0). A bare
        wall (no map) is the wall plane everywhere.
        """
        if self._tree is None:
            return 0.0
        where = self._in_plane(np.asarray(point_world, dtype=float))
        near = self._tree.query_ball_point(where, self.palm_radius_m)
        if near:
            return max(0.0, float(self._height[near].max()))
        around = self._tree.query_ball_point(where, 4.0 * self.palm_radius_m)
        if around:
            return max(0.0, float(self._height[around].min()))
        return 0.0 if self._tree.query_ball_point(where, SCAN_COVER_M) else None

    def depth_below_surface(self, point_world: ArrayLike) -> float | None:
        """How far [m] a point lies below the surface under it (negative: above it), or None
        off the scan."""
        surface = self.height_under(point_world)
        return None if surface is None else surface - self.height_of(point_world)

    def box_clearance_m(self, T_world_box: FloatArray, size_m: ArrayLike) -> float:
        """Smallest gap [m] between a box (its pose (4, 4) in W, edges ``size_m``) and the
        rock: the wall plane under its lowest corner and every scanned point under its
        footprint, measured along the box's own z (negative: the box is in the rock)."""
        rotation, origin = T_world_box[:3, :3], T_world_box[:3, 3]
        corners = box_corners(size_m)
        clearance = float(((corners @ rotation.T + origin) @ self.normal).min())
        if self._tree is None:
            return clearance
        half = 0.5 * np.asarray(size_m, dtype=float)
        reach = float(np.hypot(half[0], half[1])) + 1e-6
        candidates = self._tree.query_ball_point(self._in_plane(origin), reach)
        if candidates:
            local = (self._points[candidates] - origin) @ rotation  # rows in the box frame
            under = (np.abs(local[:, 0]) <= half[0]) & (np.abs(local[:, 1]) <= half[1])
            if np.any(under):
                clearance = min(clearance, float((-half[2] - local[under, 2]).min()))
        return clearance
