"""Tumble stability margin: how far the centre of mass is inside the support polygon.

The COM is projected along gravity onto the plane of the gripping feet; the margin is its signed
distance [m] to the nearest edge of the feet's convex hull, positive inside, negative outside.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from robot.errors import StaticsError

logger = logging.getLogger(__name__)


def convex_hull_order(points_2d: np.ndarray) -> list[int]:
    """Indices of the convex hull of (n, 2) points, counter-clockwise (monotone chain)."""
    order = sorted(range(len(points_2d)), key=lambda i: (points_2d[i, 0], points_2d[i, 1]))

    def cross(o: int, a: int, b: int) -> float:
        oa, ob = points_2d[a] - points_2d[o], points_2d[b] - points_2d[o]
        return float(oa[0] * ob[1] - oa[1] * ob[0])

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else min(1.0, max(0.0, float((point - a) @ ab) / denom))
    return float(np.linalg.norm(point - (a + t * ab)))


def _line_to_segment_distance(
    origin: np.ndarray, direction: np.ndarray, a: np.ndarray, b: np.ndarray
) -> float:
    """Distance between the line ``origin + s*direction`` (unit) and the segment ``a-b``."""

    def perp(v: np.ndarray) -> np.ndarray:
        return v - (v @ direction) * direction

    return _segment_distance(np.zeros(3), perp(a - origin), perp(b - origin))


def tumble_stability_margin(
    support_points_world: object, com_world: object, gravity_world: object
) -> float:
    """Signed distance [m] of the COM's projection along gravity to the support polygon's edge.

    ``support_points_world (n,3)``: the gripping feet [m, W]; ``com_world (3,)`` [m, W];
    ``gravity_world (3,)`` [m/s^2, W]. Positive inside the convex hull of the feet, negative
    outside. With one or two feet (or collinear ones) there is no polygon and the margin is minus
    the distance from the gravity line through the COM to the support (zero at best). When gravity
    lies in the support plane the COM cannot be projected and the margin is ``-inf``.
    """
    pts = np.asarray(support_points_world, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise StaticsError(f"support_points_world must be (n>=1, 3), got shape {pts.shape}")
    com = np.asarray(com_world, dtype=float).reshape(3)
    g = np.asarray(gravity_world, dtype=float).reshape(3)
    g_norm = float(np.linalg.norm(g))
    if g_norm == 0.0 or not np.all(np.isfinite(pts)) or not np.all(np.isfinite(com)):
        raise StaticsError("gravity must be non-zero and all points finite")
    down = g / g_norm
    centroid = pts.mean(axis=0)
    spread = np.linalg.svd(pts - centroid, compute_uv=False) if len(pts) >= 3 else np.zeros(2)
    if len(pts) < 3 or spread[1] < 1e-6 * max(spread[0], 1e-12):
        if len(pts) == 1:
            return -float(np.linalg.norm(_perp(pts[0] - com, down)))
        # collinear support: the two extreme points span it
        axis = pts[-1] - pts[0] if len(pts) == 2 else _principal_axis(pts - centroid)
        s = (pts - centroid) @ axis
        a, b = pts[int(np.argmin(s))], pts[int(np.argmax(s))]
        return -_line_to_segment_distance(com, down, a, b)
    _, _, vt = np.linalg.svd(pts - centroid)
    normal = vt[2]
    along = float(down @ normal)
    if abs(along) < 1e-9:
        logger.debug("gravity lies in the support plane: margin -inf")
        return -math.inf
    projected = com + (float((centroid - com) @ normal) / along) * down
    e1 = vt[0]
    e2 = np.cross(normal, e1)
    flat = np.stack([(pts - centroid) @ e1, (pts - centroid) @ e2], axis=1)
    hull = flat[convex_hull_order(flat)]
    p2 = np.array([(projected - centroid) @ e1, (projected - centroid) @ e2])
    inside = True
    dists = []
    for k in range(len(hull)):
        a, b = hull[k], hull[(k + 1) % len(hull)]
        edge = b - a
        if edge[0] * (p2[1] - a[1]) - edge[1] * (p2[0] - a[0]) < 0.0:
            inside = False
        dists.append(_segment_distance(np.append(p2, 0.0), np.append(a, 0.0), np.append(b, 0.0)))
    nearest = min(dists)
    return nearest if inside else -nearest


def _perp(v: np.ndarray, direction: np.ndarray) -> np.ndarray:
    return v - (v @ direction) * direction


def _principal_axis(centred: np.ndarray) -> np.ndarray:
    _, _, vt = np.linalg.svd(centred)
    return vt[0]
