"""Candidate coordinates and the graspable subset (spec B8)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ._plane_frame import PlaneFrame
from ._score import CandidateScores
from ._voxelize import TerrainVoxels

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class GraspableSelection:
    """Candidate positions in both frames and which of them are graspable.

    Attributes
    ----------
    points_plane : (K, 3) float32
        The reference's candidate coordinates (voxel corner shifted by -1e-6 m), plane frame.
    points_input : (K, 3) float32
        The same points in the input frame (``R p + c``); the reference never publishes these.
    graspable : (K,) bool
        ``score >= threshold`` and plane-frame ``z > z_threshold`` (strict), as the reference.
    origin_m, voxel_size_m, frame
        Carried over from the scores.
    """

    points_plane: np.ndarray
    points_input: np.ndarray
    graspable: np.ndarray
    origin_m: np.ndarray
    voxel_size_m: float
    frame: PlaneFrame | None


def select_graspable(
    scores: CandidateScores,
    terrain: TerrainVoxels,
    graspability_threshold_percent: float,
    z_threshold_m: float | None,
) -> GraspableSelection:
    """Coordinates of every candidate and the reference's graspable filter.

    ``z_threshold_m=None`` drops the height condition (candidates below the plane, spec A4).
    """
    points_plane = terrain.index_to_plane(scores.ijk)
    if scores.frame is not None:
        points_input = scores.frame.to_input(points_plane)
    else:
        points_input = points_plane.copy()
    graspable = scores.score >= graspability_threshold_percent
    if z_threshold_m is not None:
        graspable &= points_plane[:, 2] > np.float32(z_threshold_m)
    logger.debug("%d of %d candidates graspable", int(graspable.sum()), graspable.size)
    return GraspableSelection(
        points_plane=points_plane,
        points_input=points_input,
        graspable=graspable,
        origin_m=scores.origin_m,
        voxel_size_m=scores.voxel_size_m,
        frame=scores.frame,
    )
