"""The terrain as the robot knows it: graspability at a foothold, and where the rock's surface is.

Both come from what the robot was given, the scored map (``graspability.ScoredTerrain``) and
the wall's incline, never from the simulated world. The rules are graspability's own
(:class:`graspability.GraspabilityLookup`: best score within the palm radius, the surface under
a point; :class:`graspability.WallFrame`): the simulated world decides with the same ones, so
belief and truth never disagree about the map.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from graspability import GraspabilityLookup, WallFrame

__all__ = ["GraspabilityLookup", "KnownSurface", "WallFrame", "box_corners"]

FloatArray = NDArray[np.float64]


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
        self.wall = WallFrame(incline_deg)
        self.normal = self.wall.normal
        self.palm_radius_m = float(palm_radius_m)
        self.scanned = terrain is not None
        self._lookup: GraspabilityLookup | None = None
        self._tree: cKDTree | None = None
        if terrain is not None:
            self._lookup = GraspabilityLookup(terrain, self.palm_radius_m, wall=self.wall)
            self._points = self._lookup.points
            self._tree = cKDTree(self.wall.to_wall(self._points)[:, :2])

    @property
    def lookup(self) -> GraspabilityLookup | None:
        """The map's graspability verdicts (the one rule), None for a bare wall."""
        return self._lookup

    def _in_plane(self, point_world: FloatArray) -> list[float]:
        s, t, _ = self.wall.to_wall(point_world)
        return [float(s), float(t)]

    def height_of(self, point_world: ArrayLike) -> float:
        """Height [m] of a point above the wall plane (along ``n``)."""
        return float(self.wall.height(np.asarray(point_world, dtype=float)))

    def height_under(self, point_world: ArrayLike) -> float | None:
        """Surface height [m, along n] under a point, or None off the scan.

        graspability's rule (:meth:`graspability.GraspabilityLookup.height_under`: the
        highest scanned rock within the palm radius in the wall plane, the bare wall between
        rocks), never below the wall plane; a bare wall (no map) is the wall plane everywhere.
        """
        if self._lookup is None:
            return 0.0
        height = self._lookup.height_under(np.asarray(point_world, dtype=float))
        return None if not math.isfinite(height) else max(0.0, height)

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
        clearance = float(np.min(self.wall.height(corners @ rotation.T + origin)))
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
