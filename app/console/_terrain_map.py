"""The console's view of a scored terrain: what it draws and what a click reads back."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TerrainMap:
    """A scored terrain in one frame (W for the robot and the synthetic field), metres.

    ``scan_points`` (N, 3) is the raw cloud (drawn grey, the surface a click lands on);
    ``points`` (K, 3), ``score_percent`` (K,) and ``graspable`` (K,) are the scored candidates;
    ``clusters`` (C, 3) the graspable cluster centroids; ``voxel_size_m`` the scoring voxel.
    """

    scan_points: npt.NDArray[np.float32]
    points: npt.NDArray[np.float32]
    score_percent: npt.NDArray[np.float64]
    graspable: npt.NDArray[np.bool_]
    clusters: npt.NDArray[np.float32]
    voxel_size_m: float
    label: str = ""

    def __post_init__(self) -> None:
        k = len(self.points)
        if self.points.shape != (k, 3) or self.scan_points.ndim != 2:
            raise ValueError("points and scan_points must have shape (N, 3)")
        if self.score_percent.shape != (k,) or self.graspable.shape != (k,):
            raise ValueError(f"score and graspable must have shape ({k},)")
        if self.clusters.ndim != 2 or self.clusters.shape[1] != 3:
            raise ValueError("clusters must have shape (C, 3)")
        if not self.voxel_size_m > 0.0:
            raise ValueError(f"voxel_size_m must be positive, got {self.voxel_size_m}")

    @classmethod
    def from_scored(cls, scan_points: npt.ArrayLike, scored: Any, label: str = "") -> TerrainMap:
        """From a ``graspability.ScoredTerrain`` (``points_input``, ``score``, ``graspable``,
        ``clusters_input``, ``voxel_size``) and the cloud it was scored from."""
        return cls(
            scan_points=np.asarray(scan_points, dtype=np.float32).reshape(-1, 3),
            points=np.asarray(scored.points_input, dtype=np.float32).reshape(-1, 3),
            score_percent=np.asarray(scored.score, dtype=np.float64).reshape(-1),
            graspable=np.asarray(scored.graspable, dtype=bool).reshape(-1),
            clusters=np.asarray(scored.clusters_input, dtype=np.float32).reshape(-1, 3),
            voxel_size_m=float(scored.voxel_size),
            label=label,
        )

    @classmethod
    def from_json(cls, data: dict[str, Any], label: str = "") -> TerrainMap:
        """From the server's ``GET /api/terrain/map`` document (``points_m``, ``score``,
        ``graspable``, ``clusters_m`` and ``voxel_size_m``: the scorer's own clusters and voxel,
        never recomputed here)."""
        try:
            points = np.asarray(data["points_m"], dtype=np.float32).reshape(-1, 3)
            return cls(
                scan_points=points,
                points=points,
                score_percent=np.asarray(data["score"], dtype=np.float64).reshape(-1),
                graspable=np.asarray(data["graspable"], dtype=bool).reshape(-1),
                clusters=np.asarray(data["clusters_m"], dtype=np.float32).reshape(-1, 3),
                voxel_size_m=float(data["voxel_size_m"]),
                label=label or str(data.get("name", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"terrain document is not a scored terrain: {exc}") from exc

    def score_at(self, point: npt.ArrayLike) -> tuple[float, bool, float]:
        """(score %, graspable, distance m) of the scored candidate nearest ``point`` (3,).

        Points farther than two voxels from any candidate score 0: the scorer found nothing
        to grasp there. An empty map scores 0 everywhere.
        """
        if len(self.points) == 0:
            return 0.0, False, float("inf")
        diff = self.points.astype(np.float64) - np.asarray(point, dtype=np.float64).reshape(3)
        d2 = np.einsum("ij,ij->i", diff, diff)
        i = int(np.argmin(d2))
        dist = float(np.sqrt(d2[i]))
        if dist > 2.0 * self.voxel_size_m:
            return 0.0, False, dist
        return float(self.score_percent[i]), bool(self.graspable[i]), dist


def surface_normal_at(
    points: npt.NDArray[np.floating], center: npt.ArrayLike, *, radius_m: float,
    toward: npt.ArrayLike,
) -> npt.NDArray[np.float64]:
    """Unit outward normal (3,) of the scan around ``center`` by local PCA, pointing to
    ``toward`` (e.g. the camera or the wall's outward normal). Falls back to ``toward``
    normalised when fewer than three neighbours lie within ``radius_m``."""
    pts = np.asarray(points, dtype=np.float64)
    c = np.asarray(center, dtype=np.float64).reshape(3)
    ref = np.asarray(toward, dtype=np.float64).reshape(3)
    ref = ref / np.linalg.norm(ref)
    near = pts[np.einsum("ij,ij->i", pts - c, pts - c) <= radius_m * radius_m]
    if len(near) < 3:
        return ref
    centred = near - near.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    normal = vt[-1]
    if normal @ ref < 0.0:
        normal = -normal
    return normal / np.linalg.norm(normal)
