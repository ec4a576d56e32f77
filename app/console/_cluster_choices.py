"""Graspable footholds to offer: the cluster picker's entries and the up-slope helper's point.

Both pick graspable scored points only. A cluster is named by where it lies from the
selected limb's foot in the operator's directions (up-slope, left, ...) and by its score, and
the list is sorted by use: within a step of the foot first, then by score, then by distance.
A cluster whose centroid has no graspable point within :data:`CLUSTER_SNAP_M` (nothing
graspable under the marker: it scored 0 % in the old picker) is not offered.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from ._terrain_map import TerrainMap

__all__ = ["CLUSTER_SNAP_M", "STEP_REACH_M", "UP_SLOPE_SEARCH_M", "cluster_choices",
           "cluster_point", "nearest_graspable"]

STEP_REACH_M = 0.12
"""A cluster this close to the foot [m] is listed as 'within a step' (a rough reach: the
preview checks the real one)."""
CLUSTER_SNAP_M = 0.02
"""A cluster stands for the graspable point nearest its centroid if one lies this close [m]."""
UP_SLOPE_SEARCH_M = 0.03
"""The up-slope helper takes the graspable point nearest its target within this [m]."""


def nearest_graspable(terrain: TerrainMap, target: npt.ArrayLike, *,
                      max_distance_m: float = np.inf) -> int | None:
    """Index into ``terrain.points`` of the graspable point nearest ``target`` (3,) m, or
    None when none lies within ``max_distance_m``."""
    idx = np.flatnonzero(terrain.graspable)
    if len(idx) == 0:
        return None
    diff = terrain.points[idx].astype(np.float64) - np.asarray(target, np.float64).reshape(3)
    d2 = np.einsum("ij,ij->i", diff, diff)
    best = int(np.argmin(d2))
    if d2[best] > max_distance_m * max_distance_m:
        return None
    return int(idx[best])


def cluster_point(terrain: TerrainMap, index: int) -> npt.NDArray[np.float64]:
    """The graspable point (3,) m a cluster marker stands for: the graspable scored point
    nearest its centroid (the centroid itself may lie off the rock)."""
    centroid = terrain.clusters[index]
    i = nearest_graspable(terrain, centroid)
    return np.asarray(centroid if i is None else terrain.points[i], dtype=np.float64)


def _direction_words(offset: npt.NDArray[np.float64],
                     axes: Mapping[str, npt.NDArray[np.float64]]) -> str:
    up = float(offset @ axes["up-slope"]) * 1000.0
    left = float(offset @ axes["left"]) * 1000.0
    along = f"{abs(up):.0f} mm {'up-slope' if up >= 0 else 'down-slope'}"
    side = f"{abs(left):.0f} mm {'left' if left >= 0 else 'right'}"
    return f"{along}, {side}"


def cluster_choices(
    terrain: TerrainMap, foot_world: npt.ArrayLike | None,
    axes: Mapping[str, npt.NDArray[np.float64]], limb: str,
) -> list[tuple[int, str]]:
    """``(cluster index, label)`` for the picker, most useful first; labels start with
    ``#<index + 1>`` (the picker reads the cluster back from it)."""
    rows: list[tuple[tuple[float, float, float], int, str]] = []
    foot = None if foot_world is None else np.asarray(foot_world, dtype=np.float64).reshape(3)
    for i in range(len(terrain.clusters)):
        point = cluster_point(terrain, i)
        score, graspable, _ = terrain.score_at(point)
        snap = float(np.linalg.norm(point - terrain.clusters[i]))
        if score <= 0.0 or not graspable or snap > CLUSTER_SNAP_M:
            continue
        if foot is None:
            rows.append(((1.0, -score, 0.0), i, f"#{i + 1} · {score:.0f} %"))
            continue
        offset = point - foot
        dist = float(np.linalg.norm(offset))
        near = dist <= STEP_REACH_M
        where = _direction_words(offset, axes)
        reach = "within a step" if near else f"far: {dist * 1000:.0f} mm"
        label = f"#{i + 1} · {score:.0f} % · {where} of {limb}'s foot ({reach})"
        rows.append(((0.0 if near else 1.0, -score, dist), i, label))
    rows.sort(key=lambda r: r[0])
    return [(i, label) for _, i, label in rows]
