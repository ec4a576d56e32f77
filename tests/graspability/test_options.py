"""Options beyond the reference (spec A4), off by default: dense fill, concave candidates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspability import MatchingSettings, assess, load_gripper, load_point_cloud


@pytest.fixture(scope="module")
def testfield_points(testfield_pcd: Path) -> np.ndarray:
    return load_point_cloud(testfield_pcd)


def test_options_are_off_by_default() -> None:
    settings = MatchingSettings()
    assert not settings.dense_fill and not settings.candidates_below_plane


@pytest.mark.slow
def test_candidates_below_the_plane_extend_the_set_with_the_same_scores(
    testfield_points: np.ndarray,
) -> None:
    gripper = load_gripper("limbero")
    settings = MatchingSettings(voxel_size_m=0.004)
    base = assess(testfield_points, gripper, settings)
    wide = assess(
        testfield_points, gripper, settings.model_copy(update={"candidates_below_plane": True})
    )
    assert wide.start_k == 0 < base.start_k
    assert wide.ijk.shape[0] > base.ijk.shape[0]
    index = {tuple(v): n for n, v in enumerate(wide.ijk.tolist())}
    rows = np.array([index[tuple(v)] for v in base.ijk.tolist()])  # a superset ...
    assert np.array_equal(wide.score[rows], base.score)  # ... with the same windows and scores
    below = wide.points_plane[:, 2] <= 0
    assert below.any() and wide.graspable[below].any()  # concave footholds now count


@pytest.mark.slow
def test_dense_fill_closes_the_surface(testfield_points: np.ndarray) -> None:
    gripper = load_gripper("limbero")
    settings = MatchingSettings(voxel_size_m=0.004)
    sparse = assess(testfield_points, gripper, settings)
    dense = assess(testfield_points, gripper, settings.model_copy(update={"dense_fill": True}))
    # spacing 4 mm instead of ~5.4 mm: more filled points, about one voxel per occupied column
    assert dense.counts["filled_points"] > 1.5 * sparse.counts["filled_points"]
    assert dense.counts["solid_voxels"] > 1.5 * sparse.counts["solid_voxels"]
    assert dense.counts["candidates"] > sparse.counts["candidates"]
