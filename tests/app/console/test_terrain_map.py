"""The console's terrain view: score read-back, the server's map document, normals, clusters."""

from __future__ import annotations

import numpy as np
import pytest

from app.console._terrain_map import TerrainMap, surface_normal_at


def _map() -> TerrainMap:
    pts = np.array([[0, 0, 0], [0.01, 0, 0], [0.5, 0.5, 0]], dtype=np.float32)
    return TerrainMap(
        scan_points=pts, points=pts, score_percent=np.array([95.0, 40.0, 70.0]),
        graspable=np.array([True, False, False]), clusters=np.zeros((0, 3), np.float32),
        voxel_size_m=0.002,
    )


def test_score_at_reads_the_nearest_candidate_within_two_voxels() -> None:
    terrain = _map()
    assert terrain.score_at((0.001, 0.0, 0.0))[:2] == (95.0, True)
    assert terrain.score_at((0.0095, 0.0, 0.0))[:2] == (40.0, False)
    score, graspable, dist = terrain.score_at((0.25, 0.25, 0.0))
    assert (score, graspable) == (0.0, False) and dist > 0.3


def test_terrain_map_rejects_mismatched_arrays() -> None:
    pts = np.zeros((3, 3), np.float32)
    with pytest.raises(ValueError, match="shape"):
        TerrainMap(scan_points=pts, points=pts, score_percent=np.zeros(2),
                   graspable=np.zeros(3, bool), clusters=np.zeros((0, 3), np.float32),
                   voxel_size_m=0.002)
    with pytest.raises(ValueError, match="voxel_size_m"):
        TerrainMap(scan_points=pts, points=pts, score_percent=np.zeros(3),
                   graspable=np.zeros(3, bool), clusters=np.zeros((0, 3), np.float32),
                   voxel_size_m=0.0)


def test_from_json_takes_the_servers_clusters_and_voxel() -> None:
    a = [[0.0, 0.0, 0.0], [0.002, 0.0, 0.0], [0.004, 0.0, 0.0]]
    b = [[0.3, 0.3, 0.0], [0.302, 0.3, 0.0]]
    clusters = [[0.002, 0, 0], [0.301, 0.3, 0]]
    doc = {"name": "wall", "points": 6, "stride": 1, "voxel_size_m": 0.004,
           "points_m": a + b + [[0.1, 0.1, 0.0]], "score": [95, 96, 97, 91, 92, 10],
           "graspable": [True] * 5 + [False], "clusters_m": clusters, "seconds": {}}
    terrain = TerrainMap.from_json(doc)
    assert terrain.label == "wall" and len(terrain.points) == 6
    np.testing.assert_allclose(terrain.clusters, clusters, atol=1e-6)
    assert terrain.voxel_size_m == 0.004
    no_clusters = TerrainMap.from_json({**doc, "clusters_m": []})
    assert no_clusters.clusters.shape == (0, 3)  # the scorer found none: none are made up
    for missing in ("clusters_m", "voxel_size_m", "points_m"):
        with pytest.raises(ValueError, match="not a scored terrain"):
            TerrainMap.from_json({k: v for k, v in doc.items() if k != missing})


def test_surface_normal_points_out_of_a_tilted_plane() -> None:
    rng = np.random.default_rng(0)
    uv = rng.uniform(-0.05, 0.05, size=(500, 2))
    a = np.deg2rad(60)
    up, x = np.array([0, np.cos(a), np.sin(a)]), np.array([1.0, 0, 0])
    pts = uv[:, :1] * x + uv[:, 1:] * up
    wall_normal = np.array([0, -np.sin(a), np.cos(a)])
    n = surface_normal_at(pts, (0, 0, 0), radius_m=0.03, toward=wall_normal)
    np.testing.assert_allclose(n, wall_normal, atol=1e-6)
    n_flipped = surface_normal_at(pts, (0, 0, 0), radius_m=0.03, toward=-wall_normal)
    np.testing.assert_allclose(n_flipped, -wall_normal, atol=1e-6)
    far = surface_normal_at(pts, (5, 5, 5), radius_m=0.03, toward=(0, 0, 2))
    np.testing.assert_allclose(far, (0, 0, 1))
