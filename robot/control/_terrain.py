"""Graspability at a foothold: the scored terrain's verdict near a point."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree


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
