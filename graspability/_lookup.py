"""The one rule for "graspable at this point", and the surface under a point of the wall.

A spine gripper's palm covers a disc, so the verdict at a point is the best score among the
scored terrain's points within ``radius_m`` of it (3-D distance): graspable when that best score
reaches the threshold. An unscanned spot (no scored point that close) is not known to be
graspable. The simulated world decides its grips with this rule and the robot's foothold checks
use the same one, so the two can never disagree about the map.

A scored terrain keeps only candidate points (above its regression plane), so the surface under
a point is estimated from them: the highest candidate within a radius in the wall plane; over a
hollow, the lowest candidate within four radii bounds the floor from above; between rocks (no
candidate that close, but some within ``scan_cover_m``) the wall plane itself is the floor;
``-inf`` off the scan.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ._wall import WallFrame

#: Candidates sit on rock tops; a point with one this close [m] is inside the scan, on bare wall.
SCAN_COVER_M = 0.15


class GraspabilityLookup:
    """Scores of a scored terrain near points of the wall.

    Parameters
    ----------
    scored
        A ``ScoredTerrain`` or anything with ``points_input (K, 3)`` [m, the terrain's frame, W
        for the simulated wall] and ``score (K,)`` [percent]; ``graspable (K,)`` is used when no
        ``threshold_percent`` is given.
    radius_m
        The palm's search radius [m] (the gripper's ``grasp_search_radius_m``).
    wall
        The wall frame, for :meth:`height_under` (default: 60 deg).
    threshold_percent
        Score at or above which a point is graspable; None takes ``scored.graspable``.
    """

    def __init__(
        self,
        scored: Any,
        radius_m: float,
        *,
        wall: WallFrame | None = None,
        threshold_percent: float | None = None,
        scan_cover_m: float = SCAN_COVER_M,
    ) -> None:
        missing = [name for name in ("points_input", "score") if not hasattr(scored, name)]
        if missing:
            raise ValueError(
                f"terrain must be a scored terrain with points_input and score; missing {missing}"
            )
        points = np.asarray(scored.points_input, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise ValueError(f"terrain.points_input must be (K>0, 3), got {points.shape}")
        score = np.asarray(scored.score, dtype=float)
        if score.shape != (len(points),):
            raise ValueError(f"terrain.score must be ({len(points)},), got {score.shape}")
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            raise ValueError(f"radius_m must be > 0, got {radius_m}")
        if threshold_percent is None:
            if not hasattr(scored, "graspable"):
                raise ValueError("give threshold_percent: the terrain has no graspable mask")
            graspable = np.asarray(scored.graspable, dtype=bool)
            if graspable.shape != score.shape:
                raise ValueError(f"terrain.graspable must be {score.shape}, got {graspable.shape}")
        else:
            graspable = score >= float(threshold_percent)
        self.radius_m = float(radius_m)
        self.threshold_percent = threshold_percent
        self.wall = wall or WallFrame()
        self.scan_cover_m = float(scan_cover_m)
        self.points = points
        self.score = score
        self.graspable = graspable
        wall_coords = self.wall.to_wall(points)
        self.height = wall_coords[:, 2]
        self._tree_3d = cKDTree(points)
        self._tree_wall = cKDTree(wall_coords[:, :2])

    def near(self, point: ArrayLike, radius_m: float | None = None) -> NDArray[np.intp]:
        """Indices of the scored points within ``radius_m`` (default the palm's) of ``point``."""
        p = np.asarray(point, dtype=float).reshape(3)
        r = self.radius_m if radius_m is None else float(radius_m)
        return np.asarray(self._tree_3d.query_ball_point(p, r), dtype=np.intp)

    def best_score(self, point: ArrayLike) -> float | None:
        """Best score [percent] within the radius of ``point``, None if nothing was scanned."""
        idx = self.near(point)
        return float(self.score[idx].max()) if idx.size else None

    def graspable_at(self, point: ArrayLike) -> bool:
        """The rule: a graspable scored point within the radius of ``point``."""
        idx = self.near(point)
        return bool(idx.size) and bool(self.graspable[idx].any())

    def at(self, point: ArrayLike) -> tuple[float | None, bool | None]:
        """``(best score, graspable)`` at ``point``, ``(None, None)`` when nothing is that close."""
        idx = self.near(point)
        if not idx.size:
            return None, None
        return float(self.score[idx].max()), bool(self.graspable[idx].any())

    def heights_under(self, point: ArrayLike, radius_m: float) -> NDArray[np.float64]:
        """Heights [m, along the wall normal] of the scored points within ``radius_m`` of
        ``point`` in the wall plane."""
        s, t, _ = self.wall.to_wall(np.asarray(point, dtype=float).reshape(3))
        idx = self._tree_wall.query_ball_point([s, t], float(radius_m))
        return np.asarray(self.height[idx], dtype=float)

    def height_under(self, point: ArrayLike, radius_m: float | None = None) -> float:
        """Surface height [m, along the wall normal] under ``point`` (see the module text)."""
        s, t, _ = self.wall.to_wall(np.asarray(point, dtype=float).reshape(3))
        r = self.radius_m if radius_m is None else float(radius_m)
        idx = self._tree_wall.query_ball_point([s, t], r)
        if idx:
            return float(self.height[idx].max())
        idx = self._tree_wall.query_ball_point([s, t], 4.0 * r)
        if idx:
            return float(self.height[idx].min())
        on_scan = self._tree_wall.query_ball_point([s, t], self.scan_cover_m)
        return 0.0 if on_scan else -math.inf
