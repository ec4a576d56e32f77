"""Voxel matching from the reference's saved terrain: exact (spec A2, first bullet)."""

from __future__ import annotations

import numpy as np
import pytest

from graspability._mask import build_gripper_mask
from graspability._score import lowest_candidate_layer, penalised_score, score_terrain
from graspability._settings import MatchingSettings, load_gripper
from graspability._voxelize import TerrainVoxels

from .conftest import ParityRun


def _saved_terrain(run: ParityRun) -> TerrainVoxels:
    saved = run.npz("terrain_solid_voxels.npz")
    return TerrainVoxels.from_indices(
        saved["ijk"], saved["shape"], saved["offset_min_xyz_plane_frame"], 0.002
    )


def test_scores_from_saved_terrain_are_exact(parity_run: ParityRun) -> None:
    terrain = _saved_terrain(parity_run)
    mask = build_gripper_mask(load_gripper("limbero"), 0.002)
    scores = score_terrain(terrain, mask, MatchingSettings(z_threshold_m=parity_run.z_threshold_m))
    cand = parity_run.npz("candidates.npz")
    assert scores.start_k == parity_run.summary["start_k"]
    assert np.array_equal(scores.ijk, parity_run.reference_ijk)
    oob = cand["oob_window"] == 1
    assert np.array_equal(scores.window_above_top, oob)
    # score_recomputed uses zero padding above the array, so it holds for oob candidates too
    assert np.array_equal(scores.score, cand["score_recomputed"])
    inside = ~oob
    assert np.array_equal(scores.solid_in_window[inside], cand["solid_in_window"][inside])
    assert np.array_equal(scores.solid_in_mask[inside], cand["proper"][inside])
    assert np.array_equal(scores.graspability_percent[inside], cand["graspability_float"][inside])
    # where the reference is uncorrupted, our score is its published score
    clean = inside & (cand["ref_corrupted_by_zflip_bug"] == 0)
    assert np.array_equal(scores.score[clean], cand["ref_score"][clean])


def test_reference_float32_step_matters() -> None:
    # 29/100 in float32 is 0.28999999165534973; x100 in double then float32 gives 29.0 -> 29,
    # while pure float64 0.29*100 = 28.999999999999996 -> 28 (spec B10).
    _, _, score = penalised_score(np.array([200]), np.array([58]), 100)
    assert score.tolist() == [29]
    assert int(np.trunc(58 / 200 * 100)) == 28


def test_tsv_penalty_only_above_60_percent() -> None:
    n_t = np.array([87, 50, 50, 101])
    n_m = np.array([57, 30, 29, 101])
    percent, score_float, score = penalised_score(n_t, n_m, 100)
    # 65.5 % with 87 voxels: 65.517 - 13 = 52.5 -> 52 ; 60 % with 50: 60 - 50 = 10
    # 58 % with 50: no penalty ; 101 > TSV: no penalty
    assert score.tolist() == [52, 10, 58, 100]
    assert score_float[0] == pytest.approx(52.517, abs=1e-3)
    assert percent.dtype == np.float32


def test_penalty_can_go_negative_and_truncates_toward_zero() -> None:
    _, score_float, score = penalised_score(np.array([3]), np.array([2]), 100)
    assert score_float[0] < 0
    assert score[0] == int(np.trunc(score_float[0]))


def test_start_k_threshold() -> None:
    assert lowest_candidate_layer(-0.0492585823, 0.002, 0.0) == 24
    assert lowest_candidate_layer(-0.0492585823, 0.002, 0.015) == 32


def _tiny_terrain(points: list[tuple[int, int, int]], shape: tuple[int, int, int]) -> TerrainVoxels:
    return TerrainVoxels.from_indices(np.array(points), shape, np.zeros(3), 0.004)


def test_flat_floor_hand_counted() -> None:
    # HubRobo at 4 mm: 24 x 24 x 4 mask. A flat floor at k = 5 in a 40 x 40 x 8 box.
    mask = build_gripper_mask(load_gripper("hubrobo"), 0.004)
    size, height, half = mask.size, mask.height, mask.half_index
    floor = [(x, y, 5) for x in range(40) for y in range(40)]
    terrain = _tiny_terrain(floor, (40, 40, 8))
    settings = MatchingSettings(voxel_size_m=0.004, extra_sheet=1, solid_voxel_threshold=100)
    scores = score_terrain(terrain, mask, settings)
    margin = half + 1
    expected_xy = [(x, y) for x in range(margin, 40 - margin) for y in range(margin, 40 - margin)]
    assert scores.ijk[:, :2].tolist() == [list(p) for p in expected_xy]
    # every window sees the full floor at local z = H - E (the candidate's own layer)
    assert np.all(scores.solid_in_window == size * size)
    layer = height - settings.extra_sheet
    assert np.all(scores.solid_in_mask == int(mask.solid[:, :, layer].sum()))


def test_windows_above_the_top_read_zeros() -> None:
    mask = build_gripper_mask(load_gripper("hubrobo"), 0.004)
    top = [(x, y, 3) for x in range(40) for y in range(40)]
    terrain = _tiny_terrain(top, (40, 40, 4))
    scores = score_terrain(terrain, mask, MatchingSettings(voxel_size_m=0.004, extra_sheet=2))
    assert scores.window_above_top.all()
    assert np.all(scores.solid_in_window == mask.size**2)


def test_voxel_size_mismatch_is_refused() -> None:
    mask = build_gripper_mask(load_gripper("hubrobo"), 0.002)
    terrain = _tiny_terrain([(0, 0, 0)], (1, 1, 1))
    with pytest.raises(ValueError, match="differs from terrain voxel"):
        score_terrain(terrain, mask, MatchingSettings(voxel_size_m=0.004))


def _dense_reference_counts(
    terrain: TerrainVoxels, mask_solid: np.ndarray, candidates: np.ndarray, extra_sheet: int
) -> tuple[np.ndarray, np.ndarray]:
    """The reference's loop on a dense, zero-padded array (test-sized terrains only)."""
    size, _, height = mask_solid.shape
    half = (size - 1) // 2 if size % 2 else size // 2 - 1
    below = height - extra_sheet
    dense = np.zeros((terrain.shape[0], terrain.shape[1], terrain.shape[2] + below + height), bool)
    dense[terrain.ijk[:, 0], terrain.ijk[:, 1], terrain.ijk[:, 2] + below] = True
    n_t, n_m = [], []
    for i, j, k in candidates.tolist():
        window = dense[i - half : i - half + size, j - half : j - half + size, k : k + height]
        n_t.append(int(window.sum()))
        n_m.append(int((window & mask_solid).sum()))
    return np.array(n_t), np.array(n_m)


@pytest.mark.parametrize(
    ("gripper", "voxel", "extra_sheet"),
    [("limbero", 0.004, 3), ("hubrobo", 0.003, 1), ("scar-e", 0.008, 2), ("hubrobo", 0.004, 4)],
)
def test_sparse_counts_equal_a_dense_brute_force(
    gripper: str, voxel: float, extra_sheet: int
) -> None:
    # random multi-layer terrain (several voxels per column, unlike the interpolated lattice)
    mask = build_gripper_mask(load_gripper(gripper), voxel)
    rng = np.random.default_rng(11)
    shape = (mask.size + 30, mask.size + 25, 3 * mask.height)
    count = shape[0] * shape[1] // 2
    ijk = np.column_stack([rng.integers(0, s, count) for s in shape])
    terrain = TerrainVoxels.from_indices(ijk, shape, np.array([0, 0, -0.002]), voxel)
    settings = MatchingSettings(voxel_size_m=voxel, extra_sheet=extra_sheet)
    scores = score_terrain(terrain, mask, settings)
    assert scores.ijk.shape[0] > 100
    n_t, n_m = _dense_reference_counts(terrain, mask.solid, scores.ijk, extra_sheet)
    assert np.array_equal(scores.solid_in_window, n_t)
    assert np.array_equal(scores.solid_in_mask, n_m)


def test_extra_sheet_outside_the_mask_is_refused() -> None:
    mask = build_gripper_mask(load_gripper("hubrobo"), 0.004)
    terrain = _tiny_terrain([(0, 0, 0)], (1, 1, 1))
    with pytest.raises(ValueError, match="extra_sheet 5 must be within 1..4"):
        score_terrain(terrain, mask, MatchingSettings(voxel_size_m=0.004, extra_sheet=5))
    with pytest.raises(ValueError):
        MatchingSettings(extra_sheet=0)
