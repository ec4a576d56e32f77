"""2-D Delaunay triangulation by the sweep-hull method of delaunator, compiled with numba.

The reference triangulates with delaunator-cpp. Qhull (scipy) gives the same triangles on the
parity data but takes ~0.55 s for the 105 k points of the 2 mm test field, more than the whole
end-to-end budget; this sweep takes a small fraction of that. Its predicates are plain double
arithmetic, like delaunator-cpp's, so the result is checked (Euler count and orientation of
every triangle, total area equal to the hull's) and Qhull is used whenever the check fails.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ._errors import TerrainError
from ._jit import njit

logger = logging.getLogger(__name__)

_EPSILON = 2.0**-52
_EDGE_STACK_SIZE = 4096


@njit(cache=True, nogil=True)
def _dist2(ax: float, ay: float, bx: float, by: float) -> float:  # pragma: no cover
    dx = ax - bx
    dy = ay - by
    return dx * dx + dy * dy


@njit(cache=True, nogil=True)
def _ccw(  # noqa: PLR0917  # pragma: no cover - compiled
    px: float, py: float, qx: float, qy: float, rx: float, ry: float
) -> bool:
    # delaunator's ``orient``: true when p, q, r turn counter-clockwise (y up)
    return (qy - py) * (rx - qx) - (qx - px) * (ry - qy) < 0.0


@njit(cache=True, nogil=True)
def _in_circle(  # noqa: PLR0917  # pragma: no cover - compiled
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float, px: float, py: float
) -> bool:
    dx = ax - px
    dy = ay - py
    ex = bx - px
    ey = by - py
    fx = cx - px
    fy = cy - py
    ap = dx * dx + dy * dy
    bp = ex * ex + ey * ey
    cp = fx * fx + fy * fy
    return dx * (ey * cp - bp * fy) - dy * (ex * cp - bp * fx) + ap * (ex * fy - ey * fx) < 0.0


@njit(cache=True, nogil=True)
def _circumradius2(  # noqa: PLR0917  # pragma: no cover - compiled
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float
) -> float:
    dx = bx - ax
    dy = by - ay
    ex = cx - ax
    ey = cy - ay
    bl = dx * dx + dy * dy
    cl = ex * ex + ey * ey
    den = dx * ey - dy * ex
    if den == 0.0:
        return np.inf
    d = 0.5 / den
    x = (ey * bl - dy * cl) * d
    y = (dx * cl - ex * bl) * d
    r = x * x + y * y
    return r if math.isfinite(r) else np.inf


@njit(cache=True, nogil=True)
def _hash_key(x: float, y: float, cx: float, cy: float, size: int) -> int:  # pragma: no cover
    dx = x - cx
    dy = y - cy
    s = abs(dx) + abs(dy)
    p = dx / s if s > 0.0 else 0.0
    angle = (3.0 - p if dy > 0.0 else 1.0 + p) / 4.0
    return int(math.floor(angle * size)) % size


@njit(cache=True, nogil=True)
def _link(halfedges: np.ndarray, a: int, b: int) -> None:  # pragma: no cover
    halfedges[a] = b
    if b != -1:
        halfedges[b] = a


@njit(cache=True, nogil=True)
def _seed(xy: np.ndarray) -> tuple[int, int, int, float, float, np.ndarray]:  # pragma: no cover
    # delaunator's seed triangle (centre-most point, its nearest neighbour, smallest
    # circumcircle) and every point's squared distance from that circumcentre
    n = xy.shape[0]
    xs = xy[:, 0]
    ys = xy[:, 1]
    cx = (xs.min() + xs.max()) / 2.0
    cy = (ys.min() + ys.max()) / 2.0
    dists = np.empty(n, dtype=np.float64)
    i0 = 0
    best = np.inf
    for i in range(n):
        d = _dist2(cx, cy, xs[i], ys[i])
        if d < best:
            i0 = i
            best = d
    i1 = -1
    best = np.inf
    for i in range(n):
        if i == i0:
            continue
        d = _dist2(xs[i0], ys[i0], xs[i], ys[i])
        if d < best and d > 0.0:
            i1 = i
            best = d
    if i1 < 0:
        return -1, -1, -1, 0.0, 0.0, dists
    i2 = -1
    best = np.inf
    for i in range(n):
        if i in (i0, i1):
            continue
        r = _circumradius2(xs[i0], ys[i0], xs[i1], ys[i1], xs[i], ys[i])
        if r < best:
            i2 = i
            best = r
    if i2 < 0 or best == np.inf:
        return -1, -1, -1, 0.0, 0.0, dists  # all points collinear
    if _ccw(xs[i0], ys[i0], xs[i1], ys[i1], xs[i2], ys[i2]):
        i1, i2 = i2, i1
    dx = xs[i1] - xs[i0]
    dy = ys[i1] - ys[i0]
    ex = xs[i2] - xs[i0]
    ey = ys[i2] - ys[i0]
    bl = dx * dx + dy * dy
    cl = ex * ex + ey * ey
    d = 0.5 / (dx * ey - dy * ex)
    ccx = xs[i0] + (ey * bl - dy * cl) * d
    ccy = ys[i0] + (dx * cl - ex * bl) * d
    for i in range(n):
        dists[i] = _dist2(xs[i], ys[i], ccx, ccy)
    return i0, i1, i2, ccx, ccy, dists


@njit(cache=True, nogil=True)
def _sweep(  # noqa: PLR0917  # pragma: no cover - compiled
    xy: np.ndarray, order: np.ndarray, i0: int, i1: int, i2: int, ccx: float, ccy: float
) -> tuple[np.ndarray, np.ndarray]:
    n = xy.shape[0]
    xs = xy[:, 0]
    ys = xy[:, 1]
    max_tri = max(2 * n - 5, 1)
    triangles = np.empty(max_tri * 3, dtype=np.int64)
    halfedges = np.empty(max_tri * 3, dtype=np.int64)
    hash_size = int(math.ceil(math.sqrt(n)))
    hull_prev = np.zeros(n, dtype=np.int64)
    hull_next = np.zeros(n, dtype=np.int64)
    hull_tri = np.zeros(n, dtype=np.int64)
    hull_hash = np.full(hash_size, -1, dtype=np.int64)
    edge_stack = np.empty(_EDGE_STACK_SIZE, dtype=np.int64)

    hull_start = i0
    hull_size = 3
    hull_next[i0] = i1
    hull_prev[i2] = i1
    hull_next[i1] = i2
    hull_prev[i0] = i2
    hull_next[i2] = i0
    hull_prev[i1] = i0
    hull_tri[i0] = 0
    hull_tri[i1] = 1
    hull_tri[i2] = 2
    hull_hash[_hash_key(xs[i0], ys[i0], ccx, ccy, hash_size)] = i0
    hull_hash[_hash_key(xs[i1], ys[i1], ccx, ccy, hash_size)] = i1
    hull_hash[_hash_key(xs[i2], ys[i2], ccx, ccy, hash_size)] = i2

    tlen = 0
    triangles[0] = i0
    triangles[1] = i1
    triangles[2] = i2
    halfedges[0] = -1
    halfedges[1] = -1
    halfedges[2] = -1
    tlen = 3

    xp = 0.0
    yp = 0.0
    for k in range(n):
        i = order[k]
        x = xs[i]
        y = ys[i]
        if k > 0 and abs(x - xp) <= _EPSILON and abs(y - yp) <= _EPSILON:
            continue  # near-duplicate
        xp = x
        yp = y
        if i in (i0, i1, i2):
            continue
        start = 0
        key = _hash_key(x, y, ccx, ccy, hash_size)
        for j in range(hash_size):
            start = hull_hash[(key + j) % hash_size]
            if start != -1 and start != hull_next[start]:
                break
        start = hull_prev[start]
        e = start
        while True:
            q = hull_next[e]
            if _ccw(x, y, xs[e], ys[e], xs[q], ys[q]):
                break
            e = q
            if e == start:
                e = -1
                break
        if e == -1:
            continue  # (near-)duplicate of a hull point

        # first triangle from the point
        t = tlen
        triangles[t] = e
        triangles[t + 1] = i
        triangles[t + 2] = hull_next[e]
        _link(halfedges, t, -1)
        _link(halfedges, t + 1, -1)
        _link(halfedges, t + 2, hull_tri[e])
        tlen += 3
        hull_tri[i] = _legalize(
            t + 2, triangles, halfedges, xs, ys, hull_tri, hull_prev, hull_start, edge_stack
        )
        hull_tri[e] = t
        hull_size += 1

        # walk forward through the hull
        nn = hull_next[e]
        while True:
            q = hull_next[nn]
            if not _ccw(x, y, xs[nn], ys[nn], xs[q], ys[q]):
                break
            t = tlen
            triangles[t] = nn
            triangles[t + 1] = i
            triangles[t + 2] = q
            _link(halfedges, t, hull_tri[i])
            _link(halfedges, t + 1, -1)
            _link(halfedges, t + 2, hull_tri[nn])
            tlen += 3
            hull_tri[i] = _legalize(
                t + 2, triangles, halfedges, xs, ys, hull_tri, hull_prev, hull_start, edge_stack
            )
            hull_next[nn] = nn  # removed from the hull
            hull_size -= 1
            nn = q

        # walk backward from the other side
        if e == start:
            while True:
                q = hull_prev[e]
                if not _ccw(x, y, xs[q], ys[q], xs[e], ys[e]):
                    break
                t = tlen
                triangles[t] = q
                triangles[t + 1] = i
                triangles[t + 2] = e
                _link(halfedges, t, -1)
                _link(halfedges, t + 1, hull_tri[e])
                _link(halfedges, t + 2, hull_tri[q])
                tlen += 3
                _legalize(
                    t + 2, triangles, halfedges, xs, ys, hull_tri, hull_prev, hull_start,
                    edge_stack,
                )
                hull_tri[q] = t
                hull_next[e] = e
                hull_size -= 1
                e = q

        hull_start = e
        hull_prev[i] = e
        hull_next[e] = i
        hull_prev[nn] = i
        hull_next[i] = nn
        hull_hash[_hash_key(x, y, ccx, ccy, hash_size)] = i
        hull_hash[_hash_key(xs[e], ys[e], ccx, ccy, hash_size)] = e
    hull = np.empty(hull_size, dtype=np.int64)
    e = hull_start
    for k in range(hull_size):
        hull[k] = e
        e = hull_next[e]
    return triangles[:tlen], hull


@njit(cache=True, nogil=True)
def _legalize(  # noqa: PLR0917  # pragma: no cover - compiled
    a: int,
    triangles: np.ndarray,
    halfedges: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    hull_tri: np.ndarray,
    hull_prev: np.ndarray,
    hull_start: int,
    edge_stack: np.ndarray,
) -> int:
    i = 0
    ar = 0
    while True:
        b = halfedges[a]
        a0 = a - a % 3
        ar = a0 + (a + 2) % 3
        if b == -1:
            if i == 0:
                break
            i -= 1
            a = edge_stack[i]
            continue
        b0 = b - b % 3
        al = a0 + (a + 1) % 3
        bl = b0 + (b + 2) % 3
        p0 = triangles[ar]
        pr = triangles[a]
        pl = triangles[al]
        p1 = triangles[bl]
        if _in_circle(xs[p0], ys[p0], xs[pr], ys[pr], xs[pl], ys[pl], xs[p1], ys[p1]):
            triangles[a] = p1
            triangles[b] = p0
            hbl = halfedges[bl]
            if hbl == -1:
                e = hull_start
                while True:
                    if hull_tri[e] == bl:
                        hull_tri[e] = a
                        break
                    e = hull_prev[e]
                    if e == hull_start:
                        break
            _link(halfedges, a, hbl)
            _link(halfedges, b, halfedges[ar])
            _link(halfedges, ar, bl)
            br = b0 + (b + 1) % 3
            if i < edge_stack.shape[0]:
                edge_stack[i] = br
                i += 1
        else:
            if i == 0:
                break
            i -= 1
            a = edge_stack[i]
    return ar


@njit(cache=True, nogil=True)
def _valid(simplices: np.ndarray, xy: np.ndarray, hull: np.ndarray) -> bool:  # pragma: no cover
    # Euler count (T = 2 V - 2 - H), one orientation, and the triangles tile the hull
    count = simplices.shape[0]
    if count == 0 or hull.size < 3:
        return False
    used = np.zeros(xy.shape[0], dtype=np.bool_)
    positive = 0
    negative = 0
    area2 = 0.0
    for t in range(count):
        a = simplices[t, 0]
        b = simplices[t, 1]
        c = simplices[t, 2]
        used[a] = True
        used[b] = True
        used[c] = True
        cross = (xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - (xy[b, 1] - xy[a, 1]) * (
            xy[c, 0] - xy[a, 0]
        )
        if cross > 0.0:
            positive += 1
        elif cross < 0.0:
            negative += 1
        area2 += abs(cross)
    if count not in (positive, negative):
        return False
    if count != 2 * int(used.sum()) - 2 - hull.size:
        return False
    hull_area2 = 0.0
    for k in range(hull.size):
        p = hull[k]
        q = hull[(k + 1) % hull.size]
        hull_area2 += xy[p, 0] * xy[q, 1] - xy[q, 0] * xy[p, 1]
    hull_area2 = abs(hull_area2)
    return abs(area2 - hull_area2) <= 1e-9 * hull_area2


def delaunay_triangles(xy: np.ndarray) -> np.ndarray:
    """Delaunay triangles of 2-D points, (T, 3) int64 vertex indices.

    The sweep-hull result is used when it passes its consistency check; otherwise (e.g.
    near-degenerate input where plain double predicates fail) Qhull computes it.

    Raises
    ------
    TerrainError
        If the points are all collinear or coincident (no triangle exists).
    """
    pts = np.ascontiguousarray(xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"xy must be (N, 2), got {pts.shape}")
    if pts.shape[0] >= 3:
        i0, i1, i2, ccx, ccy, dists = _seed(pts)
        if i0 >= 0:
            # by distance; on failure again with ties broken by x then y, which makes exact
            # duplicates consecutive so that the sweep skips them
            for tie_break in (False, True):
                if tie_break:
                    order = np.lexsort((pts[:, 1], pts[:, 0], dists))
                else:
                    order = np.argsort(dists)
                flat, hull = _sweep(pts, order, i0, i1, i2, ccx, ccy)
                simplices = flat.reshape(-1, 3)
                if _valid(simplices, pts, hull):
                    return simplices
    logger.debug("sweep-hull check failed for %d points; using Qhull", pts.shape[0])
    # scipy only on this rare path: importing scipy.spatial costs ~0.2 s of the CLI budget
    from scipy.spatial import Delaunay, QhullError  # noqa: PLC0415

    try:
        return np.asarray(Delaunay(pts).simplices, dtype=np.int64)
    except (QhullError, ValueError) as exc:
        raise TerrainError(
            "the points are degenerate in the plane (collinear or coincident: no triangulation)"
        ) from exc
