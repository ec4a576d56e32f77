"""Thin a scan for display: browsers draw 100-300 k points smoothly with software WebGL."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def display_indices(
    points: npt.NDArray[np.floating],
    max_points: int,
    *,
    keep: npt.NDArray[np.bool_] | None = None,
    seed: int = 0,
) -> npt.NDArray[np.intp]:
    """Indices (sorted) of at most ``max_points`` points to draw.

    Points flagged in ``keep`` (N,) bool (e.g. the graspable ones) are kept first; the rest
    is filled with an even random sample (seeded, so the same map always looks the same).
    With ``max_points >= N`` every index is returned.
    """
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if max_points < 1:
        raise ValueError(f"max_points must be at least 1, got {max_points}")
    n = len(pts)
    if n <= max_points:
        return np.arange(n, dtype=np.intp)
    rng = np.random.default_rng(seed)
    if keep is None:
        kept = np.empty(0, dtype=np.intp)
    else:
        keep_mask = np.asarray(keep, dtype=bool).reshape(-1)
        if keep_mask.shape != (n,):
            raise ValueError(f"keep must have shape ({n},), got {keep_mask.shape}")
        kept = np.flatnonzero(keep_mask)
        if len(kept) > max_points:
            kept = rng.choice(kept, size=max_points, replace=False)
    rest = np.setdiff1d(np.arange(n, dtype=np.intp), kept, assume_unique=True)
    fill = rng.choice(rest, size=max_points - len(kept), replace=False)
    return np.sort(np.concatenate([kept, fill]).astype(np.intp))


def local_origin(points: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
    """A centre (3,) m to subtract before float32/float16 transfer, so precision stays mm."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return np.zeros(3)
    return 0.5 * (pts.min(axis=0) + pts.max(axis=0))
