"""Euclidean clustering of the graspable points into foothold centroids (spec B8)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from ._plane_frame import PlaneFrame

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Clusters:
    """Clusters of graspable points, largest first.

    Attributes
    ----------
    centroids_plane : (C, 3) float32
        Float32 mean of each cluster, plane frame.
    sizes : (C,) int64
        Points per cluster.
    labels : (G,) int64
        Cluster of each input point (index into ``centroids_plane``), -1 if its cluster was
        dropped for being outside the size bounds.
    tolerance_m : float
        Linking distance, metres.
    frame : PlaneFrame | None
        The frame of the centroids.
    """

    centroids_plane: np.ndarray
    sizes: np.ndarray
    labels: np.ndarray
    tolerance_m: float
    frame: PlaneFrame | None = None


@njit(cache=True, nogil=True)
def _find(parent: np.ndarray, a: int) -> int:  # pragma: no cover - compiled
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True, nogil=True)
def _link_within(points: np.ndarray, tolerance: float) -> np.ndarray:  # pragma: no cover
    # union-find over all pairs closer than the tolerance, found by a sweep along x
    count = points.shape[0]
    parent = np.arange(count)
    order = np.argsort(points[:, 0])
    limit = tolerance * tolerance
    for a in range(count):
        pa = order[a]
        for b in range(a + 1, count):
            pb = order[b]
            dx = points[pb, 0] - points[pa, 0]
            if dx > tolerance:
                break
            dy = points[pb, 1] - points[pa, 1]
            dz = points[pb, 2] - points[pa, 2]
            if dx * dx + dy * dy + dz * dz <= limit:
                ra = _find(parent, pa)
                rb = _find(parent, pb)
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
    for a in range(count):
        parent[a] = _find(parent, a)
    return parent


def euclidean_clusters(
    points: np.ndarray,
    tolerance_m: float,
    min_points: int = 1,
    max_points: int = 25_000,
    frame: PlaneFrame | None = None,
) -> Clusters:
    """PCL ``EuclideanClusterExtraction``: link points closer than ``tolerance_m``.

    Clusters outside ``[min_points, max_points]`` are dropped, like PCL's. Sorted by size,
    largest first (ties by first point), each summarised by its float32 centroid.
    """
    if not tolerance_m > 0:
        raise ValueError(f"tolerance_m must be > 0, got {tolerance_m}")
    p = np.asarray(points, dtype=np.float32)
    count = p.shape[0]
    if count == 0:
        return Clusters(
            np.empty((0, 3), np.float32), np.empty(0, np.int64), np.empty(0, np.int64),
            float(tolerance_m), frame,
        )
    roots = _link_within(p.astype(np.float64), float(tolerance_m))
    _, raw_labels = np.unique(roots, return_inverse=True)
    sizes = np.bincount(raw_labels)
    first_seen = np.full(sizes.size, count, dtype=np.int64)
    np.minimum.at(first_seen, raw_labels, np.arange(count))
    order = np.lexsort((first_seen, -sizes))
    order = order[(sizes[order] >= min_points) & (sizes[order] <= max_points)]
    relabel = np.full(sizes.size, -1, dtype=np.int64)
    relabel[order] = np.arange(order.size)
    labels = relabel[raw_labels]
    centroids = np.empty((order.size, 3), dtype=np.float32)
    kept = labels >= 0
    sums = np.zeros((order.size, 3), dtype=np.float64)
    np.add.at(sums, labels[kept], p[kept].astype(np.float64))
    centroids[:] = (sums / sizes[order][:, None]).astype(np.float32)
    logger.debug("%d clusters from %d points", order.size, count)
    return Clusters(centroids, sizes[order].astype(np.int64), labels, float(tolerance_m), frame)
