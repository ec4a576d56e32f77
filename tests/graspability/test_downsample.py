"""Voxel-grid downsampling with PCL's semantics (spec B2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspability import load_point_cloud, voxel_downsample


def test_one_mean_per_leaf_in_linear_leaf_order() -> None:
    pts = np.array(
        [
            [0.0031, 0.0001, 0.0],  # leaf (1, 0, 0)
            [0.0009, 0.0001, 0.0],  # leaf (0, 0, 0)
            [0.0011, 0.0019, 0.0],  # leaf (0, 0, 0)
            [0.0001, 0.0041, 0.0],  # leaf (0, 2, 0)
            [0.0001, 0.0001, 0.0021],  # leaf (0, 0, 1)
        ],
        dtype=np.float32,
    )
    out = voxel_downsample(pts, 0.002)
    assert out.input_count == 5
    expected = np.array(
        [
            [0.001, 0.001, 0.0],
            [0.0031, 0.0001, 0.0],
            [0.0001, 0.0041, 0.0],
            [0.0001, 0.0001, 0.0021],
        ],
        dtype=np.float32,
    )
    np.testing.assert_allclose(out.points, expected, atol=1e-9)
    assert out.points.dtype == np.float32


def test_leaves_sit_at_multiples_of_the_leaf_not_the_minimum() -> None:
    # 0.0039 and 0.0041 straddle the leaf boundary 0.004 even though the cloud starts at 0.0039
    pts = np.array([[0.0039, 0, 0], [0.0041, 0, 0]], dtype=np.float32)
    assert voxel_downsample(pts, 0.002).points.shape[0] == 2


def test_non_finite_points_are_ignored() -> None:
    pts = np.array([[0, 0, 0], [np.nan, 0, 0], [0, np.inf, 0]], dtype=np.float32)
    out = voxel_downsample(pts, 0.01)
    assert out.points.shape == (1, 3) and out.input_count == 1


def test_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="voxel_size_m"):
        voxel_downsample(np.zeros((3, 3)), 0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        voxel_downsample(np.zeros((3, 2)), 0.002)


@pytest.mark.parametrize(("voxel", "count"), [(0.002, 105_003), (0.003, 97_672), (0.004, 87_009)])
def test_testfield_counts_match_the_reference(
    testfield_pcd: Path, voxel: float, count: int
) -> None:
    # PCL inverts the leaf in float32 (1 / 0.002f = 499.99997); with 500 one leaf is lost.
    points = load_point_cloud(testfield_pcd)
    assert voxel_downsample(points, voxel).points.shape[0] == count


def test_testfield_points_match_the_reference_cloud(
    testfield_pcd: Path, shared_data: Path
) -> None:
    clouds = np.load(shared_data / "reference" / "testfield_L2" / "clouds.npz")
    reference = clouds["downsampled_input_frame"]
    ours = voxel_downsample(load_point_cloud(testfield_pcd), 0.002).points
    assert ours.shape == reference.shape
    # same leaves in the same order; means differ only by float32 summation order (spec B10)
    np.testing.assert_allclose(ours, reference, rtol=0, atol=2.5e-7)
