"""Tumble stability of a robot that grips: the support polygon's edges against the grips' pull.

On a 60° wall the centre of mass, projected along gravity, falls outside the polygon of the
feet for any stance (the plain tumble margin of :func:`robot.statics.tumble_stability_margin` is
negative there): a climbing robot stays on because its grippers pull. For each edge of the
polygon of the gripping feet, tumbling away from the wall about that edge is driven by gravity
and resisted by the other grips pulling into the wall (up to their holding force) and by every
grip's holding moment. The margin is the smallest net restoring moment over the edges divided
by the weight: a length [m], how far the centre of mass could still move before the weakest
edge lets go. On a level floor with no grip it is the classic tumble margin.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from robot.statics._stability import convex_hull_order


def grip_stability_margin(
    feet_world: ArrayLike,
    com_world: ArrayLike,
    mass_kg: float,
    *,
    gravity_world: ArrayLike,
    outward_world: ArrayLike,
    holding_force_n: float,
    holding_moment_nm: float,
) -> float:
    """Gripping tumble stability margin [m] of the feet (n, 3) [m, W] that hold.

    ``outward_world`` points out of the wall (the base's z); it orients the feet plane.
    ``holding_force_n`` [N] and ``holding_moment_nm`` [N·m] are what one grip may pull and
    resist. Positive: every edge holds with that much to spare (as a COM shift); negative: the
    robot would tumble off about some edge. NaN with fewer than three non-collinear feet.
    """
    feet = np.asarray(feet_world, dtype=float).reshape(-1, 3)
    com = np.asarray(com_world, dtype=float).reshape(3)
    gravity = np.asarray(gravity_world, dtype=float).reshape(3)
    weight = mass_kg * math.hypot(*gravity.tolist())
    if feet.shape[0] < 3 or weight <= 0:
        return math.nan
    centroid = feet.mean(axis=0)
    _, singular, vt = np.linalg.svd(feet - centroid)
    if singular[1] < 1e-6 * max(singular[0], 1e-12):
        return math.nan
    normal = vt[2]
    if float(normal @ np.asarray(outward_world, dtype=float)) < 0:
        normal = -normal
    e1 = vt[0]
    e2 = _cross(normal, e1)
    flat = np.stack([(feet - centroid) @ e1, (feet - centroid) @ e2], axis=1)
    hull = convex_hull_order(flat)
    weight_vector = mass_kg * gravity
    margins = []
    for k, i in enumerate(hull):
        j = hull[(k + 1) % len(hull)]
        edge = feet[j] - feet[i]
        edge = edge - float(edge @ normal) * normal
        axis = edge / math.hypot(*edge.tolist())  # tumbling about +axis lifts the inside
        inward = _cross(normal, axis)
        tumbling = float(_cross(com - feet[i], weight_vector) @ axis)
        levers = np.clip((feet - feet[i]) @ inward, 0.0, None)
        restoring = holding_force_n * float(levers.sum()) + holding_moment_nm * feet.shape[0]
        margins.append((restoring - tumbling) / weight)
    return float(min(margins))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``np.cross`` costs ten times more on tiny arrays)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
