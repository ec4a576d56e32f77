"""assess() as a library call: progress, injected frames, and clear errors on bad input."""

from __future__ import annotations

import numpy as np
import pytest

from graspability import (
    STAGES,
    MatchingSettings,
    PlaneFrame,
    TerrainError,
    assess,
    fit_plane_frame,
    load_gripper,
    voxel_downsample,
)


def _bumpy_patch(seed: int = 0, count: int = 20_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.2, 0.2, (count, 2))
    z = 0.02 * np.sin(15 * xy[:, 0]) * np.cos(12 * xy[:, 1])
    return np.column_stack([xy, 0.8 + z]).astype(np.float32)


def test_progress_reports_every_stage_in_order() -> None:
    calls: list[tuple[str, int, int]] = []
    scored = assess(
        _bumpy_patch(),
        load_gripper("hubrobo"),
        MatchingSettings(voxel_size_m=0.004),
        progress=lambda stage, index, total: calls.append((stage, index, total)),
    )
    assert [c[0] for c in calls] == list(STAGES)
    assert [c[1] for c in calls] == list(range(len(STAGES)))
    assert set(scored.seconds) == {*STAGES, "total"}
    assert scored.seconds["total"] >= max(v for k, v in scored.seconds.items() if k != "total")


def test_injected_frame_is_used_as_given() -> None:
    points = _bumpy_patch()
    fitted = fit_plane_frame(voxel_downsample(points, 0.004).points)  # what assess fits
    tilt = np.deg2rad(3.0)
    r_tilt = np.array(
        [[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]]
    )
    frame = PlaneFrame(centroid=fitted.centroid, rotation=fitted.rotation.astype(float) @ r_tilt)
    gripper, settings = load_gripper("hubrobo"), MatchingSettings(voxel_size_m=0.004)
    own = assess(points, gripper, settings)
    given = assess(points, gripper, settings, frame=frame)
    np.testing.assert_array_equal(given.rotation, frame.rotation)
    np.testing.assert_array_equal(own.rotation, fitted.rotation)
    assert given.terrain_shape != own.terrain_shape  # a tilted frame gives another terrain
    rebuilt = given.points_plane.astype(np.float64) @ frame.rotation.T.astype(np.float64)
    np.testing.assert_allclose(rebuilt + frame.centroid, given.points_input, atol=1e-5)


def test_bad_inputs_raise_clear_errors() -> None:
    gripper, settings = load_gripper("limbero"), MatchingSettings()
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        assess(np.zeros((10, 2)), gripper, settings)
    with pytest.raises(TerrainError, match="no finite points"):
        assess(np.full((10, 3), np.nan), gripper, settings)
    line = np.column_stack([np.linspace(0, 1, 50)] * 3) + np.array([1.0, 2.0, 3.0])
    with pytest.raises(TerrainError, match="collinear"):
        assess(line, gripper, settings)
