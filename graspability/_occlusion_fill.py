"""Occlusion fill: replace the cloud by a regular xy grid linearly interpolated over a
Delaunay triangulation (spec B4), so shadowed gaps in the scan become terrain.

The grid, its spacing and the dropped nodes follow the reference exactly. The reference's
interpolator (delaunator-cpp + libInterpolate) and scipy's Qhull + LinearNDInterpolator give
the same values on the parity data, bit for bit after the float32 cast. Here the triangles come
from a compiled sweep-hull triangulator (:mod:`._delaunay`, Qhull as fallback) and the node
values from :mod:`._triangle_fill`, which uses scipy's exact barycentric arithmetic.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ._delaunay import delaunay_triangles
from ._errors import TerrainError
from ._mask import round_half_away
from ._plane_frame import PlaneFrame
from ._triangle_fill import interpolate_on_grid

logger = logging.getLogger(__name__)

_F = np.float32


@dataclass(frozen=True)
class FilledHeightField:
    """The interpolated grid nodes that became points, plane frame.

    Attributes
    ----------
    points : (M, 3) float32
        Node (x, y, interpolated z), x outer and y inner order; nodes outside the convex
        hull (value exactly 0) are dropped.
    grid_spacing_m : float
        g, the node spacing (about one node per input point over the bounding box).
    grid_shape : tuple[int, int]
        Nodes along x and y, before dropping.
    frame : PlaneFrame | None
        The frame the points live in.
    """

    points: np.ndarray
    grid_spacing_m: float
    grid_shape: tuple[int, int]
    frame: PlaneFrame | None = None

    @property
    def origin_m(self) -> np.ndarray:
        """The grid's first node (min x, min y of the input) in the plane frame; z = 0."""
        if self.points.shape[0] == 0:
            return np.zeros(3, dtype=_F)
        return np.array([self.points[:, 0].min(), self.points[:, 1].min(), 0.0], dtype=_F)


def grid_spacing(count: int, extent_x_m: float, extent_y_m: float) -> float:
    """g = 1 / (round(sqrt(N / (W_x W_y)) * 1e4) / 1e4), C rounding (spec B4).

    The reference's ``(5/3)`` factor is integer division (= 1) and is left out.
    """
    area = float(extent_x_m) * float(extent_y_m)
    if not area > 0:
        raise TerrainError("the cloud has no extent in the plane: cannot build the fill grid")
    density = round_half_away(np.sqrt(count / area) * 1e4) / 1e4
    if not density > 0:
        raise TerrainError("too few points for the fill grid")
    return 1.0 / density


def accumulated_axis(start: float, stop: float, step: float) -> np.ndarray:
    """Nodes ``v, v+g, (v+g)+g, ...`` accumulated in double while strictly below ``stop``."""
    values: list[float] = []
    v = float(start)
    while v < stop:
        values.append(v)
        v += step
    return np.array(values, dtype=np.float64)


def fill_occlusions(
    points_plane: np.ndarray,
    frame: PlaneFrame | None = None,
    *,
    max_spacing_m: float | None = None,
) -> FilledHeightField:
    """Interpolate the plane-frame cloud onto the reference's regular grid.

    Parameters
    ----------
    points_plane : (N, 3) float32
        Transformed cloud, plane frame, metres.
    frame : PlaneFrame, optional
        Carried into the result.
    max_spacing_m : float, optional
        Cap on the grid spacing (the dense-fill option, spec A4); None keeps the reference's.

    Raises
    ------
    TerrainError
        If the points span no area in the plane (Qhull cannot triangulate them).
    """
    p = np.asarray(points_plane, dtype=_F)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] < 3:
        raise TerrainError(f"the fill needs at least 3 points, got {p.shape[0]}")
    lo = p.min(axis=0)
    hi = p.max(axis=0)
    extent = hi - lo
    g = grid_spacing(p.shape[0], float(extent[0]), float(extent[1]))
    if max_spacing_m is not None:
        if not max_spacing_m > 0:
            raise ValueError(f"max_spacing_m must be > 0, got {max_spacing_m}")
        g = min(g, float(max_spacing_m))
    xs = accumulated_axis(float(lo[0]), float(hi[0]), g)
    ys = accumulated_axis(float(lo[1]), float(hi[1]), g)
    xy = p[:, :2].astype(np.float64)
    simplices = delaunay_triangles(xy)
    z = interpolate_on_grid(simplices, xy, p[:, 2].astype(np.float64), xs, ys)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    keep = (z != 0.0) & np.isfinite(z)
    out = np.column_stack([gx[keep], gy[keep], z[keep]]).astype(_F)
    out = out[np.all(np.isfinite(out), axis=1)]
    logger.debug(
        "fill grid %.6f m, %d x %d nodes, %d kept", g, xs.size, ys.size, out.shape[0]
    )
    return FilledHeightField(out, g, (int(xs.size), int(ys.size)), frame)
