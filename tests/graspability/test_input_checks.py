"""Input that cannot give a meaningful map is refused in words; a likely poor one is flagged.

Each case was scored silently before: millimetre integers as metres (0 graspable), text and
bool arrays, a stray point 30 m away (2 candidates), one 1000 km away ("a perfectly flat
scan"), 2 mm voxels on the 16 mm-spaced rocks scan (9 graspable against 2,257 at 4 mm).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graspability import (
    MatchingSettings,
    TerrainError,
    assess,
    load_gripper,
    load_point_cloud,
    read_pcd_viewpoint,
)
from graspability._input_checks import BULK_PERCENTILES, bulk_bounds, check_extent

LIMBERO = Path(sys.executable).with_name("limbero")


def _ridges(spacing_m: float = 0.005) -> np.ndarray:
    """A 0.4 m square of ridges a gripper can close on (graspable at 4 mm voxels)."""
    x = np.arange(0.0, 0.4, spacing_m)
    gx, gy = np.meshgrid(x, x)
    gz = 0.015 * np.sin(40 * gx) * np.cos(35 * gy)
    return np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])


def _score(points: np.ndarray, voxel_m: float = 0.004):  # noqa: ANN202 - ScoredTerrain
    return assess(points, load_gripper("limbero"), MatchingSettings(voxel_size_m=voxel_m))


def test_the_ridges_are_scored_without_a_word() -> None:
    scored = _score(_ridges())
    assert scored.counts["graspable"] > 0 and scored.warnings == ()


def test_integer_millimetres_are_refused_with_the_fix() -> None:
    millimetres = np.round(_ridges() * 1000).astype(np.int32)
    with pytest.raises(TerrainError, match=r"integers \(dtype int32\).*points / 1000"):
        _score(millimetres)


def test_float_millimetres_are_refused_by_their_span() -> None:
    with pytest.raises(TerrainError, match=r"spans 395 m across.*divide by 1000"):
        _score(_ridges() * 1000.0)


@pytest.mark.parametrize("array", [
    np.array([["1", "2", "3"]] * 10),
    np.ones((10, 3), dtype=bool),
    np.ones((10, 3), dtype=object),
    np.ones((10, 3), dtype=complex),
])
def test_arrays_that_are_not_coordinates_are_refused(array: np.ndarray) -> None:
    with pytest.raises(TerrainError, match=f"must be numbers.*got dtype {array.dtype}"):
        _score(array)


@pytest.mark.parametrize(("distance_m", "shown"), [(30.0, "29.61"), (1e6, "1e+06")])
def test_a_stray_point_is_refused_not_scored(distance_m: float, shown: str) -> None:
    points = np.vstack([_ridges(), [[distance_m, 0.2, 0.0]]])
    pattern = rf"1 of 6401 points lies far outside.*{re.escape(shown)} m beyond.*crop"
    with pytest.raises(TerrainError, match=pattern):
        _score(points)


def _bulk_cases(shared_data: Path) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    cases = [rng.normal(size=(count, 3)).astype(dtype)
             for count in (50, 51, 99, 100, 101, 4999, 108_745)
             for dtype in (np.float32, np.float64)]
    cases.append(np.round(rng.normal(size=(5000, 3)), 2))  # ties: equal order statistics
    cases.append(np.vstack([_ridges(), [[1e6, 0.2, 0.0]]]))  # a stray point far out
    for file in sorted((shared_data / "terrain").glob("*.pcd")):
        points = load_point_cloud(file)
        cases += [points, points * 1000.0]  # metres, and the same scan in millimetres
    return [case[np.isfinite(case).all(axis=1)] for case in cases]


def test_the_bulk_is_numpys_percentiles_bit_for_bit(shared_data: Path) -> None:
    # check_extent bounds the bulk without np.percentile (whose np.unique imports numpy.ma);
    # the bounds, and so every refusal and its message, stay numpy's to the last bit
    for case in _bulk_cases(shared_data):
        expected = np.percentile(case, BULK_PERCENTILES, axis=0)
        lo, hi = bulk_bounds(case)
        assert lo.dtype == hi.dtype == expected.dtype
        assert np.array_equal(lo, expected[0]) and np.array_equal(hi, expected[1]), case.shape


def test_every_shared_scan_passes_the_extent_checks(shared_data: Path) -> None:
    for file in sorted((shared_data / "terrain").glob("*.pcd")):
        check_extent(load_point_cloud(file))  # raises on a false alarm


@pytest.mark.slow
def test_voxels_much_finer_than_the_scan_carry_a_hint(shared_data: Path) -> None:
    rocks = shared_data / "terrain" / "artificial_rocks.pcd"
    points, viewpoint = load_point_cloud(rocks), read_pcd_viewpoint(rocks)
    gripper = load_gripper("limbero")
    fine = assess(points, gripper, MatchingSettings(voxel_size_m=0.002), viewpoint=viewpoint)
    assert fine.counts["graspable"] == 9  # the result itself is the reference's
    (hint,) = fine.warnings
    assert "15.8 mm apart" in hint and "try a voxel of 4 mm" in hint
    coarse = assess(points, gripper, MatchingSettings(voxel_size_m=0.004), viewpoint=viewpoint)
    assert coarse.warnings == () and coarse.counts["graspable"] == 2257


@pytest.mark.slow
def test_the_command_prints_the_hint_on_stderr_and_in_json(shared_data: Path) -> None:
    rocks = shared_data / "terrain" / "artificial_rocks.pcd"
    done = subprocess.run([str(LIMBERO), "score", str(rocks), "--json"], capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert f"limbero score: {rocks}: warning: the scan's points are about" in done.stderr
    assert json.loads(done.stdout)["warnings"][0].startswith("the scan's points are about")
