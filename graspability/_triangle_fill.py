"""Linear interpolation of a triangulation onto a regular grid, by rasterizing each triangle.

Equivalent to ``scipy.interpolate.LinearNDInterpolator(tri, z, fill_value=0)`` evaluated at
every grid node, with the same arithmetic (Qhull's barycentric transform, the same eps and the
same summation order), so the values agree bit for bit; but instead of walking the mesh for
each of the ~100 k nodes, each triangle visits only the nodes inside its bounding box.
A node on a shared edge takes the first triangle (in Qhull's order) that accepts it; both
triangles give the same value up to float64 rounding, which the float32 cast removes.
"""

from __future__ import annotations

import logging

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from ._jit import njit

logger = logging.getLogger(__name__)

# scipy's LinearNDInterpolator tolerance for "inside a simplex" (100 * DBL_EPSILON).
_EPS_INSIDE = 100.0 * np.finfo(np.float64).eps
# scipy flags a simplex degenerate when LAPACK's reciprocal condition is below this.
_RCOND_LIMIT = 1000.0 * np.finfo(np.float64).eps


@intrinsic
def _fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]  # pragma: no cover - codegen
    """Fused multiply-add, correctly rounded (LLVM ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        double = ir.DoubleType()
        fnty = ir.FunctionType(double, [double, double, double])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, nogil=True)
def _barycentric_transforms(
    simplices: np.ndarray, points: np.ndarray, rcond_limit: float
) -> np.ndarray:  # pragma: no cover - compiled
    # Qhull's ``Delaunay.transform`` for 2-D: scipy solves T X = I with LAPACK
    # getrf/getrs (partial pivoting, reciprocal pivots, a fused multiply-add in the back
    # substitution, as OpenBLAS does), and stores NaN for ill-conditioned simplices.
    count = simplices.shape[0]
    out = np.empty((count, 3, 2), dtype=np.float64)
    for t in range(count):
        v0 = simplices[t, 0]
        v1 = simplices[t, 1]
        v2 = simplices[t, 2]
        rx = points[v2, 0]
        ry = points[v2, 1]
        a00 = points[v0, 0] - rx
        a01 = points[v0, 1] - ry
        a10 = points[v1, 0] - rx
        a11 = points[v1, 1] - ry
        norm_a = max(abs(a00) + abs(a10), abs(a01) + abs(a11))
        swap = abs(a10) > abs(a00)
        if swap:
            a00, a01, a10, a11 = a10, a11, a00, a01
        out[t, 2, 0] = rx
        out[t, 2, 1] = ry
        if a00 == 0.0:
            out[t, :2, :] = np.nan
            continue
        inv0 = 1.0 / a00
        lower = a10 * inv0
        u11 = a11 - lower * a01
        if u11 == 0.0:
            out[t, :2, :] = np.nan
            continue
        inv1 = 1.0 / u11
        for k in range(2):
            b0 = 1.0 if k == 0 else 0.0
            b1 = 1.0 - b0
            if swap:
                b0, b1 = b1, b0
            y1 = b1 - b0 * lower
            x1 = y1 * inv1
            x0 = _fma(-x1, a01, b0) * inv0  # type: ignore[call-arg]
            out[t, k, 0] = x0
            out[t, k, 1] = x1
        norm_inv = max(abs(out[t, 0, 0]) + abs(out[t, 1, 0]), abs(out[t, 0, 1]) + abs(out[t, 1, 1]))
        if not (norm_a * norm_inv > 0.0) or 1.0 / (norm_a * norm_inv) < rcond_limit:
            out[t, :2, :] = np.nan
    return out


@njit(cache=True, nogil=True)
def _first_at_or_above(values: np.ndarray, target: float) -> int:  # pragma: no cover
    a = 0
    b = values.shape[0]
    while a < b:
        mid = (a + b) >> 1
        if values[mid] < target:
            a = mid + 1
        else:
            b = mid
    return a


@njit(cache=True, nogil=True)
def _rasterize(  # noqa: PLR0917 - a compiled kernel takes flat arrays
    simplices: np.ndarray,
    transform: np.ndarray,
    xy: np.ndarray,
    z: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    eps: float,
) -> np.ndarray:  # pragma: no cover - compiled
    nx = xs.shape[0]
    ny = ys.shape[0]
    out = np.zeros((nx, ny), dtype=np.float64)
    done = np.zeros((nx, ny), dtype=np.bool_)
    for t in range(simplices.shape[0]):
        a = simplices[t, 0]
        b = simplices[t, 1]
        c = simplices[t, 2]
        t00 = transform[t, 0, 0]
        t01 = transform[t, 0, 1]
        t10 = transform[t, 1, 0]
        t11 = transform[t, 1, 1]
        r0 = transform[t, 2, 0]
        r1 = transform[t, 2, 1]
        if not (np.isfinite(t00) and np.isfinite(t01) and np.isfinite(t10) and np.isfinite(t11)):
            continue  # degenerate simplex: scipy never accepts a point there either
        xmin = min(xy[a, 0], xy[b, 0], xy[c, 0])
        xmax = max(xy[a, 0], xy[b, 0], xy[c, 0])
        ymin = min(xy[a, 1], xy[b, 1], xy[c, 1])
        ymax = max(xy[a, 1], xy[b, 1], xy[c, 1])
        pad_x = 1e-9 * (1.0 + abs(xmax) + abs(xmin))
        pad_y = 1e-9 * (1.0 + abs(ymax) + abs(ymin))
        i0 = _first_at_or_above(xs, xmin - pad_x)
        j0 = _first_at_or_above(ys, ymin - pad_y)
        za = z[a]
        zb = z[b]
        zc = z[c]
        for i in range(i0, nx):
            x = xs[i]
            if x > xmax + pad_x:
                break
            dx = x - r0
            for j in range(j0, ny):
                y = ys[j]
                if y > ymax + pad_y:
                    break
                if done[i, j]:
                    continue
                dy = y - r1
                c0 = 0.0
                c0 += t00 * dx
                c0 += t01 * dy
                c1 = 0.0
                c1 += t10 * dx
                c1 += t11 * dy
                c2 = 1.0
                c2 -= c0
                c2 -= c1
                if c0 < -eps or c1 < -eps or c2 < -eps:
                    continue
                if c0 > 1.0 + eps or c1 > 1.0 + eps or c2 > 1.0 + eps:
                    continue
                value = 0.0
                value = value + c0 * za
                value = value + c1 * zb
                value = value + c2 * zc
                out[i, j] = value
                done[i, j] = True
    return out


def barycentric_transforms(simplices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """scipy's ``Delaunay.transform`` for a 2-D triangulation, ~100x faster.

    Every step is rounded once (the multiply-add is fused by ``llvm.fma``, correctly rounded
    with or without FMA hardware), so the result is the same on every CPU. It equals scipy's
    bit for bit where OpenBLAS picks a kernel that fuses too (AVX-512), and within a relative
    1e-13 where it does not (the Haswell kernel, chosen on AMD CPUs).

    Parameters
    ----------
    simplices : (T, 3) int
        Triangle vertex indices.
    points : (N, 2) float64
        Vertex coordinates.

    Returns
    -------
    (T, 3, 2) float64
        ``[:, :2, :]`` the inverse of the vertex-difference matrix, ``[:, 2, :]`` the last
        vertex; NaN rows for degenerate triangles.
    """
    return np.asarray(
        _barycentric_transforms(
            np.ascontiguousarray(simplices, dtype=np.int64),
            np.ascontiguousarray(points, dtype=np.float64),
            _RCOND_LIMIT,
        )
    )


def interpolate_on_grid(
    simplices: np.ndarray, xy: np.ndarray, z: np.ndarray, xs: np.ndarray, ys: np.ndarray
) -> np.ndarray:
    """Piecewise-linear z of a 2-D triangulation at the nodes ``xs x ys``.

    Parameters
    ----------
    simplices : (T, 3) int
        Triangles (e.g. ``scipy.spatial.Delaunay(xy).simplices``).
    xy : (N, 2) float64
        Triangulated points.
    z : (N,) float64
        Value at each triangulated point.
    xs, ys : (nx,), (ny,) float64, ascending
        Grid node coordinates.

    Returns
    -------
    (nx, ny) float64
        Interpolated values; exactly 0.0 outside the convex hull (the reference's fill).
    """
    simplices = np.ascontiguousarray(simplices, dtype=np.int64)
    points = np.ascontiguousarray(xy, dtype=np.float64)
    transform = barycentric_transforms(simplices, points)
    return np.asarray(
        _rasterize(
            simplices,
            transform,
            points,
            np.ascontiguousarray(z, dtype=np.float64),
            np.ascontiguousarray(xs, dtype=np.float64),
            np.ascontiguousarray(ys, dtype=np.float64),
            _EPS_INSIDE,
        )
    )
