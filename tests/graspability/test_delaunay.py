"""The compiled sweep-hull triangulator against Qhull."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, Delaunay

from graspability import TerrainError
from graspability._delaunay import delaunay_triangles


def _triangle_set(simplices: np.ndarray) -> set[tuple[int, ...]]:
    return {tuple(t) for t in np.sort(simplices, axis=1).tolist()}


@pytest.mark.parametrize(("count", "seed"), [(3, 0), (4, 1), (50, 2), (3000, 3), (20_000, 4)])
def test_same_triangles_as_qhull(count: int, seed: int) -> None:
    xy = np.random.default_rng(seed).normal(size=(count, 2))
    ours = delaunay_triangles(xy)
    assert _triangle_set(ours) == _triangle_set(Delaunay(xy).simplices)


def test_testfield_triangles_equal_qhull(shared_data: Path) -> None:
    clouds = np.load(shared_data / "reference" / "testfield_L2" / "clouds.npz")
    xy = clouds["transformed_plane_frame"][:, :2].astype(np.float64)
    ours = delaunay_triangles(xy)
    assert ours.shape == (209_979, 3)
    assert _triangle_set(ours) == _triangle_set(Delaunay(xy).simplices)


def test_regular_grid_with_duplicates_is_a_valid_triangulation() -> None:
    g = np.linspace(0.0, 1.0, 25)
    gx, gy = np.meshgrid(g, g)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    xy = np.vstack([xy, xy[:40]])  # exact duplicates
    tri = delaunay_triangles(xy)
    assert tri.shape[0] == 2 * 24 * 24  # cocircular squares: any diagonal, but all cells covered
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    area = 0.5 * np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    assert area.sum() == pytest.approx(1.0)


def test_collinear_points_are_refused() -> None:
    t = np.linspace(0, 1, 10)
    with pytest.raises(TerrainError, match="degenerate"):
        delaunay_triangles(np.column_stack([t, 2 * t]))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        delaunay_triangles(np.zeros((4, 3)))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 12), st.integers(0, 12)), min_size=3, max_size=120
    ).filter(lambda pts: len(set(pts)) >= 3),
    st.floats(0.001, 1000.0),
)
def test_degenerate_lattices_still_tile_the_hull(
    points: list[tuple[int, int]], scale: float
) -> None:
    # integer lattices are full of collinear and cocircular points, the worst case for the
    # sweep's plain double predicates: the result must still tile the convex hull exactly
    xy = np.array(points, dtype=np.float64) * scale
    unique = np.unique(xy, axis=0)
    centred = unique - unique.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9 * scale) < 2:
        with pytest.raises(TerrainError):
            delaunay_triangles(xy)
        return
    tri = delaunay_triangles(xy)
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    assert np.all(np.abs(cross) > 0), "no flat triangles"
    hull_area = ConvexHull(unique).volume
    assert 0.5 * np.abs(cross).sum() == pytest.approx(hull_area, rel=1e-9)
    assert set(np.unique(tri).tolist()) <= set(range(len(xy)))
