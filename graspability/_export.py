"""Write a scored terrain to ``.npz`` (all arrays) or a score-coloured ``.ply`` (any viewer)."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from ._assess import ScoredTerrain

logger = logging.getLogger(__name__)

# The reference's rainbow bands (spec B8): lower bound of the band (percent) -> RGB.
SCORE_BANDS: tuple[tuple[float, tuple[int, int, int]], ...] = (
    (90.0, (255, 0, 0)),
    (80.0, (255, 128, 0)),
    (70.0, (255, 255, 0)),
    (60.0, (0, 255, 0)),
    (50.0, (0, 255, 255)),
    (-np.inf, (0, 0, 255)),
)


def score_colours(score: np.ndarray) -> np.ndarray:
    """(K,) percent -> (K, 3) uint8 RGB by the reference's bands (>= 90 red ... <= 49 blue)."""
    s = np.asarray(score, dtype=np.float64)
    out = np.zeros((s.size, 3), dtype=np.uint8)
    assigned = np.zeros(s.size, dtype=bool)
    for lower, rgb in SCORE_BANDS:
        band = ~assigned & (s >= lower)
        out[band] = rgb
        assigned |= band
    return out


def save_npz(scored: ScoredTerrain, path: str | os.PathLike[str]) -> Path:
    """Save every array of ``scored`` (spec keys: points_input ... voxel_size) to ``path``."""
    target = Path(path)
    np.savez_compressed(
        target,
        points_input=scored.points_input,
        points_plane=scored.points_plane,
        ijk=scored.ijk,
        score=scored.score,
        score_float=scored.score_float,
        graspable=scored.graspable,
        clusters_input=scored.clusters_input,
        clusters_plane=scored.clusters_plane,
        rotation=scored.rotation,
        centroid=scored.centroid,
        voxel_size=np.float64(scored.voxel_size),
        window_above_top=scored.window_above_top,
    )
    logger.info("wrote %s (%d candidates)", target, scored.score.size)
    return target


def save_ply(scored: ScoredTerrain, path: str | os.PathLike[str]) -> Path:
    """Save the candidates as a binary PLY in the input frame, coloured by score.

    Vertex properties: x, y, z (float32), red, green, blue (uchar), score (int32).
    """
    target = Path(path)
    count = scored.score.size
    record = np.empty(
        count,
        dtype=[
            ("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
            ("red", "u1"), ("green", "u1"), ("blue", "u1"),
            ("score", "<i4"),
        ],
    )
    pts = np.asarray(scored.points_input, dtype=np.float32)
    record["x"], record["y"], record["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    rgb = score_colours(scored.score)
    record["red"], record["green"], record["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    record["score"] = scored.score
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment limbero graspability, gripper {scored.gripper or 'unknown'}, "
        f"voxel {scored.voxel_size} m, input frame\n"
        f"element vertex {count}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        "property int score\nend_header\n"
    )
    with target.open("wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(record.tobytes())
    logger.info("wrote %s (%d points)", target, count)
    return target
