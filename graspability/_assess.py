"""One call from a raw cloud to scored terrain: the reference's pipeline, stage by stage."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ._cluster import euclidean_clusters
from ._downsample import voxel_downsample
from ._errors import TerrainError
from ._input_checks import check_coordinates, check_extent, density_warning
from ._mask import GripperMask, build_gripper_mask
from ._occlusion_fill import fill_occlusions
from ._plane_frame import PlaneFrame, fit_plane_frame
from ._score import score_terrain
from ._settings import GripperGeometry, MatchingSettings
from ._threshold import select_graspable
from ._voxelize import voxelize

logger = logging.getLogger(__name__)

ProgressCallback = Callable[[str, int, int], None]
"""Called as ``progress(stage, index, total)`` before each stage starts."""

STAGES: tuple[str, ...] = (
    "downsample",
    "plane_frame",
    "fill",
    "voxelize",
    "mask",
    "score",
    "threshold",
    "cluster",
)


@dataclass(frozen=True)
class ScoredTerrain:
    """Every candidate voxel with its score, in both frames (spec A1 outputs).

    Attributes
    ----------
    points_input : (K, 3) float32
        Candidate points in the input (file) frame, metres.
    points_plane : (K, 3) float32
        The same in the regression-plane frame (the reference's published coordinates).
    ijk : (K, 3) int32
        Terrain voxel indices.
    score : (K,) int32
        The reference's integer graspability, percent.
    score_float : (K,) float64
        The score before truncation (after the TSV penalty).
    graspable : (K,) bool
        Score at or above the threshold and above the z-threshold.
    clusters_input, clusters_plane : (C, 3) float32
        Cluster centroids of the graspable points, largest cluster first.
    rotation : (3, 3) float32
        Plane-frame axes in the input frame (columns x, -y, n): ``p_in = R p_plane + c``.
    centroid : (3,) float32
        Plane-frame origin in the input frame, metres.
    voxel_size : float
        Voxel edge, metres.
    seconds : dict[str, float]
        Wall time per stage, and ``total`` from the loaded cloud to the result.
    counts : dict[str, int]
        Points after each stage and the terrain size (for summaries).
    window_above_top : (K,) bool
        Windows that reached above the terrain array (the reference's out-of-bounds read).
    start_k : int
        Lowest candidate layer.
    terrain_shape : tuple[int, int, int]
        The reference's dense terrain array shape (never allocated here).
    """

    points_input: np.ndarray
    points_plane: np.ndarray
    ijk: np.ndarray
    score: np.ndarray
    score_float: np.ndarray
    graspable: np.ndarray
    clusters_input: np.ndarray
    clusters_plane: np.ndarray
    rotation: np.ndarray
    centroid: np.ndarray
    voxel_size: float
    seconds: dict[str, float]
    counts: dict[str, int]
    window_above_top: np.ndarray
    start_k: int
    terrain_shape: tuple[int, int, int]
    gripper: str = field(default="")
    warnings: tuple[str, ...] = field(default=())
    """Valid input that likely gives a poor map (voxels much finer than the scan), in words."""

    @property
    def frame(self) -> PlaneFrame:
        """The regression-plane frame used."""
        return PlaneFrame(centroid=self.centroid, rotation=self.rotation)


class _StageClock:
    def __init__(self, progress: ProgressCallback | None) -> None:
        self.seconds: dict[str, float] = {}
        self._progress = progress
        self._start = time.perf_counter()
        self._last = self._start
        self._index = 0

    def begin(self, stage: str) -> None:
        if self._progress is not None:
            self._progress(stage, self._index, len(STAGES))
        self._index += 1
        self._last = time.perf_counter()

    def end(self, stage: str) -> None:
        self.seconds[stage] = time.perf_counter() - self._last

    def total(self) -> None:
        self.seconds["total"] = time.perf_counter() - self._start


def assess(
    points: np.ndarray,
    gripper: GripperGeometry,
    settings: MatchingSettings,
    *,
    frame: PlaneFrame | None = None,
    viewpoint: np.ndarray | None = None,
    progress: ProgressCallback | None = None,
    mask: GripperMask | None = None,
) -> ScoredTerrain:
    """Score a terrain cloud for one gripper (the reference's pipeline, compatibility mode).

    Parameters
    ----------
    points : (N, 3) float
        Raw cloud in its file frame, metres. Non-finite points are ignored.
    gripper : GripperGeometry
        Gripper dimensions.
    settings : MatchingSettings
        Voxel size and thresholds.
    frame : PlaneFrame, optional
        Use this regression-plane frame instead of fitting one (e.g. the wall frame from the
        IMU, or the reference's frame for a parity check).
    viewpoint : (3,) float, optional
        The scanner's position in the cloud's frame [m] (a PCD's VIEWPOINT, or
        ``synthetic_scan_origin()`` for the synthetic field): the fitted plane's normal points
        toward it. ``None`` means the cloud's origin, as the reference assumes.
    progress : callable, optional
        ``progress(stage, index, total)`` before each stage.
    mask : GripperMask, optional
        A prebuilt mask for this gripper and voxel size (built here otherwise).

    Raises
    ------
    TerrainError
        When the cloud cannot be scored (not float coordinates, a bulk spanning more than
        100 m (other units), stray points far outside the scan, degenerate plane, nothing
        inside the fill, ...). The message says why and what to do.
    """
    cloud = np.asarray(points)
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {cloud.shape}")
    check_coordinates(cloud)
    check_extent(cloud[np.isfinite(cloud).all(axis=1)])
    voxel = settings.voxel_size_m
    clock = _StageClock(progress)

    clock.begin("downsample")
    down = voxel_downsample(cloud, voxel)
    clock.end("downsample")
    if down.points.shape[0] == 0:
        raise TerrainError("no finite points")

    clock.begin("plane_frame")
    plane = frame if frame is not None else fit_plane_frame(down.points, viewpoint=viewpoint)
    transformed = plane.to_plane(down.points)
    transformed = transformed[np.all(np.isfinite(transformed), axis=1)]
    clock.end("plane_frame")

    clock.begin("fill")
    filled = fill_occlusions(
        transformed, plane, max_spacing_m=voxel if settings.dense_fill else None
    )
    clock.end("fill")
    if filled.points.shape[0] == 0:
        raise TerrainError(
            "the occlusion fill produced no points (every grid node interpolates to exactly "
            "0, which the reference drops: a perfectly flat scan)"
        )

    hints = [hint for hint in (density_warning(filled.grid_spacing_m, voxel),) if hint]
    for hint in hints:
        logger.info("%s", hint)

    clock.begin("voxelize")
    terrain = voxelize(filled.points, voxel, plane)
    clock.end("voxelize")

    clock.begin("mask")
    if mask is None:
        mask = build_gripper_mask(gripper, voxel)
    clock.end("mask")

    clock.begin("score")
    scores = score_terrain(terrain, mask, settings)
    clock.end("score")

    clock.begin("threshold")
    selection = select_graspable(
        scores,
        terrain,
        settings.graspability_threshold_percent,
        None if settings.candidates_below_plane else settings.z_threshold_m,
    )
    clock.end("threshold")

    clock.begin("cluster")
    clusters = euclidean_clusters(
        selection.points_plane[selection.graspable],
        gripper.cluster_tolerance_m,
        settings.cluster_min_points,
        settings.cluster_max_points,
        plane,
    )
    clusters_input = plane.to_input(clusters.centroids_plane)
    clock.end("cluster")
    clock.total()

    counts = {
        "input_points": int(cloud.shape[0]),
        "downsampled_points": int(down.points.shape[0]),
        "filled_points": int(filled.points.shape[0]),
        "solid_voxels": int(terrain.ijk.shape[0]),
        "candidates": int(scores.ijk.shape[0]),
        "graspable": int(selection.graspable.sum()),
        "clusters": int(clusters.centroids_plane.shape[0]),
    }
    logger.info("assessed %s", counts)
    return ScoredTerrain(
        points_input=selection.points_input,
        points_plane=selection.points_plane,
        ijk=scores.ijk,
        score=scores.score,
        score_float=scores.score_float,
        graspable=selection.graspable,
        clusters_input=clusters_input,
        clusters_plane=clusters.centroids_plane,
        rotation=np.array(plane.rotation),
        centroid=np.array(plane.centroid),
        voxel_size=float(voxel),
        seconds=clock.seconds,
        counts=counts,
        window_above_top=scores.window_above_top,
        start_k=scores.start_k,
        terrain_shape=terrain.shape,
        gripper=gripper.name,
        warnings=tuple(hints),
    )
