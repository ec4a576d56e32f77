"""The holds a planner may choose among: the scored terrain's graspable points, thinned.

A scored terrain marks thousands of graspable points, most of them neighbours on the same rock
top. The planner needs one candidate per few centimetres: the graspable points are binned on a
grid in the terrain's regression plane and each cell keeps its best-scoring point (the highest,
on a tie). Every hold faces out of the wall along the plane's normal (the palm lands flat).

A spine palm holds in proportion to how much of it bears on the rock: each hold's **bearing**
is the share of the scanned points under the palm (within ``palm_radius_m`` along the wall)
whose height is within ``bearing_depth_m`` of the hold's own; a hold on a sharp top or an edge
bears little and is dropped below ``min_bearing`` (a measurement of the map, as the
graspability score is; the simulated world grades a grip's capacity the same way).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]

DEFAULT_CELL_M = 0.02
"""Grid cell [m] of the thinning: one candidate hold per cell."""


@dataclass(frozen=True)
class HoldMap:
    """Candidate holds of a wall, for range queries.

    Attributes
    ----------
    points_world : (H, 3) hold positions [m, W].
    score : (H,) graspability [percent] of each hold.
    normal_world : (3,) the outward normal every hold is gripped along (unit, W).
    plane_axes : (3, 2) two unit axes of the wall's plane (W): holds are found by where they
        are along the wall, whatever their height on their rock.
    tree : a 2-D KD-tree over ``points_world @ plane_axes``.
    """

    points_world: FloatArray
    score: FloatArray
    normal_world: FloatArray
    plane_axes: FloatArray
    tree: cKDTree
    bearing: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.points_world.shape[0])

    def near(self, point_world: ArrayLike, radius_m: float) -> NDArray[np.intp]:
        """Indices of the holds within ``radius_m`` [m] of ``point_world`` [m, W], measured
        along the wall (the distance out of the wall is ignored)."""
        if len(self) == 0:
            return np.zeros(0, dtype=np.intp)
        where = np.asarray(point_world, dtype=float) @ self.plane_axes
        found = self.tree.query_ball_point(where, radius_m)
        return np.asarray(sorted(found), dtype=np.intp)


def hold_map(
    terrain: Any, *, cell_m: float = DEFAULT_CELL_M, outward_world: ArrayLike | None = None,
    palm_radius_m: float = 0.015, bearing_depth_m: float = 0.008, min_bearing: float = 0.6,
) -> HoldMap:
    """Thin a scored terrain's graspable points into candidate holds (see the module docstring).

    Parameters
    ----------
    terrain
        A ``graspability.ScoredTerrain`` whose ``points_input`` (K, 3) are in W (the synthetic
        field, a PCD scored with its VIEWPOINT), with ``graspable`` (K,), ``score`` or
        ``score_float`` (K,), ``points_plane`` (K, 3) and ``rotation`` (3, 3).
    cell_m
        Grid cell [m] in the regression plane, > 0.
    outward_world
        A direction out of the wall (e.g. the base's z) that orients the normal; default the
        regression plane's normal as scored (it faces the scanner).

    Raises
    ------
    ValueError
        Malformed terrain arrays or a non-positive cell.
    """
    if not (np.isfinite(cell_m) and cell_m > 0):
        raise ValueError(f"cell_m must be a positive number of metres, got {cell_m!r}")
    points = np.asarray(terrain.points_input, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"terrain.points_input must be (K, 3), got {points.shape}")
    graspable = np.asarray(terrain.graspable, dtype=bool)
    raw_score = getattr(terrain, "score_float", None)
    score = np.asarray(terrain.score if raw_score is None else raw_score, dtype=float)
    plane = np.asarray(terrain.points_plane, dtype=float)
    if graspable.shape != (len(points),) or score.shape != (len(points),) or \
            plane.shape != points.shape:
        raise ValueError("terrain.graspable, score and points_plane must match points_input")
    rotation = np.asarray(terrain.rotation, dtype=float)
    normal = rotation[:, 2] / np.linalg.norm(rotation[:, 2])
    axes = rotation[:, :2] / np.linalg.norm(rotation[:, :2], axis=0)
    if outward_world is not None and float(normal @ np.asarray(outward_world, float)) < 0:
        normal = -normal
    keep = np.flatnonzero(graspable)
    if keep.size == 0:
        return HoldMap(np.zeros((0, 3)), np.zeros(0), normal, axes, cKDTree(np.zeros((1, 2))))
    cells = np.floor(plane[keep, :2] / cell_m).astype(np.int64)
    # best score first, then the highest point: the first row of each cell wins
    order = np.lexsort((-plane[keep, 2], -score[keep], cells[:, 1], cells[:, 0]))
    cells_sorted = cells[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(cells_sorted[1:] != cells_sorted[:-1], axis=1)
    chosen = keep[order[first]]
    holds = points[chosen]
    everything = cKDTree(points @ axes)
    heights = points @ normal
    bearing = np.array([
        float(np.mean(np.abs(heights[near] - heights[index]) <= bearing_depth_m))
        if near else 0.0
        for index, near in zip(chosen.tolist(),
                               everything.query_ball_point(holds @ axes, palm_radius_m),
                               strict=True)
    ])
    firm = bearing >= min_bearing
    holds, chosen, bearing = holds[firm], chosen[firm], bearing[firm]
    if len(holds) == 0:
        return HoldMap(np.zeros((0, 3)), np.zeros(0), normal, axes, cKDTree(np.zeros((1, 2))),
                       np.zeros(0))
    return HoldMap(holds, score[chosen], normal, axes, cKDTree(holds @ axes), bearing)
