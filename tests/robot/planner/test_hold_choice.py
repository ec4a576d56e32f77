"""Which holds a climb may step onto: rated where the foot may land, for the load the new grip
carries once another limb lets go next, and a weak grip in the way steps to a stronger one."""

from __future__ import annotations

import numpy as np

from robot import RobotDescription
from robot.control._terrain import KnownSurface
from robot.control.commands import LIMB_NAMES
from robot.planner import ClimbGoal, ClimbPlanner, StepChecks, stance_of
from robot.planner._capacity import GripCapacityMap

from .conftest import flat_terrain, foot_on_wall, standing_state, wall_axes


def _ledge(edge_m: float) -> object:
    """A flat 60° wall (score 95) whose rock drops 2 cm beyond ``edge_m`` [m] along x."""
    terrain = flat_terrain(spacing_m=0.002, extent_m=(0.2, 0.2))
    x, _, n = wall_axes()
    points = terrain.points_input.astype(float)
    low = points @ x > edge_m
    points[low] -= 0.02 * n
    terrain.points_input = points.astype(np.float32)
    terrain.points_plane = terrain.points_plane.copy()
    terrain.points_plane[low, 2] -= 0.02
    return terrain


def test_a_new_hold_is_rated_where_the_foot_may_land(description: RobotDescription) -> None:
    """4.5 mm from a ledge's edge: gripped there (3 mm around the estimate) the palm bears
    fully, but a foot that lands 3 mm further over the edge bears less, so as a new hold it
    is rated lower, and below the bar of 0.8 of the robot's weight it is refused."""
    terrain = _ledge(0.0045)
    x, up, _ = wall_axes()
    point = -0.5 * up  # on the patch (it spans -0.6..-0.4 m up the wall)
    capacity = GripCapacityMap(description, terrain)
    gripped = capacity.at_worst(point)[0]
    landing = capacity.at_worst(point, landing=True)[0]
    assert landing < gripped
    bar = 0.5 * (gripped + landing) / (description.total_mass_kg * 9.81)
    strict = GripCapacityMap(description, terrain, min_hold_fraction=bar)
    assert "a new grip needs" in strict.too_weak(point)
    assert strict.too_weak(point - 0.02 * x) == ""  # 2 cm back from the edge it is not


def test_a_new_hold_must_carry_what_it_would_once_another_limb_lets_go(
    description: RobotDescription,
) -> None:
    """A patch of score 62 (rated 36 N) where limb_3 would step, strong rock elsewhere. With
    no fixed bar for new holds, the swing itself is fine (the three grips left are strong),
    but once limb_1 let go next the new hold would carry 44 N: refused, in words. Rated 60 N
    (score 70) it is taken."""
    _, up, n = wall_axes()
    point = np.array([0.28, 0.15, 0.15 * np.sqrt(3.0)])  # limb_3's first foothold here
    for score, accepted in ((62.0, False), (70.0, True)):
        terrain = flat_terrain()
        patch = np.linalg.norm(terrain.points_input - point, axis=1) < 0.025
        terrain.score_float = np.where(patch, score, 95.0)
        terrain.score = terrain.score_float.astype(int)
        terrain.graspable = terrain.score_float >= 60.0
        capacity = GripCapacityMap(description, terrain, min_hold_fraction=0.0)
        checks = StepChecks(description, surface=KnownSurface(60.0, terrain,
                                                             palm_radius_m=0.015),
                            capacity=capacity)
        check = checks.swing(standing_state(description), "limb_3", point, n)
        assert check.result.accepted is accepted, check.result.message
        if not accepted:
            assert "limb_3's new hold" in check.result.message
            assert "lets go after limb_3 grips there" in check.result.message


def test_a_weak_grip_that_blocks_every_release_steps_to_a_stronger_hold(
    description: RobotDescription,
) -> None:
    """limb_2 stands at its place ahead on rock rated ~0 N (score 30 within 2.5 cm of it), so no
    other limb may let go and the base may not move; limb_2 is not behind, so before, no step
    was possible. It must step to a hold rated for the robot."""
    state = standing_state(description)
    goal = ClimbGoal.up_by(state.T_world_base, 0.3)
    _, up, _ = wall_axes()
    foot = stance_of(description, state).foot("limb_2") + 0.03 * up  # its place, lead_m ahead
    terrain = flat_terrain()
    s, t = terrain.points_plane[:, 0], terrain.points_plane[:, 1]
    weak = np.hypot(s - float(foot @ wall_axes()[0]), t - float(foot @ up)) < 0.025
    terrain.score_float = np.where(weak, 30.0, terrain.score_float)
    terrain.score = terrain.score_float.astype(int)
    terrain.graspable = terrain.score_float >= 90.0
    state = foot_on_wall(description, state, "limb_2", foot)
    planner = ClimbPlanner(description, terrain)
    for limb in LIMB_NAMES:
        if limb != "limb_2":
            assert "limb_2's hold" in planner.checks.release_overload(state, limb)
    decision = planner.next_step(state, goal)
    assert decision.step is not None, decision.reason
    assert decision.step.limb == "limb_2" and "stronger" in decision.step.why
    capacity = planner.checks.capacity
    assert capacity is not None
    assert capacity.too_weak(np.array(decision.step.point_world)) == ""
