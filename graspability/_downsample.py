"""Voxel-grid downsampling, PCL ``VoxelGrid`` semantics (spec B2).

Thins the raw scan to one point per occupied leaf, so the later stages see a density set by
the voxel size rather than by the sensor.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

_F = np.float32


@dataclass(frozen=True)
class DownsampledCloud:
    """One float32 mean point per occupied leaf, in the input frame.

    Attributes
    ----------
    points : (N, 3) float32
        Leaf means, ordered by PCL's linear leaf index (x fastest, then y, then z).
    voxel_size_m : float
        Leaf edge, metres. The grid sits at multiples of the leaf (origin 0 of the frame).
    input_count : int
        Finite input points that went in.
    """

    points: np.ndarray
    voxel_size_m: float
    input_count: int

    @property
    def origin_m(self) -> np.ndarray:
        """The leaf grid's origin: PCL aligns leaves to multiples of the leaf size."""
        return np.zeros(3, dtype=_F)


def voxel_downsample(points: np.ndarray, voxel_size_m: float) -> DownsampledCloud:
    """Replace the points of each ``voxel_size_m`` leaf by their float32 mean.

    Parameters
    ----------
    points : (N, 3) float
        Cloud in any frame, metres. Non-finite points are ignored.
    voxel_size_m : float
        Leaf edge, metres (> 0).

    Notes
    -----
    Leaf of a point: ``floor(p * (1f / float32(leaf)))`` per axis, all float32 as PCL.
    Output order: ascending linear leaf index with x fastest. Within a leaf the float32 sum
    runs in input order (PCL's unstable sort leaves that order unspecified; the difference
    is a few float32 rounding steps).
    """
    if not voxel_size_m > 0:
        raise ValueError(f"voxel_size_m must be > 0, got {voxel_size_m}")
    p = np.asarray(points, dtype=_F)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {p.shape}")
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] == 0:
        return DownsampledCloud(np.empty((0, 3), dtype=_F), float(voxel_size_m), 0)
    # PCL stores the leaf as float and inverts it in float: 1 / 0.002f = 499.99997, not 500.
    inverse_leaf = _F(1.0) / _F(voxel_size_m)
    cells = np.floor(p * inverse_leaf).astype(np.int64)
    lo = cells.min(axis=0)
    span = cells.max(axis=0) - lo + 1
    rel = cells - lo
    linear = rel[:, 0] + span[0] * (rel[:, 1] + span[1] * rel[:, 2])
    count = linear.size
    if int(linear.max()) < (2**62) // count:
        # the stable order by one unstable sort of unique keys (about 5x faster than timsort)
        order = np.sort(linear * count + np.arange(count)) % count
    else:
        order = np.argsort(linear, kind="stable")
    linear_sorted = linear[order]
    starts = np.flatnonzero(np.r_[True, linear_sorted[1:] != linear_sorted[:-1]])
    counts = np.diff(np.r_[starts, linear_sorted.size]).astype(_F)
    sums = np.add.reduceat(p[order], starts, axis=0, dtype=_F)
    means = (sums / counts[:, None]).astype(_F)
    logger.debug("downsampled %d -> %d points at %.4f m", p.shape[0], means.shape[0], voxel_size_m)
    return DownsampledCloud(means, float(voxel_size_m), int(p.shape[0]))
