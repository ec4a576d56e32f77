"""Voxel matching: the reference's integer graspability of every candidate voxel (spec B7).

Compatibility mode: candidates, windows and the float32/double arithmetic of the score are the
reference's, with its two bugs left out on purpose: window cells above the terrain array count
as 0 (the reference reads stray heap bytes there) and the candidate-#2 z-flip is not applied.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ._mask import GripperMask
from ._plane_frame import PlaneFrame
from ._settings import MatchingSettings
from ._voxelize import TerrainVoxels
from ._window_counts import window_counts

logger = logging.getLogger(__name__)

_F = np.float32

# Above this ratio the TSV penalty applies to sparse windows (the reference's literal 60).
_PENALTY_FROM_PERCENT = 60.0


@dataclass(frozen=True)
class CandidateScores:
    """Scores of the candidate voxels, in the reference's scan order.

    Attributes
    ----------
    ijk : (K, 3) int32
        Candidate voxel indices (unpadded terrain indices).
    solid_in_window : (K,) int32
        n_T, solid terrain voxels inside the window.
    solid_in_mask : (K,) int32
        n_M, solid voxels on solid mask cells.
    graspability_percent : (K,) float32
        ``float32(n_M / n_T) * 100`` before the TSV penalty.
    score_float : (K,) float64
        After the TSV penalty; its truncation is ``score``.
    score : (K,) int32
        The published integer percent (truncated toward zero, may be negative).
    window_above_top : (K,) bool
        Windows reaching above the terrain array (the reference's out-of-bounds read).
    start_k : int
        Lowest candidate z index (regression plane + z-threshold).
    origin_m, voxel_size_m, frame
        Carried over from the terrain.
    """

    ijk: np.ndarray
    solid_in_window: np.ndarray
    solid_in_mask: np.ndarray
    graspability_percent: np.ndarray
    score_float: np.ndarray
    score: np.ndarray
    window_above_top: np.ndarray
    start_k: int
    origin_m: np.ndarray
    voxel_size_m: float
    frame: PlaneFrame | None


def lowest_candidate_layer(origin_z_m: float, voxel_size_m: float, z_threshold_m: float) -> int:
    """start_k = trunc(|origin_z| / v + z_threshold / v), in double (spec B7 "lower cut")."""
    return int(np.trunc(abs(float(origin_z_m)) / voxel_size_m + z_threshold_m / voxel_size_m))


def select_candidates(terrain: TerrainVoxels, mask: GripperMask, start_k: int) -> np.ndarray:
    """Solid voxels inside the x/y clip (half_index + 1 planes each side) with k >= start_k.

    Returns (K, 3) int32 in scan order (x, then y, then z), like the reference's loop.
    """
    margin = mask.half_index + 1
    nx, ny, _ = terrain.shape
    ijk = terrain.ijk
    keep = (
        (ijk[:, 0] >= margin)
        & (ijk[:, 0] < nx - margin)
        & (ijk[:, 1] >= margin)
        & (ijk[:, 1] < ny - margin)
        & (ijk[:, 2] >= start_k)
    )
    return np.ascontiguousarray(ijk[keep])


def penalised_score(
    solid_in_window: np.ndarray, solid_in_mask: np.ndarray, solid_voxel_threshold: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference's score arithmetic.

    ``g = float32(float32(n_M) / float32(n_T)) * 100`` (product in double, stored float32);
    if ``n_T <= TSV`` and ``g >= 60`` then ``g - (TSV - n_T) / TSV * 100`` in double; the
    integer score truncates toward zero.

    Returns
    -------
    graspability_percent (float32), score_float (float64), score (int32)
    """
    n_t = np.asarray(solid_in_window)
    n_m = np.asarray(solid_in_mask)
    if np.any(n_t < 1):
        raise ValueError("every window must hold at least its own candidate voxel (n_T >= 1)")
    ratio = n_m.astype(_F) / n_t.astype(_F)
    percent = (ratio.astype(np.float64) * 100.0).astype(_F)
    tsv = int(solid_voxel_threshold)
    g = percent.astype(np.float64)
    penalty = (tsv - n_t.astype(np.float64)) / tsv * 100.0
    sparse = (n_t <= tsv) & (g >= _PENALTY_FROM_PERCENT)
    score_float = np.where(sparse, g - penalty, g)
    score = np.trunc(score_float).astype(np.int32)
    return percent, score_float, score


def score_terrain(
    terrain: TerrainVoxels, mask: GripperMask, settings: MatchingSettings
) -> CandidateScores:
    """Score every candidate voxel of ``terrain`` against ``mask`` (spec B7).

    Raises
    ------
    ValueError
        If the mask was built for another voxel size than the terrain, or ``extra_sheet``
        puts the candidate outside its own window.
    """
    if not np.isclose(mask.voxel_size_m, terrain.voxel_size_m, rtol=1e-9, atol=0.0):
        raise ValueError(
            f"mask voxel {mask.voxel_size_m} m differs from terrain voxel {terrain.voxel_size_m} m"
        )
    if not 1 <= settings.extra_sheet <= mask.height:
        raise ValueError(
            f"extra_sheet {settings.extra_sheet} must be within 1..{mask.height} (the mask height) "
            "so that each window contains its own candidate voxel"
        )
    if settings.candidates_below_plane:
        start_k = 0
    else:
        start_k = lowest_candidate_layer(
            float(terrain.origin_m[2]), terrain.voxel_size_m, settings.z_threshold_m
        )
    candidates = select_candidates(terrain, mask, start_k)
    layers_below = mask.height - settings.extra_sheet
    n_t, n_m = window_counts(
        terrain.ijk,
        terrain.shape[0],
        candidates,
        mask_solid=mask.solid,
        half_index=mask.half_index,
        layers_below=layers_below,
    )
    if candidates.shape[0]:
        percent, score_float, score = penalised_score(n_t, n_m, settings.solid_voxel_threshold)
    else:
        percent = np.empty(0, _F)
        score_float = np.empty(0, np.float64)
        score = np.empty(0, np.int32)
    window_top = candidates[:, 2].astype(np.int64) - layers_below + mask.height - 1
    above_top = window_top >= terrain.shape[2]
    logger.debug(
        "%d candidates from k >= %d, %d windows above the array top",
        candidates.shape[0], start_k, int(above_top.sum()),
    )
    return CandidateScores(
        ijk=candidates.astype(np.int32),
        solid_in_window=n_t,
        solid_in_mask=n_m,
        graspability_percent=percent,
        score_float=score_float,
        score=score,
        window_above_top=above_top,
        start_k=start_k,
        origin_m=terrain.origin_m,
        voxel_size_m=terrain.voxel_size_m,
        frame=terrain.frame,
    )
