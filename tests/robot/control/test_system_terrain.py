"""Foothold previews and grips on a scored terrain (a hand-made score map on the wall plane)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from graspability import WallFrame
from robot import load_robot_description
from robot.control import ControlSettings
from robot.control import commands as cmd
from robot.control._terrain import GraspabilityLookup
from robot.sim._start import nominal_footholds
from robot.simulated import simulated_system

pytestmark = pytest.mark.slow

GOOD_BAND_M = (0.29, 0.33)  # up-slope coordinates where the rock scores 95 %; elsewhere 40 %
START_HOLD_RADIUS_M = 0.008
"""A 95 % hold this wide lies under each nominal start foot: the hand places the robot on holds
(the world refuses a start on rock that cannot carry it); 3 cm down-slope of a foot stays 40 %."""


def _band_terrain(incline_deg: float = 60.0, spacing_m: float = 0.005) -> SimpleNamespace:
    """Points on the flat 60° wall (W), scored 95 inside an up-slope band and on a small hold
    under each nominal start foot, and 40 elsewhere."""
    a = math.radians(incline_deg)
    up = np.array([0.0, math.cos(a), math.sin(a)])
    xs = np.arange(-0.45, 0.45, spacing_m)
    us = np.arange(-0.45, 0.5, spacing_m)
    grid_x, grid_u = np.meshgrid(xs, us, indexing="ij")
    points = grid_x.reshape(-1, 1) * np.array([1.0, 0.0, 0.0]) + grid_u.reshape(-1, 1) * up
    good = (grid_u.ravel() >= GOOD_BAND_M[0]) & (grid_u.ravel() <= GOOD_BAND_M[1])
    wall = WallFrame(incline_deg)
    for foot in nominal_footholds(load_robot_description(), wall, (0.0, 0.0)).values():
        good |= np.linalg.norm(points - foot, axis=1) <= START_HOLD_RADIUS_M
    score = np.where(good, 95, 40).astype(np.int32)
    return SimpleNamespace(
        points_input=points.astype(np.float32), score=score,
        score_float=score.astype(float), graspable=score >= 90,
    )


def test_lookup_reports_the_nearest_score_and_nothing_off_the_scan():
    terrain = _band_terrain()
    lookup = GraspabilityLookup(terrain, radius_m=0.015)
    a = math.radians(60.0)
    up = np.array([0.0, math.cos(a), math.sin(a)])
    assert lookup.at(0.31 * up) == (95.0, True)
    assert lookup.at(0.1 * up) == (40.0, False)
    assert lookup.at(2.0 * up) == (None, None)
    with pytest.raises(ValueError):
        GraspabilityLookup(SimpleNamespace(points_input=np.zeros((0, 3)), score=np.zeros(0),
                                           graspable=np.zeros(0, bool)), 0.01)


def test_preview_shows_graspability_and_the_grip_holds_where_it_said(
    description, release, settle, wait_until
):
    sim = simulated_system(
        description, _band_terrain(), settings=ControlSettings(release_closure=0.8)
    )
    try:
        wait_until(sim, lambda s: all(limb.grip == "verified" for limb in s.limbs.values()),
                   120.0, "the start-up pull tests")
        T = sim.state().T_world_base
        up, normal = T[:3, 0], T[:3, 2]
        foot = sim.world.foot_positions_world()["limb_0"]
        good = foot + (0.305 - float(foot @ up)) * up  # inside the 95 % band
        bad = foot - 0.03 * up  # 40 %
        early = sim.preview_foothold("limb_0", good, normal)
        assert early.reachable and not early.feasible and early.code == "limb_not_selected"
        assert (early.graspability, early.graspable) == (95.0, True)
        release(sim, "limb_0")
        at_bad = sim.preview_foothold("limb_0", bad, normal)
        assert at_bad.feasible and (at_bad.graspability, at_bad.graspable) == (40.0, False)
        at_good = sim.preview_foothold("limb_0", good, normal)
        assert at_good.feasible and at_good.graspable
        assert at_good.min_torque_margin_nm is not None and at_good.min_torque_margin_nm > 0
        assert set(at_good.joint_positions_rad or {}) == set(description.limb(0).joint_names)
        point = (float(good[0]), float(good[1]), float(good[2]))
        facing = (float(normal[0]), float(normal[1]), float(normal[2]))
        result = sim.submit(cmd.SetFoothold("limb_0", point, facing))
        assert result.accepted, result.message
        settle(sim, 15.0)
        assert sim.submit(cmd.Grip("limb_0")).accepted
        wait_until(sim, lambda s: s.limbs["limb_0"].grip == "verified", 10.0, "the grip")
        assert sim.world.grip_states()["limb_0"] == "gripped"  # it held where the map said
    finally:
        sim.stop()
