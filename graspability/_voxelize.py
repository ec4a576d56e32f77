"""Voxelization of the filled height field into a sparse solid-voxel set (spec B5).

The reference stores a dense ``int[x][y][z]`` array (41 M cells for the 2 mm test field, and
1.57 G cells for ``artificial_rocks`` at 2 mm). Only its solid cells matter, so this keeps
their indices, sorted in the reference's scan order (x, then y, then z), plus the array shape:
memory grows with the number of points, not with the bounding box.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ._downsample import voxel_downsample
from ._errors import TerrainError
from ._plane_frame import PlaneFrame

logger = logging.getLogger(__name__)

_F = np.float32


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique`` of a 1-D int array, by one sort (numpy 2's ``unique`` is ~40x slower)."""
    ordered = np.sort(values)
    if ordered.size < 2:
        return ordered
    keep = np.empty(ordered.size, dtype=bool)
    keep[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
    return ordered[keep]


def _unique_scan_order(idx: np.ndarray, dims: tuple[int, int, int]) -> np.ndarray:
    """(M, 3) int32: the distinct rows of int64 ``idx`` (all inside ``dims``), in scan order."""
    linear = sorted_unique((idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2])
    i, rest = np.divmod(linear, dims[1] * dims[2])
    j, k = np.divmod(rest, dims[2])
    return np.column_stack([i, j, k]).astype(np.int32)


@dataclass(frozen=True)
class TerrainVoxels:
    """Solid voxels of the terrain matrix, in the regression-plane frame.

    Attributes
    ----------
    ijk : (M, 3) int32
        Unique solid-voxel indices, sorted x-major then y then z (the reference's scan order).
    shape : tuple[int, int, int]
        Extent of the reference's dense array per axis (voxels).
    origin_m : (3,) float32
        Plane-frame coordinates of index (0, 0, 0): the per-axis minimum of the filled cloud.
    voxel_size_m : float
        Voxel edge, metres.
    frame : PlaneFrame | None
        The plane frame the indices live in (None when built from bare indices).
    """

    ijk: np.ndarray
    shape: tuple[int, int, int]
    origin_m: np.ndarray
    voxel_size_m: float
    frame: PlaneFrame | None = None

    @staticmethod
    def from_indices(
        ijk: np.ndarray,
        shape: tuple[int, int, int] | np.ndarray,
        origin_m: np.ndarray,
        voxel_size_m: float,
        frame: PlaneFrame | None = None,
    ) -> TerrainVoxels:
        """Build from any (M, 3) index array: validates, deduplicates and sorts to scan order."""
        idx = np.asarray(ijk)
        if idx.ndim != 2 or idx.shape[1] != 3:
            raise ValueError(f"ijk must be (M, 3), got {idx.shape}")
        dims = tuple(int(s) for s in np.asarray(shape).reshape(-1))
        if len(dims) != 3 or min(dims) < 1:
            raise ValueError(f"shape must be 3 positive sizes, got {dims}")
        idx = idx.astype(np.int64)
        if idx.size and (idx.min() < 0 or np.any(idx.max(axis=0) >= np.asarray(dims))):
            raise ValueError(f"ijk has indices outside shape {dims}")
        shape3 = (dims[0], dims[1], dims[2])
        origin = np.asarray(origin_m, dtype=_F).reshape(3)
        return TerrainVoxels(
            ijk=_unique_scan_order(idx, shape3),
            shape=shape3,
            origin_m=origin,
            voxel_size_m=float(voxel_size_m),
            frame=frame,
        )

    def index_to_plane(self, ijk: np.ndarray) -> np.ndarray:
        """Reference coordinates of voxel indices (spec B8), plane frame, float32.

        ``(index - voxel/4) * voxel + origin`` in float64: the lower voxel corner shifted by
        the reference's unit slip (voxel/4 added in voxel units), stored as float32.
        """
        v = self.voxel_size_m
        idx = np.asarray(ijk, dtype=np.float64)
        out = (idx - v / 4.0) * v + self.origin_m.astype(np.float64)
        return out.astype(_F)


def _shares_a_leaf(points: np.ndarray, voxel_size_m: float) -> bool:
    """Whether two points fall in one PCL leaf (then the voxel-grid pass averages them)."""
    cells = np.floor(points * (_F(1.0) / _F(voxel_size_m))).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    linear = np.sort(cells[:, 0] + span[0] * (cells[:, 1] + span[1] * cells[:, 2]))
    return bool(np.any(linear[1:] == linear[:-1]))


def voxelize(
    points_plane: np.ndarray, voxel_size_m: float, frame: PlaneFrame | None = None
) -> TerrainVoxels:
    """Voxelize a plane-frame cloud the way the reference builds its terrain matrix.

    Parameters
    ----------
    points_plane : (N, 3) float32
        The filled height field, plane frame, metres.
    voxel_size_m : float
        Voxel edge, metres.
    frame : PlaneFrame, optional
        Carried into the result.

    Notes
    -----
    Shape per axis: ``trunc((max - min) / v) + 1`` (float32 difference, divided in double).
    A second PCL voxel-grid pass averages points sharing a leaf (a no-op when the fill spacing
    exceeds the voxel). Index: ``trunc((p - min) / v + v / 4)`` in double. A point the
    reference would write past the end of its array (possible only within 0.0005 voxel of
    the top boundary) is dropped with a warning instead.
    """
    p = np.asarray(points_plane, dtype=_F)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise TerrainError(f"nothing to voxelize: {p.shape[0] if p.ndim == 2 else 0} points")
    lo = p.min(axis=0)
    hi = p.max(axis=0)
    v = float(voxel_size_m)
    dims = np.trunc((hi - lo).astype(np.float64) / v).astype(np.int64) + 1
    if _shares_a_leaf(p, v):
        p = voxel_downsample(p, v).points  # the reference's second voxel-grid pass
    rel = (p - lo).astype(np.float64)
    idx = np.trunc(rel / v + v / 4.0).astype(np.int64)
    inside = np.all(idx < dims, axis=1) & np.all(idx >= 0, axis=1)
    if not np.all(inside):
        logger.warning(
            "%d point(s) fell one cell past the terrain array (reference writes out of "
            "bounds there); dropped", int((~inside).sum())
        )
        idx = idx[inside]
    shape = (int(dims[0]), int(dims[1]), int(dims[2]))
    terrain = TerrainVoxels(
        ijk=_unique_scan_order(idx, shape),
        shape=shape,
        origin_m=lo.astype(_F),
        voxel_size_m=v,
        frame=frame,
    )
    logger.debug("terrain %s, %d solid voxels", terrain.shape, terrain.ijk.shape[0])
    return terrain
