"""Compiled window counts over the sparse terrain: n_T and n_M per candidate (spec B7).

The terrain is a thin lattice (about one solid voxel per occupied column), so a window of
S x S x H cells holds only ~1 k solid voxels. The voxels are kept sorted in scan order with a
row index over x; for each candidate and each window row a binary search finds the row's
voxels inside the window's y range, and only those are visited. Work grows with the solid
voxels inside windows, never with the dense box (41 M cells at 2 mm, 1.57 G for
``artificial_rocks``).
"""

from __future__ import annotations

import logging

import numba
import numpy as np

from ._jit import njit, prange

logger = logging.getLogger(__name__)

# OpenMP first: Debian's TBB is too old for numba (it warns and falls back), and the workqueue
# layer cannot serve two threads calling in at once.
numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]  # type: ignore[attr-defined]


@njit(cache=True, nogil=True, parallel=True)
def _count_windows(  # noqa: PLR0917 - a compiled kernel takes flat arrays
    row_start: np.ndarray,
    ys: np.ndarray,
    zs: np.ndarray,
    cand_i: np.ndarray,
    cand_j: np.ndarray,
    cand_k: np.ndarray,
    mask: np.ndarray,
    half_index: int,
    layers_below: int,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    size = mask.shape[0]
    height = mask.shape[2]
    nx = row_start.shape[0] - 1
    count = cand_i.shape[0]
    solid_in_window = np.zeros(count, dtype=np.int32)
    solid_in_mask = np.zeros(count, dtype=np.int32)
    for c in prange(count):
        x0 = cand_i[c] - half_index
        y0 = cand_j[c] - half_index
        z0 = cand_k[c] - layers_below
        n_t = 0
        n_m = 0
        for x in range(max(x0, 0), min(x0 + size, nx)):
            lo = row_start[x]
            hi = row_start[x + 1]
            # first voxel of this row with y >= y0 (binary search)
            a = lo
            b = hi
            while a < b:
                mid = (a + b) >> 1
                if ys[mid] < y0:
                    a = mid + 1
                else:
                    b = mid
            y_end = y0 + size
            p = a
            while p < hi and ys[p] < y_end:
                dz = zs[p] - z0
                if 0 <= dz < height:
                    n_t += 1
                    n_m += mask[x - x0, ys[p] - y0, dz]
                p += 1
        solid_in_window[c] = n_t
        solid_in_mask[c] = n_m
    return solid_in_window, solid_in_mask


def window_counts(
    ijk_sorted: np.ndarray,
    nx: int,
    candidates: np.ndarray,
    *,
    mask_solid: np.ndarray,
    half_index: int,
    layers_below: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Count solid voxels per candidate window, and those that fall on the mask's solid cells.

    Parameters
    ----------
    ijk_sorted : (M, 3) int
        Solid terrain voxels, sorted x, then y, then z.
    nx : int
        Terrain extent in x (voxels).
    candidates : (K, 3) int
        Candidate voxel indices.
    mask_solid : (S, S, H) bool
        Gripper mask, local z = 0 the spine-tip layer.
    half_index : int
        Local x/y of the candidate inside the window (int(half)).
    layers_below : int
        Mask layers below the candidate (H - extra_sheet): the window spans
        ``k - layers_below .. k - layers_below + H - 1``. Cells outside the terrain count as 0.

    Returns
    -------
    n_t, n_m : (K,) int32
        Solid voxels in the window, and solid voxels on solid mask cells.
    """
    ijk = np.asarray(ijk_sorted)
    row_start = np.searchsorted(ijk[:, 0], np.arange(nx + 1)).astype(np.int64)
    ys = np.ascontiguousarray(ijk[:, 1], dtype=np.int64)
    zs = np.ascontiguousarray(ijk[:, 2], dtype=np.int64)
    cand = np.asarray(candidates, dtype=np.int64)
    mask = np.ascontiguousarray(mask_solid, dtype=np.uint8)
    n_t, n_m = _count_windows(
        row_start,
        ys,
        zs,
        np.ascontiguousarray(cand[:, 0]),
        np.ascontiguousarray(cand[:, 1]),
        np.ascontiguousarray(cand[:, 2]),
        mask,
        int(half_index),
        int(layers_below),
    )
    return n_t, n_m
