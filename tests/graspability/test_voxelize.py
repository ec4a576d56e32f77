"""Voxelization into the sparse terrain (spec B5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspability import TerrainError, TerrainVoxels, voxelize


def test_reference_terrain_voxels_from_its_interpolated_cloud(shared_data: Path) -> None:
    folder = shared_data / "reference" / "testfield_L2"
    clouds = np.load(folder / "clouds.npz")
    saved = np.load(folder / "terrain_solid_voxels.npz")
    terrain = voxelize(clouds["interpolated_plane_frame"], 0.002)
    assert terrain.shape == tuple(saved["shape"])
    assert np.array_equal(terrain.origin_m, saved["offset_min_xyz_plane_frame"])
    expected = TerrainVoxels.from_indices(saved["ijk"], saved["shape"], terrain.origin_m, 0.002)
    assert np.array_equal(terrain.ijk, expected.ijk)


def test_indices_shape_and_coordinates() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.0101, 0.004, 0.002], [0.0059, 0.0, 0.001]], np.float32)
    terrain = voxelize(pts, 0.002)
    assert terrain.shape == (6, 3, 2)
    assert terrain.ijk.tolist() == [[0, 0, 0], [2, 0, 0], [5, 2, 1]]
    # coordinates: (index - v/4) * v + origin, the reference's corner minus 1e-6 m
    np.testing.assert_allclose(
        terrain.index_to_plane(np.array([[5, 2, 1]])), [[0.01 - 1e-6, 0.004 - 1e-6, 0.002 - 1e-6]],
        atol=1e-9,
    )


def test_points_sharing_a_voxel_become_one() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.0001, 0.0001, 0.0], [0.0111, 0.0111, 0.0111]], np.float32)
    assert voxelize(pts, 0.002).ijk.shape[0] == 2


def test_point_past_the_array_end_is_dropped(caplog: pytest.LogCaptureFixture) -> None:
    # float32(0.01) / 0.002 = 4.99999994 -> shape 5, but + v/4 lifts the index to 5: the
    # reference writes past its array there; we drop the point and warn.
    pts = np.array([[0.0, 0.0, 0.0], [0.01, 0.005, 0.005]], np.float32)
    terrain = voxelize(pts, 0.002)
    assert terrain.shape == (5, 3, 3)
    assert terrain.ijk.tolist() == [[0, 0, 0]]
    assert "past the terrain array" in caplog.text


def test_from_indices_validates_and_sorts() -> None:
    ijk = np.array([[1, 0, 0], [0, 1, 1], [1, 0, 0]])
    t = TerrainVoxels.from_indices(ijk, (2, 2, 2), np.zeros(3), 0.01)
    assert t.ijk.tolist() == [[0, 1, 1], [1, 0, 0]]
    with pytest.raises(ValueError, match="outside shape"):
        TerrainVoxels.from_indices(np.array([[2, 0, 0]]), (2, 2, 2), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        TerrainVoxels.from_indices(np.zeros((3, 2)), (2, 2, 2), np.zeros(3), 0.01)


def test_empty_cloud_is_an_error() -> None:
    with pytest.raises(TerrainError, match="nothing to voxelize"):
        voxelize(np.empty((0, 3), np.float32), 0.002)
