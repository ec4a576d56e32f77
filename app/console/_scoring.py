"""The console's one door into ``graspability``: score a cloud with operator-chosen knobs."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

import graspability

from ._terrain_map import TerrainMap

logger = logging.getLogger(__name__)

GRIPPER_PRESETS: tuple[str, ...] = ("limbero", "scar-e", "hubrobo")


@dataclass(frozen=True)
class ScoringKnobs:
    """What the operator adjusts live: gripper preset, voxel size [m], z-threshold [m]
    (candidates below it are dropped), graspability threshold [%]."""

    gripper: str = "limbero"
    voxel_size_m: float = 0.002
    z_threshold_m: float = 0.0
    graspability_threshold_percent: float = 90.0

    def __post_init__(self) -> None:
        if not 0.0005 <= self.voxel_size_m <= 0.05:
            raise ValueError(f"voxel size must be 0.5..50 mm, got {self.voxel_size_m * 1000:g} mm")
        if not 0.0 <= self.graspability_threshold_percent <= 100.0:
            raise ValueError("graspability threshold must be 0..100 %")
        if not 0.0 <= self.z_threshold_m <= 0.1:
            raise ValueError("z-threshold must be 0..100 mm")


def _settings_for(knobs: ScoringKnobs) -> graspability.MatchingSettings:
    """The gripper preset's matching settings with the operator's knobs applied."""
    try:
        base = graspability.load_matching_settings(knobs.gripper)
    except (ValueError, OSError):
        base = graspability.MatchingSettings()
    return graspability.MatchingSettings.model_validate({
        **base.model_dump(),
        "voxel_size_m": knobs.voxel_size_m,
        "z_threshold_m": knobs.z_threshold_m,
        "graspability_threshold_percent": knobs.graspability_threshold_percent,
    })


def score_cloud(
    scan_points: npt.NDArray[np.floating],
    knobs: ScoringKnobs,
    *,
    label: str = "",
    viewpoint_m: npt.ArrayLike | None = None,
) -> tuple[TerrainMap, Any]:
    """Score ``scan_points`` (N, 3) m; returns the map to draw and the ``ScoredTerrain``
    (kept for export). ``viewpoint_m`` (3,) is the scanner's position in the cloud's frame,
    so the plane normal faces it (rock tops score as convex). Raises ``ValueError`` with the
    scorer's reason on a bad cloud."""
    gripper = graspability.load_gripper(knobs.gripper)
    settings = _settings_for(knobs)
    viewpoint = None if viewpoint_m is None else np.asarray(viewpoint_m, dtype=np.float64)
    scored = graspability.assess(np.asarray(scan_points, dtype=np.float32), gripper, settings,
                                 viewpoint=viewpoint)
    return TerrainMap.from_scored(scan_points, scored, label=label), scored
