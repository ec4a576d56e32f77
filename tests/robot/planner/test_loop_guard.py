"""The loop guard: a climb never steps back into a stance it already stood in."""

from __future__ import annotations

import numpy as np

from robot import RobotDescription
from robot.control.commands import LIMB_NAMES
from robot.planner import ClimbGoal, ClimbPlanner, stance_of
from robot.planner._footholds import REVISIT_RADIUS_M, suggest_footholds
from robot.planner._visited import BASE_RADIUS_M, Stance

from .conftest import flat_terrain, standing_state


def _same(a: Stance, b: Stance) -> bool:
    return (float(np.linalg.norm(np.subtract(a.base_world, b.base_world))) < BASE_RADIUS_M
            and all(float(np.linalg.norm(a.foot(limb) - b.foot(limb))) < REVISIT_RADIUS_M
                    for limb in LIMB_NAMES))


def test_a_plan_around_holes_never_stands_twice_in_the_same_stance(
    description: RobotDescription,
) -> None:
    """Before the guard, a swing and the next (a limb stepping to a hold and one stepping
    closer to its place) ended where the stance before them was, on this wall (states 3 and 4
    of the plan); every predicted stance must differ from all the others."""
    planner = ClimbPlanner(description, flat_terrain(holes=[(0.1, 0.25, 0.12)]))
    state = standing_state(description)
    plan = planner.plan(state, ClimbGoal.up_by(state.T_world_base, 0.5), max_steps=40)
    assert len(plan.steps) >= 12, plan.stopped_because
    stances = [stance_of(description, s) for s in (state, *plan.predicted_states)]
    repeats = [(i, j) for i in range(len(stances)) for j in range(i + 1, len(stances))
               if _same(stances[i], stances[j])]
    assert repeats == []


def test_the_step_back_into_a_visited_stance_is_not_proposed(
    description: RobotDescription,
) -> None:
    """The stance a step would lead to, once visited, is not proposed again from here: the
    planner picks another foothold (or another step)."""
    planner = ClimbPlanner(description, flat_terrain())
    state = standing_state(description)
    goal = ClimbGoal.up_by(state.T_world_base, 0.3)
    first = planner.next_step(state, goal)
    assert first.step is not None and first.step.kind == "swing"
    been = planner.apply(state, first.step)
    visited = [stance_of(description, state), stance_of(description, been)]
    again = planner.next_step(state, goal, visited=visited)
    assert again.step is not None, again.reason
    assert not _same(stance_of(description, planner.apply(state, again.step)), visited[1])
    # without the memory, the same step as the first time
    assert planner.next_step(state, goal).step == first.step


def test_a_foothold_left_out_as_a_revisit_is_named_in_the_reason(
    description: RobotDescription,
) -> None:
    """One hold ahead of limb_0 and nothing else new: once it leads back into a visited
    stance, no foothold is left, and the reason says why in words."""
    state = standing_state(description)
    planner = ClimbPlanner(description, flat_terrain())
    goal = ClimbGoal.up_by(state.T_world_base, 0.3)
    found = planner.suggest(state, "limb_0", goal, count=1)
    assert found.options, found.reason
    point = np.array(found.options[0].point_world)
    terrain = _islands([*(stance_of(description, state).foot(limb) for limb in LIMB_NAMES),
                        point], radius_m=0.006)
    planner = ClimbPlanner(description, terrain)
    direction = goal.direction(state.T_world_base)
    free = suggest_footholds(description, planner.checks, planner.holds, state=state,
                             limb="limb_0", direction=direction, params=planner.params,
                             count=1, require_progress_m=0.01)
    assert free.options, free.reason
    kept_out = suggest_footholds(description, planner.checks, planner.holds, state=state,
                                 limb="limb_0", direction=direction, params=planner.params,
                                 count=1, require_progress_m=0.01,
                                 exclude_world=(np.array(free.options[0].point_world),))
    assert kept_out.options == ()
    assert "would return to a stance already stood in" in kept_out.reason


def _islands(points: list[np.ndarray], radius_m: float) -> object:
    """A flat wall graspable only within ``radius_m`` of ``points`` [m, W]."""
    terrain = flat_terrain(spacing_m=0.005)
    near = np.zeros(len(terrain.points_input), dtype=bool)
    for point in points:
        near |= np.linalg.norm(terrain.points_input - point, axis=1) < radius_m
    terrain.score_float = np.where(near, 95.0, 89.0)  # 89: bears and holds, not graspable
    terrain.score = terrain.score_float.astype(int)
    terrain.graspable = terrain.score_float >= 90.0
    return terrain
