"""Euclidean clustering of the graspable points into foothold centroids (spec B8)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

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
    pairs = cKDTree(p.astype(np.float64)).query_pairs(tolerance_m, output_type="ndarray")
    graph = coo_matrix(
        (np.ones(pairs.shape[0], dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(count, count)
    )
    _, raw_labels = connected_components(graph, directed=False)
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
