"""Thresholding, clustering and the exported files (spec B8, A1 outputs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspability import (
    MatchingSettings,
    ScoredTerrain,
    assess,
    euclidean_clusters,
    load_gripper,
)
from graspability._export import save_npz, save_ply, score_colours


def test_clusters_link_within_tolerance_largest_first() -> None:
    a = np.array([[0, 0, 0], [0.05, 0, 0], [0.10, 0, 0]], np.float32)  # chained within 0.062
    b = np.array([[1, 1, 0], [1.02, 1, 0]], np.float32)
    c = np.array([[5, 5, 5]], np.float32)
    clusters = euclidean_clusters(np.vstack([c, b, a]), 0.062)
    assert clusters.sizes.tolist() == [3, 2, 1]
    np.testing.assert_allclose(clusters.centroids_plane[0], [0.05, 0, 0], atol=1e-7)
    np.testing.assert_allclose(clusters.centroids_plane[2], [5, 5, 5])
    assert clusters.labels.tolist() == [2, 1, 1, 0, 0, 0]


def test_cluster_size_bounds_drop_clusters() -> None:
    pts = np.array([[0, 0, 0], [0.01, 0, 0], [3, 3, 3]], np.float32)
    clusters = euclidean_clusters(pts, 0.062, min_points=2, max_points=10)
    assert clusters.sizes.tolist() == [2]
    assert clusters.labels.tolist() == [0, 0, -1]
    assert euclidean_clusters(np.empty((0, 3)), 0.062).centroids_plane.shape == (0, 3)
    with pytest.raises(ValueError, match="tolerance"):
        euclidean_clusters(pts, 0.0)


def test_score_bands() -> None:
    colours = score_colours(np.array([95, 90, 89, 75, 65, 55, 40, -3]))
    assert colours[0].tolist() == colours[1].tolist() == [255, 0, 0]
    assert colours[2].tolist() == [255, 128, 0]
    assert colours[-1].tolist() == colours[-2].tolist() == [0, 0, 255]
    assert len({tuple(c) for c in colours.tolist()}) == 6


@pytest.fixture(scope="module")
def small_scored() -> ScoredTerrain:
    # a rough bowl: a synthetic surface small enough to score in a fraction of a second
    rng = np.random.default_rng(7)
    xy = rng.uniform(-0.15, 0.15, (20_000, 2))
    z = 0.6 * (xy[:, 0] ** 2 + xy[:, 1] ** 2) + 0.003 * np.sin(40 * xy[:, 0])
    pts = np.column_stack([xy[:, 0], xy[:, 1], 1.0 + z]).astype(np.float32)
    return assess(pts, load_gripper("hubrobo"), MatchingSettings(voxel_size_m=0.004))


def test_threshold_rule(small_scored: ScoredTerrain) -> None:
    scored = small_scored
    expected = (scored.score >= 90) & (scored.points_plane[:, 2] > 0.0)
    assert np.array_equal(scored.graspable, expected)
    assert scored.score.size > 0


def test_npz_and_ply_round_trip(small_scored: ScoredTerrain, tmp_path: Path) -> None:
    import open3d as o3d  # noqa: PLC0415 - only this test needs open3d (slow import)

    scored = small_scored
    npz = save_npz(scored, tmp_path / "s.npz")
    data = np.load(npz)
    assert np.array_equal(data["score"], scored.score)
    assert np.array_equal(data["points_input"], scored.points_input)
    ply = save_ply(scored, tmp_path / "s.ply")
    cloud = o3d.io.read_point_cloud(str(ply))
    np.testing.assert_allclose(np.asarray(cloud.points), scored.points_input, atol=1e-7)
    expected = score_colours(scored.score) / 255.0
    np.testing.assert_allclose(np.asarray(cloud.colors), expected, atol=1e-6)
