"""Graspable clusters for the map when the source gives none (the server's map route)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def cluster_centroids(
    points: npt.ArrayLike, *, link_m: float, min_points: int = 1
) -> npt.NDArray[np.float32]:
    """Centroids (C, 3) of the groups of ``points`` (N, 3) m chained within ``link_m``,
    largest group first; groups smaller than ``min_points`` are dropped."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not link_m > 0.0:
        raise ValueError(f"link_m must be positive, got {link_m}")
    if len(pts) == 0:
        return np.zeros((0, 3), dtype=np.float32)
    pairs = cKDTree(pts).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(pts), len(pts))
    )
    n, labels = connected_components(graph, directed=False)
    counts = np.bincount(labels, minlength=n)
    sums = np.stack([np.bincount(labels, weights=pts[:, k], minlength=n) for k in range(3)], 1)
    order = [c for c in np.argsort(-counts, kind="stable") if counts[c] >= min_points]
    return (sums[order] / counts[order, None]).astype(np.float32)
