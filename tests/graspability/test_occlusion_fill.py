"""Occlusion fill (spec B4): the reference's grid, Qhull's triangles, scipy's values.

Exact where no CPU can change the result; within a stated bound where scipy's BLAS can.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import Delaunay

from graspability import TerrainError, fill_occlusions
from graspability._occlusion_fill import accumulated_axis, grid_spacing
from graspability._triangle_fill import barycentric_transforms, interpolate_on_grid


def test_grid_spacing_formula() -> None:
    # limbero_testfield at 2 mm (summary.json): N = 105003 over 1.97867 x 1.34232 m
    g = grid_spacing(105_003, 1.97867131, 1.342316389)
    assert g == pytest.approx(0.005029369000277118, rel=1e-12)


def test_axis_accumulates_in_double_and_stops_strictly_below() -> None:
    axis = accumulated_axis(0.0, 0.3, 0.1)
    # 0, 0.1, 0.2, 0.30000000000000004 -> the last is >= 0.3, so 3 nodes
    assert axis.tolist() == [0.0, 0.1, 0.2]
    assert accumulated_axis(0.0, 0.31, 0.1).size == 4


def _exact_fma(a: float, b: float, c: float) -> float:
    """``a * b + c`` rounded once, as IEEE fma does: exact in rationals, then one rounding."""
    return float(Fraction(a) * Fraction(b) + Fraction(c))


def _transform_by_the_formula(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """One triangle's transform by the kernel's LU steps in plain Python floats (no BLAS)."""
    a00, a01 = float(p0[0] - p2[0]), float(p0[1] - p2[1])
    a10, a11 = float(p1[0] - p2[0]), float(p1[1] - p2[1])
    swap = abs(a10) > abs(a00)
    if swap:
        a00, a01, a10, a11 = a10, a11, a00, a01
    inv0 = 1.0 / a00
    lower = a10 * inv0
    inv1 = 1.0 / (a11 - lower * a01)
    out = np.empty((3, 2))
    for k in range(2):
        b0, b1 = (1.0, 0.0) if k == 0 else (0.0, 1.0)
        if swap:
            b0, b1 = b1, b0
        x1 = (b1 - b0 * lower) * inv1
        out[k] = (_exact_fma(-x1, a01, b0) * inv0, x1)
    out[2] = p2
    return out


def test_transforms_are_the_same_on_every_cpu() -> None:
    # Exact, and so portable: the kernel rounds each step once (its fused multiply-add is
    # llvm.fma, correctly rounded with or without FMA hardware), so it equals the same steps
    # done in exact rationals with one rounding each, whatever the CPU.
    rng = np.random.default_rng(3)
    pts = rng.random((3000, 2))
    tri = Delaunay(pts)
    ours = barycentric_transforms(tri.simplices, tri.points)
    for t in range(0, len(tri.simplices), 17):
        p0, p1, p2 = tri.points[tri.simplices[t]]
        assert np.array_equal(ours[t], _transform_by_the_formula(p0, p1, p2)), t


def test_transforms_match_scipy_to_the_last_bits() -> None:
    # Within a bound, not exact: scipy's Delaunay.transform goes through whichever OpenBLAS
    # kernel the CPU selects; the AVX-512 (SkylakeX) kernels fuse the multiply-add as our
    # kernel does and agree bit for bit, the Haswell kernel (used on AMD) rounds twice and
    # differs in the last bits of about 3 % of the values (relative 1e-13). The degenerate
    # (NaN) triangles are the same on every kernel. The end-to-end parity with the
    # reference's saved outputs (below and in test_assess_parity.py) stays exact.
    rng = np.random.default_rng(3)
    pts = rng.random((3000, 2))
    tri = Delaunay(pts)
    ours = barycentric_transforms(tri.simplices, tri.points)
    ref = tri.transform
    assert np.array_equal(np.isnan(ours), np.isnan(ref))
    finite = ~np.isnan(ref)
    np.testing.assert_allclose(ours[finite], ref[finite], rtol=1e-12, atol=0.0)


def test_grid_values_equal_linear_nd_interpolator() -> None:
    rng = np.random.default_rng(4)
    xy = rng.normal(size=(4000, 2))
    z = np.sin(xy[:, 0]) + xy[:, 1] ** 2
    tri = Delaunay(xy)
    xs = np.linspace(-3, 3, 157)
    ys = np.linspace(-2.5, 2.5, 131)
    ours = interpolate_on_grid(tri.simplices, xy, z, xs, ys)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    ref = LinearNDInterpolator(tri, z, fill_value=0.0)(gx, gy)
    assert np.array_equal(ours.astype(np.float32), ref.astype(np.float32))
    assert (ours == 0).any() and (ours != 0).any()  # both outside and inside the hull


def test_reference_interpolated_cloud_bit_for_bit(shared_data: Path) -> None:
    clouds = np.load(shared_data / "reference" / "testfield_L2" / "clouds.npz")
    filled = fill_occlusions(clouds["transformed_plane_frame"])
    assert filled.grid_shape == (394, 267)
    assert filled.grid_spacing_m == pytest.approx(0.005029369000277118, rel=1e-12)
    assert np.array_equal(filled.points, clouds["interpolated_plane_frame"])


def test_square_gets_filled_including_the_hole() -> None:
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 1, (3000, 2))
    xy = xy[np.hypot(xy[:, 0] - 0.5, xy[:, 1] - 0.5) > 0.2]  # an occluded disc
    z = 0.1 * xy[:, 0] + 0.05
    filled = fill_occlusions(np.column_stack([xy, z]).astype(np.float32))
    p = filled.points
    in_hole = np.hypot(p[:, 0] - 0.5, p[:, 1] - 0.5) < 0.15
    assert in_hole.sum() > 50  # the occlusion is bridged by the triangulation
    np.testing.assert_allclose(p[:, 2], 0.1 * p[:, 0] + 0.05, atol=1e-6)


def test_degenerate_fill_inputs() -> None:
    with pytest.raises(TerrainError, match="at least 3"):
        fill_occlusions(np.zeros((2, 3), np.float32))
    line = np.column_stack([np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)]).astype(np.float32)
    with pytest.raises(TerrainError):
        fill_occlusions(line)
