"""The one wall frame and the one "graspable at this point" rule."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from graspability import GraspabilityLookup, WallFrame, wall_rotation


def test_wall_axes_are_the_architecture_ones() -> None:
    wall = WallFrame(60.0)
    a = math.radians(60.0)
    np.testing.assert_allclose(wall.up_slope, [0.0, math.cos(a), math.sin(a)])
    np.testing.assert_allclose(wall.normal, [0.0, -math.sin(a), math.cos(a)])
    np.testing.assert_allclose(wall.rotation.T @ wall.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(wall.rotation) == pytest.approx(1.0)
    base = wall.base_rotation
    np.testing.assert_allclose(base[:, 0], wall.up_slope)  # base x up-slope
    np.testing.assert_allclose(base[:, 2], wall.normal)  # base z out of the wall
    np.testing.assert_allclose(base[:, 1], [-1.0, 0.0, 0.0], atol=1e-12)  # y to the left
    assert np.linalg.det(base) == pytest.approx(1.0)
    np.testing.assert_allclose(wall_rotation(60.0), wall.rotation)  # the synth's alias


def test_to_and_from_wall_round_trip() -> None:
    wall = WallFrame(75.0)
    rng = np.random.default_rng(0)
    points = rng.normal(size=(20, 3))
    np.testing.assert_allclose(wall.from_wall(wall.to_wall(points)), points, atol=1e-12)
    stw = wall.to_wall(0.3 * wall.up_slope + 0.02 * wall.normal)
    np.testing.assert_allclose(stw, [0.0, 0.3, 0.02], atol=1e-12)
    T = wall.base_pose(0.1, 0.2, 0.05)
    np.testing.assert_allclose(wall.to_wall(T[:3, 3]), [0.1, 0.2, 0.05], atol=1e-12)


@pytest.mark.parametrize("bad", [-1.0, 91.0, math.nan, "60"])
def test_bad_incline_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="incline_deg"):
        WallFrame(bad)  # type: ignore[arg-type]


@dataclass(frozen=True)
class _Scored:
    points_input: np.ndarray
    score: np.ndarray


def _patch(wall: WallFrame) -> _Scored:
    """Points every 5 mm over 10 cm of wall; a 5 mm high rock of score 95 at s > 0, 40 elsewhere."""
    grid = np.arange(-0.05, 0.05, 0.005)
    s, t = np.meshgrid(grid, grid)
    h = np.where(s > 0.0, 0.005, 0.0)
    pts = wall.from_wall(np.stack([s.ravel(), t.ravel(), h.ravel()], axis=1))
    return _Scored(pts, np.where(s.ravel() > 0.0, 95, 40))


def test_the_rule_is_the_best_score_within_the_palm() -> None:
    wall = WallFrame(60.0)
    lookup = GraspabilityLookup(_patch(wall), 0.015, wall=wall, threshold_percent=90)
    # on the low side but with the rock's edge within the palm's radius: graspable (best 95)
    edge = wall.from_wall([-0.005, 0.0, 0.0])
    assert lookup.best_score(edge) == 95.0 and lookup.graspable_at(edge)
    # the nearest point alone (40) would say no: the rule is the best, not the nearest
    far = wall.from_wall([-0.03, 0.0, 0.0])
    assert lookup.best_score(far) == 40.0 and not lookup.graspable_at(far)
    assert lookup.at(far) == (40.0, False)
    off = wall.from_wall([0.5, 0.5, 0.0])
    assert lookup.at(off) == (None, None) and not lookup.graspable_at(off)


def test_height_under_a_point() -> None:
    wall = WallFrame(60.0)
    lookup = GraspabilityLookup(_patch(wall), 0.015, wall=wall, threshold_percent=90)
    assert lookup.height_under(wall.from_wall([0.03, 0.0, 0.3])) == pytest.approx(0.005)
    assert lookup.height_under(wall.from_wall([-0.03, 0.0, 0.3])) == pytest.approx(0.0)
    assert lookup.height_under(wall.from_wall([0.1, 0.1, 0.0])) == 0.0  # bare wall on the scan
    assert lookup.height_under(wall.from_wall([1.0, 1.0, 0.0])) == -math.inf  # off the scan


def test_bad_terrain_is_refused() -> None:
    with pytest.raises(ValueError, match="missing"):
        GraspabilityLookup(object(), 0.015, threshold_percent=90)
    with pytest.raises(ValueError, match="graspable mask"):
        GraspabilityLookup(_patch(WallFrame()), 0.015)
    with pytest.raises(ValueError, match="radius_m"):
        GraspabilityLookup(_patch(WallFrame()), 0.0, threshold_percent=90)
