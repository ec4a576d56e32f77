"""End-to-end parity with the reference from the .pcd (spec A2, second and third bullets)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspability import (
    MatchingSettings,
    PlaneFrame,
    assess,
    euclidean_clusters,
    load_gripper,
    load_point_cloud,
)

from .conftest import ParityRun

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def testfield_points(testfield_pcd: Path) -> np.ndarray:
    return load_point_cloud(testfield_pcd)


def _reference_frame(run: ParityRun) -> PlaneFrame:
    return PlaneFrame(
        centroid=np.array(run.summary["centroid_input_frame"], dtype=np.float32),
        rotation=np.array(run.summary["rotation_matrix_cols_x_y_n"], dtype=np.float32),
    )


def _graspable_reference(run: ParityRun) -> np.ndarray:
    return np.loadtxt(run.folder / "graspable_points.csv", delimiter=",", skiprows=1)


def test_injected_frame_is_exact_end_to_end(
    parity_run: ParityRun, testfield_points: np.ndarray
) -> None:
    settings = MatchingSettings(z_threshold_m=parity_run.z_threshold_m)
    scored = assess(
        testfield_points, load_gripper("limbero"), settings, frame=_reference_frame(parity_run)
    )
    summary = parity_run.summary
    cand = parity_run.npz("candidates.npz")
    assert scored.counts["downsampled_points"] == summary["points_after_downsampling"]
    assert scored.counts["filled_points"] == summary["points_after_interpolation"]
    assert list(scored.terrain_shape) == summary["terrain_shape"]
    assert scored.start_k == summary["start_k"]
    assert np.array_equal(scored.ijk, parity_run.reference_ijk)
    assert np.array_equal(scored.score, cand["score_recomputed"])
    assert np.array_equal(scored.window_above_top, cand["oob_window"] == 1)
    plane = np.column_stack([cand["px_plane"], cand["py_plane"], cand["pz_plane"]])
    assert np.array_equal(scored.points_plane, plane)
    inputs = np.column_stack([cand["x_input"], cand["y_input"], cand["z_input"]])
    np.testing.assert_allclose(scored.points_input, inputs, atol=2e-6)
    graspable = _graspable_reference(parity_run)[:, :3].astype(np.float32)
    assert np.array_equal(scored.points_plane[scored.graspable], graspable)
    assert scored.counts["clusters"] == summary["clusters"]
    centroids = np.loadtxt(parity_run.folder / "cluster_centroids.csv", delimiter=",", skiprows=1)
    # the same clusters, largest first; PCL leaves the order of equal-sized clusters open
    nearest = [
        int(np.argmin(np.linalg.norm(scored.clusters_plane - c, axis=1))) for c in centroids[:, :3]
    ]
    assert sorted(nearest) == list(range(len(nearest)))
    np.testing.assert_allclose(scored.clusters_plane[nearest], centroids[:, :3], atol=1e-6)
    np.testing.assert_allclose(scored.clusters_input[nearest], centroids[:, 3:], atol=2e-6)
    sizes = euclidean_clusters(scored.points_plane[scored.graspable], 0.062).sizes
    assert np.all(np.diff(sizes[nearest]) <= 0)  # the reference's order is by size too


def test_fitted_frame_meets_the_agreement_thresholds(
    parity_run: ParityRun, testfield_points: np.ndarray
) -> None:
    settings = MatchingSettings(z_threshold_m=parity_run.z_threshold_m)
    scored = assess(testfield_points, load_gripper("limbero"), settings)
    summary = parity_run.summary
    cand = parity_run.npz("candidates.npz")
    assert list(scored.terrain_shape) == summary["terrain_shape"]
    assert scored.start_k == summary["start_k"]
    reference_normal = np.array(summary["rotation_matrix_cols_x_y_n"])[:, 2]
    angle = np.arccos(min(1.0, float(np.dot(scored.rotation[:, 2], reference_normal))))
    assert angle < 1e-5

    ours = {tuple(v): n for n, v in enumerate(scored.ijk.tolist())}
    ref_ijk = parity_run.reference_ijk
    index = np.array([ours.get(tuple(v), -1) for v in ref_ijk.tolist()])
    found = index >= 0
    delta = np.abs(scored.score[np.maximum(index, 0)] - cand["score_recomputed"])
    assert np.mean(found & (delta == 0)) >= 0.990
    assert np.mean(found & (delta <= 1)) >= 0.999
    union = len(set(ours) | {tuple(v) for v in ref_ijk.tolist()})
    differ = union - int(found.sum())
    assert differ <= 0.001 * ref_ijk.shape[0]

    # the reference's graspable set as voxels (its published points are these candidates)
    ref_mask = (cand["score_recomputed"] >= 90) & (cand["pz_plane"] > parity_run.z_threshold_m)
    assert int(ref_mask.sum()) == _graspable_reference(parity_run).shape[0]
    ref_graspable = {tuple(v) for v in ref_ijk[ref_mask].tolist()}
    our_graspable = {tuple(v) for v in scored.ijk[scored.graspable].tolist()}
    jaccard = len(ref_graspable & our_graspable) / len(ref_graspable | our_graspable)
    assert jaccard >= 0.995 or len(ref_graspable ^ our_graspable) <= 2
