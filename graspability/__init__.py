"""Graspability engine: per-point graspability of a terrain point cloud for a spine gripper.

A port of the LIMBERO paper's Algorithm 1 and its public C++ reference, in compatibility mode
(same candidates and integer scores), built from pure stage functions. Start with
:func:`assess`; :func:`load_point_cloud` and :func:`load_gripper` give its inputs.
"""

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
