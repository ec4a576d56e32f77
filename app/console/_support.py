"""Support polygon geometry for the scene: the gripping feet seen along gravity."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def _plane_basis(normal: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], ...]:
    n = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return e1, e2


def support_polygon_order(
    feet_world: npt.ArrayLike, gravity_world: npt.ArrayLike
) -> npt.NDArray[np.intp]:
    """Indices of the feet (M, 3) on the convex hull seen along gravity, counter-clockwise.

    Feet inside the hull are left out. Two feet give a segment, one a point; gravity must be
    a non-zero vector (m/s², its length does not matter).
    """
    feet = np.asarray(feet_world, dtype=np.float64).reshape(-1, 3)
    g = np.asarray(gravity_world, dtype=np.float64).reshape(3)
    if not np.linalg.norm(g) > 0.0:
        raise ValueError("gravity_world must be a non-zero vector")
    if len(feet) <= 2:
        return np.arange(len(feet), dtype=np.intp)
    e1, e2 = _plane_basis(-g)
    # Snap to a nanometre so feet stacked along gravity coincide, then keep one of each.
    uv = np.round(np.stack([feet @ e1, feet @ e2], axis=1), 9) + 0.0
    _, first = np.unique(uv, axis=0, return_index=True)
    # Monotone chain on the projected feet (at most four of them: no need for scipy).
    order = sorted(first.tolist(), key=lambda i: (uv[i, 0], uv[i, 1]))
    if len(order) <= 2:
        return np.array(order, dtype=np.intp)

    def cross(o: int, a: int, b: int) -> float:
        return float(
            (uv[a, 0] - uv[o, 0]) * (uv[b, 1] - uv[o, 1])
            - (uv[a, 1] - uv[o, 1]) * (uv[b, 0] - uv[o, 0])
        )

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 1e-12:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 1e-12:
            upper.pop()
        upper.append(i)
    return np.array(lower[:-1] + upper[:-1], dtype=np.intp)


def polygon_segments(vertices: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """Closed polygon (M, 3) → (M, 2, 3) float32 line segments for viser ``add_line_segments``.

    One vertex gives no segment; two give the single segment between them.
    """
    v = np.asarray(vertices, dtype=np.float32).reshape(-1, 3)
    if len(v) < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    if len(v) == 2:
        return v[None, :, :].copy()
    return np.stack([v, np.roll(v, -1, axis=0)], axis=1)


def project_along(
    points_world: npt.ArrayLike, gravity_world: npt.ArrayLike, through_world: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Project points (M, 3) along gravity onto the plane through ``through_world`` ⊥ gravity.

    Draws the support polygon and the centre of mass in one plane, so the margin reads as
    a distance on screen.
    """
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    g = np.asarray(gravity_world, dtype=np.float64).reshape(3)
    g = g / np.linalg.norm(g)
    offset = (pts - np.asarray(through_world, dtype=np.float64).reshape(3)) @ g
    return pts - offset[:, None] * g[None, :]
