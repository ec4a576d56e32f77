"""Regression-plane frame (spec B3)."""

from __future__ import annotations

import numpy as np
import pytest

from graspability import PlaneFrame, TerrainError, fit_plane_frame

from .conftest import ParityRun


def _tilted_plane(count: int = 2000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(-0.5, 0.5, (2, count))
    normal = np.array([0.0, -np.sin(1.0), np.cos(1.0)])
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(normal, e1)
    offset = np.array([0.2, 0.3, 1.0])
    noise = 1e-4 * rng.standard_normal((count, 1)) * normal
    pts = offset + u[:, None] * e1 + v[:, None] * e2 + noise
    return pts.astype(np.float32), normal


def test_frame_of_a_tilted_plane() -> None:
    pts, normal = _tilted_plane()
    frame = fit_plane_frame(pts)
    n = frame.normal.astype(np.float64)
    assert abs(abs(n @ normal) - 1) < 1e-6
    assert float(frame.centroid @ frame.normal) <= 0  # normal points back toward the origin
    r = frame.rotation.astype(np.float64)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-6)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-6)
    # x is the projection of the centroid onto the plane
    c = frame.centroid.astype(np.float64)
    proj = c - (c @ n) * n
    np.testing.assert_allclose(r[:, 0], proj / np.linalg.norm(proj), atol=1e-6)
    plane = frame.to_plane(pts)
    assert np.abs(plane[:, 2]).max() < 1e-3
    np.testing.assert_allclose(frame.to_input(plane), pts, atol=2e-6)


def test_viewpoint_orients_the_normal_toward_the_sensor() -> None:
    # A wall through the origin scanned from in front of it: the reference's rule (normal toward
    # the origin) is undefined there; with the scanner's position the normal faces the scanner.
    pts, normal = _tilted_plane()
    pts = (pts - np.array([0.2, 0.3, 1.0], dtype=np.float32)).astype(np.float32)
    scanner = (1.3 * normal).astype(np.float32)
    for side in (1.0, -1.0):
        frame = fit_plane_frame(pts, viewpoint=side * scanner)
        assert float(frame.normal @ (side * normal)) > 1 - 1e-6
        assert float((frame.centroid - side * scanner) @ frame.normal) < 0


def test_viewpoint_at_the_origin_is_the_reference_frame() -> None:
    pts, _ = _tilted_plane()
    plain = fit_plane_frame(pts)
    at_origin = fit_plane_frame(pts, viewpoint=np.zeros(3))
    np.testing.assert_array_equal(plain.rotation, at_origin.rotation)
    np.testing.assert_array_equal(plain.centroid, at_origin.centroid)
    with pytest.raises(ValueError, match="viewpoint"):
        fit_plane_frame(pts, viewpoint=np.array([np.nan, 0.0, 0.0]))


def test_fit_leaves_the_last_point_out_of_the_scatter() -> None:
    pts, _ = _tilted_plane(200)
    outlier = np.vstack([pts, [[5.0, 5.0, 9.0]]]).astype(np.float32)
    with_outlier_last = fit_plane_frame(outlier)
    without = fit_plane_frame(pts)
    # the last point moves the centroid but not the normal (reference bug, spec B3)
    assert abs(float(with_outlier_last.normal @ without.normal)) > 1 - 1e-6
    assert not np.allclose(with_outlier_last.centroid, without.centroid)


def test_reference_frame_is_reproduced(parity_run: ParityRun) -> None:
    clouds_file = parity_run.folder.parent / "testfield_L2" / "clouds.npz"
    clouds = np.load(clouds_file)
    frame = fit_plane_frame(clouds["downsampled_input_frame"])
    ref_r = np.array(parity_run.summary["rotation_matrix_cols_x_y_n"])
    ref_c = np.array(parity_run.summary["centroid_input_frame"])
    np.testing.assert_allclose(frame.centroid, ref_c, atol=1e-6)
    angle = np.arccos(min(1.0, float(frame.normal @ ref_r[:, 2])))
    assert angle < 1e-6
    np.testing.assert_allclose(frame.rotation, ref_r, atol=1e-6)


def test_reference_transform_is_bit_exact(parity_run: ParityRun) -> None:
    clouds = np.load(parity_run.folder.parent / "testfield_L2" / "clouds.npz")
    frame = PlaneFrame(
        centroid=np.array(parity_run.summary["centroid_input_frame"], dtype=np.float32),
        rotation=np.array(parity_run.summary["rotation_matrix_cols_x_y_n"], dtype=np.float32),
    )
    ours = frame.to_plane(clouds["downsampled_input_frame"])
    assert np.array_equal(ours, clouds["transformed_plane_frame"])


def test_degenerate_inputs() -> None:
    with pytest.raises(TerrainError, match="at least 3"):
        fit_plane_frame(np.zeros((2, 3), np.float32))
    line = np.column_stack([np.linspace(0, 1, 20)] * 3).astype(np.float32) + 1
    with pytest.raises(TerrainError, match="collinear"):
        fit_plane_frame(line)
    # centroid at the origin: the x axis (projection of the centroid) is undefined
    pts, _ = _tilted_plane()
    centred = (pts - pts.astype(np.float64).mean(axis=0)).astype(np.float32)
    with pytest.raises(TerrainError, match="undefined"):
        fit_plane_frame(np.vstack([centred, -centred]))


def test_injected_frame_is_validated() -> None:
    with pytest.raises(ValueError, match="rotation"):
        PlaneFrame(centroid=np.zeros(3), rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"\(3,\) centroid"):
        PlaneFrame(centroid=np.zeros(2), rotation=np.eye(3))
    frame = PlaneFrame(centroid=np.zeros(3), rotation=np.eye(3))
    assert frame.rotation.dtype == np.float32 and not frame.rotation.flags.writeable
