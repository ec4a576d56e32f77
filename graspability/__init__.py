"""Graspability engine: per-point graspability of a terrain point cloud for a spine gripper.

A port of the LIMBERO paper's Algorithm 1 and its public C++ reference, in compatibility mode
(same candidates and integer scores), built from pure stage functions. Start with
:func:`assess`; :func:`load_point_cloud` and :func:`load_gripper` give its inputs.

The names load on first use (PEP 562): ``limbero score`` reads and checks its input before it
pays for numba, and ``limbero terrain`` never does.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._assess import STAGES, ProgressCallback, ScoredTerrain, assess
    from ._cluster import Clusters, euclidean_clusters
    from ._downsample import DownsampledCloud, voxel_downsample
    from ._errors import TerrainError
    from ._export import save_npz, save_ply, score_colours
    from ._io import PointCloudError, load_point_cloud, read_pcd_viewpoint, write_pcd
    from ._lookup import GraspabilityLookup
    from ._mask import GripperMask, build_gripper_mask, round_half_away
    from ._occlusion_fill import FilledHeightField, fill_occlusions
    from ._plane_frame import PlaneFrame, fit_plane_frame
    from ._score import CandidateScores, score_terrain
    from ._settings import (
        GRIPPER_CONFIG_DIR,
        GripperConfigError,
        GripperGeometry,
        MatchingSettings,
        available_grippers,
        load_gripper,
        load_matching_settings,
    )
    from ._synth import synthetic_scan_origin, synthetic_test_field, wall_rotation
    from ._threshold import GraspableSelection, select_graspable
    from ._voxelize import TerrainVoxels, voxelize
    from ._wall import WallFrame

_HOMES: dict[str, str] = {
    "STAGES": "._assess",
    "ProgressCallback": "._assess",
    "ScoredTerrain": "._assess",
    "assess": "._assess",
    "Clusters": "._cluster",
    "euclidean_clusters": "._cluster",
    "DownsampledCloud": "._downsample",
    "voxel_downsample": "._downsample",
    "TerrainError": "._errors",
    "save_npz": "._export",
    "save_ply": "._export",
    "score_colours": "._export",
    "PointCloudError": "._io",
    "load_point_cloud": "._io",
    "read_pcd_viewpoint": "._io",
    "write_pcd": "._io",
    "GraspabilityLookup": "._lookup",
    "GripperMask": "._mask",
    "build_gripper_mask": "._mask",
    "round_half_away": "._mask",
    "FilledHeightField": "._occlusion_fill",
    "fill_occlusions": "._occlusion_fill",
    "PlaneFrame": "._plane_frame",
    "fit_plane_frame": "._plane_frame",
    "CandidateScores": "._score",
    "score_terrain": "._score",
    "GRIPPER_CONFIG_DIR": "._settings",
    "GripperConfigError": "._settings",
    "GripperGeometry": "._settings",
    "MatchingSettings": "._settings",
    "available_grippers": "._settings",
    "load_gripper": "._settings",
    "load_matching_settings": "._settings",
    "synthetic_scan_origin": "._synth",
    "synthetic_test_field": "._synth",
    "wall_rotation": "._synth",
    "GraspableSelection": "._threshold",
    "select_graspable": "._threshold",
    "TerrainVoxels": "._voxelize",
    "voxelize": "._voxelize",
    "WallFrame": "._wall",
}

__all__ = [
    "GRIPPER_CONFIG_DIR",
    "STAGES",
    "CandidateScores",
    "Clusters",
    "DownsampledCloud",
    "FilledHeightField",
    "GraspabilityLookup",
    "GraspableSelection",
    "GripperConfigError",
    "GripperGeometry",
    "GripperMask",
    "MatchingSettings",
    "PlaneFrame",
    "PointCloudError",
    "ProgressCallback",
    "ScoredTerrain",
    "TerrainError",
    "TerrainVoxels",
    "WallFrame",
    "assess",
    "available_grippers",
    "build_gripper_mask",
    "euclidean_clusters",
    "fill_occlusions",
    "fit_plane_frame",
    "load_gripper",
    "load_matching_settings",
    "load_point_cloud",
    "read_pcd_viewpoint",
    "round_half_away",
    "save_npz",
    "save_ply",
    "score_colours",
    "score_terrain",
    "select_graspable",
    "synthetic_scan_origin",
    "synthetic_test_field",
    "voxel_downsample",
    "voxelize",
    "wall_rotation",
    "write_pcd",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(home, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
