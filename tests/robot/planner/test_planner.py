"""The step planner on a wall with known holds: ranking, sequencing, refusals, checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot import RobotDescription
from robot.control import ControlSettings, SafetyLimits
from robot.planner import (
    ClimbGoal,
    ClimbPlanner,
    PlannerState,
    StepChecks,
    counted_grips,
    hold_map,
)

from .conftest import flat_terrain, standing_state, wall_axes


@pytest.fixture(scope="module")
def planner(description: RobotDescription) -> ClimbPlanner:
    return ClimbPlanner(description, flat_terrain())


def test_holds_keep_the_best_point_per_cell() -> None:
    terrain = flat_terrain(spacing_m=0.005)
    terrain.score_float[0] = 99.0  # one better point in the first 2 cm cell
    holds = hold_map(terrain, cell_m=0.02)
    assert len(holds) == pytest.approx(terrain.graspable.sum() / 16, rel=0.1)
    nearest = holds.near(terrain.points_input[0], 0.001)
    assert nearest.size == 1 and holds.score[nearest[0]] == 99.0
    with pytest.raises(ValueError, match="cell_m"):
        hold_map(terrain, cell_m=0.0)


def test_suggestions_are_feasible_ranked_and_near_the_target(
    planner: ClimbPlanner, description: RobotDescription
) -> None:
    state = standing_state(description)
    goal = ClimbGoal.up_by(state.T_world_base, 0.5)
    found = planner.suggest(state, "limb_3", goal, count=3)
    assert found.reason == "" and len(found.options) == 3
    ranks = [option.rank for option in found.options]
    assert ranks == sorted(ranks, reverse=True)
    checks = StepChecks(description)
    _, up, _ = wall_axes()
    for option in found.options:
        assert option.limb == "limb_3"
        assert checks.release(state, "limb_3").accepted
        again = checks.swing(state, "limb_3", np.array(option.point_world),
                             np.array(option.normal_world))
        assert again.result.accepted
        assert option.stability_margin_m >= 0.02 and option.min_torque_margin_nm > 0
        target = np.array(found.target_world)
        assert np.linalg.norm(np.array(option.point_world) - target) < 0.03
    # the foothold moves the foot up the slope, towards the goal
    assert found.options[0].progress_m > 0.02


def test_graspability_breaks_a_tie(description: RobotDescription) -> None:
    """Two holds equally far from the target (1.5 cm either side along the wall's
    horizontal): the better-scored one ranks first, whichever side it is on."""
    state = standing_state(description)
    goal = ClimbGoal.up_by(state.T_world_base, 0.5)
    target = np.array(ClimbPlanner(description, flat_terrain()).suggest(
        state, "limb_0", goal).target_world)
    x, _, n = wall_axes()
    target = target - (target @ n) * n  # on the wall plane
    for better in (0, 1):
        terrain = flat_terrain(spacing_m=0.01, score=89.0)  # holds the stance, not graspable
        pair = np.array([target - 0.015 * x, target + 0.015 * x])
        scores = np.array([91.0, 91.0])
        scores[better] = 100.0
        terrain.points_input = np.vstack([terrain.points_input, pair]).astype(np.float32)
        plane = np.column_stack([pair @ x, pair @ np.cross(n, x), pair @ n])
        terrain.points_plane = np.vstack([terrain.points_plane, plane])
        terrain.score_float = np.concatenate([terrain.score_float, scores])
        terrain.score = terrain.score_float.astype(int)
        terrain.graspable = terrain.score_float >= 90.0
        found = ClimbPlanner(description, terrain).suggest(state, "limb_0", goal, count=2)
        assert len(found.options) == 2, found.reason
        assert found.options[0].graspability == 100.0
        assert np.allclose(found.options[0].point_world, pair[better], atol=1e-6)


def test_every_intermediate_stance_of_a_plan_passes_the_manual_checks(
    planner: ClimbPlanner, description: RobotDescription
) -> None:
    state = standing_state(description)
    goal = ClimbGoal.up_by(state.T_world_base, 0.3)
    plan = planner.plan(state, goal, max_steps=12)
    assert len(plan.steps) == 12, plan.stopped_because
    kinds = [step.kind for step in plan.steps]
    assert "base" in kinds and "swing" in kinds
    checks = StepChecks(description)
    limits = SafetyLimits()
    current = state
    for step, after in zip(plan.steps, plan.predicted_states, strict=True):
        if step.kind == "swing":
            assert step.limb is not None
            assert checks.release(current, step.limb).accepted
            swing = checks.swing(current, step.limb, np.array(step.point_world),
                                 np.array(step.normal_world))
            assert swing.result.accepted, swing.result.message
            assert swing.stability_margin_m >= limits.min_stability_margin_m
        else:
            move = checks.base_move(current, np.array(step.displacement_world))
            assert move.result.accepted, move.result.message
            assert move.stability_margin_m >= limits.min_stability_margin_m
        assert len(after.holding) == 4  # each step ends with all four grips again
        current = after
    # the plan climbs: the base rises up the slope
    _, up, _ = wall_axes()
    assert (current.T_world_base[:3, 3] - state.T_world_base[:3, 3]) @ up > 0.02


def test_no_limb_lets_go_while_another_is_not_counted(
    planner: ClimbPlanner, description: RobotDescription
) -> None:
    """A grip that is not counted (slipped, unverified) is re-gripped first; the others
    hold on."""
    for label in ("slipped", "unverified", "open"):
        state = standing_state(description, {"limb_2": label})
        assert "limb_2" not in counted_grips(state.grip)
        decision = planner.next_step(state, ClimbGoal.up_by(state.T_world_base, 0.3))
        if label == "open":
            assert decision.step is not None and decision.step.limb == "limb_2"
        else:  # holding but not counted: it must be opened first, the planner says so
            assert decision.step is None or decision.step.limb == "limb_2"


def test_two_loose_grips_stop_the_plan_with_a_reason(
    planner: ClimbPlanner, description: RobotDescription
) -> None:
    state = standing_state(description, {"limb_1": "open", "limb_2": "slipped"})
    decision = planner.next_step(state, ClimbGoal.up_by(state.T_world_base, 0.3))
    assert decision.step is None
    assert "limb_1" in decision.reason and "limb_2" in decision.reason
    assert "only 2 grips" in decision.reason


def test_faults_and_torque_off_stop_before_moving(
    planner: ClimbPlanner, description: RobotDescription
) -> None:
    state = standing_state(description)
    goal = ClimbGoal.up_by(state.T_world_base, 0.3)
    faulted = PlannerState(state.T_world_base, state.positions_rad, state.grip,
                           {"limb_0_pitch1": ("overload",)})
    assert "fault on limb_0_pitch1" in planner.next_step(faulted, goal).reason
    limp = PlannerState(state.T_world_base, state.positions_rad, state.grip, {}, False)
    assert planner.next_step(limp, goal).reason == "torque is off"


def test_a_wall_without_holds_ahead_says_why_for_each_limb(
    description: RobotDescription,
) -> None:
    """Holds only far below: no limb can step, and the base cannot move far enough alone."""
    terrain = flat_terrain(holes=[(0.0, 0.5, 0.8)])
    state = standing_state(description)
    planner = ClimbPlanner(description, terrain)
    plan = planner.plan(state, ClimbGoal.up_by(state.T_world_base, 0.5), max_steps=30)
    assert not plan.reached
    assert plan.stopped_because.startswith("no step possible")
    # every limb behind its place is named with its own reason, and the base too
    assert sum(limb in plan.stopped_because for limb in ("limb_0", "limb_1", "limb_2",
                                                          "limb_3")) >= 2
    assert "the base cannot move" in plan.stopped_because
    # it stopped where the holds end: nothing was planned onto the hole
    for step in plan.steps:
        if step.kind == "swing":
            _, up, _ = wall_axes()
            assert np.hypot(np.array(step.point_world) @ np.array([1.0, 0, 0]),
                            np.array(step.point_world) @ up - 0.5) >= 0.8


def test_stricter_limits_refuse_what_the_defaults_allow(description: RobotDescription) -> None:
    """The planner's checks are the controller's: a huge stability requirement refuses all."""
    strict = ControlSettings(safety=SafetyLimits(min_stability_margin_m=5.0))
    planner = ClimbPlanner(description, flat_terrain(), settings=strict)
    state = standing_state(description)
    found = planner.suggest(state, "limb_1", ClimbGoal.up_by(state.T_world_base, 0.3))
    assert found.options == ()
    assert "stability margin" in found.reason and "limb_1" in found.reason


def test_goal_reached_and_bad_goals(planner: ClimbPlanner, description: RobotDescription
                                    ) -> None:
    state = standing_state(description)
    here = ClimbGoal(tuple(state.T_world_base[:3, 3]))  # type: ignore[arg-type]
    decision = planner.next_step(state, here)
    assert decision.reached and decision.step is None
    for bad in (0.0, -1.0, math.nan, 1e6):
        with pytest.raises(ValueError, match="distance_m"):
            ClimbGoal.up_by(state.T_world_base, bad)
    with pytest.raises(ValueError, match="unknown limb"):
        planner.suggest(state, "limb_9", here)
    with pytest.raises(ValueError, match="max_steps"):
        planner.plan(state, here, max_steps=0)
