"""Turn a viser click ray into a scan point: viser gives a ray, never a hit point."""

from __future__ import annotations

import logging

import numpy as np
import numpy.typing as npt

logger = logging.getLogger(__name__)


def pick_point_along_ray(
    points: npt.NDArray[np.floating],
    ray_origin: npt.ArrayLike,
    ray_direction: npt.ArrayLike,
    *,
    radius_m: float,
) -> int | None:
    """Index of the first scan point the ray passes within ``radius_m`` of, or None.

    Parameters
    ----------
    points : (N, 3) array
        Scan points in the scene frame, m.
    ray_origin, ray_direction : (3,)
        The click ray in the same frame (viser's ``ray_origin``/``ray_direction``); the
        direction need not be normalised.
    radius_m : float
        How far off the ray a point may lie and still count as hit, m (about the displayed
        point size, so what looks hit is hit).

    Returns
    -------
    int or None
        Among the points inside the ray's cylinder and in front of the camera, the one
        nearest the camera (the visible surface), ties broken by distance to the ray. None
        when the ray misses the cloud.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    origin = np.asarray(ray_origin, dtype=np.float64).reshape(3)
    direction = np.asarray(ray_direction, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(direction))
    if not np.isfinite(norm) or norm == 0.0:
        raise ValueError("ray_direction must be a finite non-zero vector")
    if not radius_m > 0.0:
        raise ValueError(f"radius_m must be positive, got {radius_m}")
    if len(pts) == 0:
        return None
    direction = direction / norm
    rel = pts - origin
    along = rel @ direction
    perp_sq = np.einsum("ij,ij->i", rel, rel) - along * along
    hit = (along > 0.0) & (perp_sq <= radius_m * radius_m)
    if not np.any(hit):
        return None
    candidates = np.flatnonzero(hit)
    # Nearest surface first; points within one radius of the nearest count as the same
    # surface, and among those the one closest to the ray wins.
    nearest_along = along[candidates].min()
    front = candidates[along[candidates] <= nearest_along + 2.0 * radius_m]
    return int(front[np.argmin(perp_sq[front])])


def nearest_point(points: npt.NDArray[np.floating], target: npt.ArrayLike) -> int:
    """Index of the scan point closest to ``target`` (3,), m; raises on an empty cloud."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points must have shape (N>0, 3), got {pts.shape}")
    diff = pts - np.asarray(target, dtype=np.float64).reshape(3)
    return int(np.argmin(np.einsum("ij,ij->i", diff, diff)))
