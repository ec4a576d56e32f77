"""Checks on a cloud before it is scored: coordinates, units, stray points, point density.

The reference scores whatever it is given, so a scan in millimetres, one stray point far away
or voxels much finer than the scan give an empty or poor map without a word. These checks turn
the cases that cannot give a meaningful map into a :class:`TerrainError` that says what to do,
and the one that gives a valid but likely poor map (voxels much finer than the scan) into a
warning carried by the result. They only read the cloud: a scan that passes is scored exactly
as before (the parity tests hold).
"""

from __future__ import annotations

import math

import numpy as np

from ._errors import TerrainError

MAX_SPAN_M = 100.0
"""Largest bulk extent of a scan [m]. A climbing robot's terrain scan spans metres; a span past
this means other units (a 1.5 m scan in millimetres spans 1500)."""

OUTLIER_MIN_POINTS = 50
"""Below this many points the bulk (percentiles) says too little to call any point stray."""

BULK_PERCENTILES = (1.0, 99.0)
"""The bulk of a scan along each axis: between these percentiles."""

SPARSE_LATTICE_RATIO = 6.0
"""Fill-grid spacing over voxel size above which the result carries a density warning. The
fill lattice is coarser than the voxels on every shared scan (2.5x for the test field at 2 mm,
where the map is good); at 7.9x (artificial_rocks at 2 mm, 16 mm lattice) 9 points are
graspable against 2,257 at 4 mm."""


def check_coordinates(cloud: np.ndarray) -> None:
    """Refuse arrays that are not float coordinates: bool, text, objects, complex, integers.

    Integers are refused rather than read as metres: an integer scan is almost always in
    millimetres (or another unit) and would score as a field of metre-sized steps.
    """
    kind = cloud.dtype.kind
    if kind == "f":
        return
    if kind in "iu":
        raise TerrainError(
            f"the points are integers (dtype {cloud.dtype}); the engine takes coordinates in "
            "metres as floats: pass points / 1000.0 for millimetres, or points.astype(float) "
            "if they really are whole metres")
    raise TerrainError(
        f"the points must be numbers (float coordinates in metres), got dtype {cloud.dtype}")


def bulk_bounds(finite: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.percentile(finite, BULK_PERCENTILES, axis=0)``, value for value.

    numpy's own (2.4) passes its partition indices through ``np.unique``, whose first call in a
    process imports ``numpy.ma`` (~0.01 s of the first map) to ask whether they are masked.
    This is numpy's linear method step by step: the two order statistics around
    ``(n - 1) * q`` (``np.partition``) and numpy's ``_lerp`` between them, weighted by the
    fraction, from the upper one when it is 0.5 or more. ``test_input_checks.py`` compares
    the two bit for bit.

    Parameters
    ----------
    finite : (N, 3) float, N >= 1
        Finite points, metres.

    Returns
    -------
    lo, hi : (3,) float64 (float32 input) or the input's float type
        The ``BULK_PERCENTILES`` along each axis.
    """
    count = finite.shape[0]
    virtual = (count - 1) * (np.asarray(BULK_PERCENTILES, dtype=np.float64) / 100.0)
    below = np.floor(virtual).astype(np.intp)
    above = np.minimum(below + 1, count - 1)
    kth = sorted({int(k) for k in (*below, *above)})
    ordered = np.partition(finite, kth, axis=0)
    weight = (virtual - below)[:, None]
    low, high = ordered[below], ordered[above]
    step = high - low
    bounds = np.where(weight >= 0.5, high - step * (1 - weight), low + step * weight)
    return bounds[0], bounds[1]


def check_extent(finite: np.ndarray) -> None:
    """Refuse a scan whose bulk spans more than ``MAX_SPAN_M`` (other units) or that has stray
    points far outside its bulk (they stretch the fill grid over empty space).

    Parameters
    ----------
    finite : (N, 3) float
        The cloud's finite points, metres.
    """
    if finite.shape[0] == 0:
        return
    if finite.shape[0] < OUTLIER_MIN_POINTS:
        lo, hi = finite.min(axis=0), finite.max(axis=0)
    else:
        lo, hi = bulk_bounds(finite)
    span = float(np.max(hi - lo))
    if span > MAX_SPAN_M:
        raise TerrainError(
            f"the scan spans {span:.4g} m across (its bulk, {BULK_PERCENTILES[0]:g}th to "
            f"{BULK_PERCENTILES[1]:g}th percentile): coordinates must be metres; for a scan in "
            "millimetres divide by 1000")
    if finite.shape[0] < OUTLIER_MIN_POINTS:
        return
    margin = max(span, 0.1)  # beyond the bulk by more than the bulk's own size
    beyond = np.maximum(lo - finite, finite - hi).max(axis=1)
    stray = beyond > margin
    count = int(np.count_nonzero(stray))
    if count:
        worst = float(beyond[stray].max())
        raise TerrainError(
            f"{count} of {finite.shape[0]} points {'lie' if count > 1 else 'lies'} far outside the "
            f"scan (up to {worst:.4g} m beyond its bulk, which spans {span:.3g} m): they would "
            "stretch the fill grid over empty space and spoil the map; crop the scan to the "
            "terrain (e.g. drop points beyond the bulk's box) and score again")


def density_warning(grid_spacing_m: float, voxel_size_m: float) -> str | None:
    """A hint when the fill lattice is much coarser than the voxels, else ``None``."""
    ratio = grid_spacing_m / voxel_size_m
    if ratio <= SPARSE_LATTICE_RATIO:
        return None
    return (
        f"the scan's points are about {grid_spacing_m * 1000:.3g} mm apart (fill grid), "
        f"{ratio:.1f} times the {voxel_size_m * 1000:g} mm voxels: most voxels stay empty and "
        f"scores run low; try a voxel of {math.ceil(grid_spacing_m * 1000 / 4):d} mm or more, "
        "or dense_fill (--dense-fill: a fill grid as fine as the voxels)")
