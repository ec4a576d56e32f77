"""The planner in a process of its own, beside a real-time robot stack.

Planning a step is 0.1-0.5 s of Python; in the process that also runs the control loop, the
bus thread and (in simulation) the emulated chain, it takes the GIL from them for that long,
replies come late and the chain looks silent (a "no fresh servo readings" fault stopped the
first ``--sim`` climb). The planner therefore runs in one worker process, started once with
the holds; each call sends only the estimated state and the goal (small dataclasses) and gets
the decision back. The answers are exactly those of :class:`robot.planner.ClimbPlanner`.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from robot.planner import (
    ClimbGoal,
    ClimbPlanner,
    Plan,
    PlannerParams,
    PlannerState,
    Stance,
    StepDecision,
    Suggestions,
)

_PLANNER: ClimbPlanner | None = None


def _start(terrain: Any, params: PlannerParams | None, incline_deg: float) -> None:
    global _PLANNER  # noqa: PLW0603 - one planner per worker process, built once
    from robot import load_robot_description  # noqa: PLC0415

    _PLANNER = ClimbPlanner(load_robot_description(), terrain, params=params,
                            incline_deg=incline_deg)


def _ready() -> bool:
    return _PLANNER is not None


def _next_step(state: PlannerState, goal: ClimbGoal,
               avoid: tuple[tuple[float, float, float], ...],
               visited: tuple[Stance, ...]) -> StepDecision:
    assert _PLANNER is not None
    return _PLANNER.next_step(state, goal, avoid, visited)


def _plan(state: PlannerState, goal: ClimbGoal, max_steps: int) -> Plan:
    assert _PLANNER is not None
    return _PLANNER.plan(state, goal, max_steps)


def _suggest(state: PlannerState, limb: str, goal: ClimbGoal, count: int) -> Suggestions:
    assert _PLANNER is not None
    return _PLANNER.suggest(state, limb, goal, count)


class PlannerProcess:
    """:class:`~robot.planner.ClimbPlanner`'s ``next_step``, ``plan`` and ``suggest``, computed
    in a worker process (see the module docstring). ``close()`` ends it."""

    def __init__(self, planner: ClimbPlanner) -> None:
        self.description = planner.description
        self._pool = ProcessPoolExecutor(
            max_workers=1, mp_context=multiprocessing.get_context("spawn"),
            initializer=_start,
            initargs=(planner.terrain, planner.params, planner.checks.surface_incline_deg))

    def warm(self) -> None:
        """Start the worker and build its planner now (a second or two), not at the first
        step."""
        assert self._pool.submit(_ready).result()

    def next_step(self, state: PlannerState, goal: ClimbGoal,
                  avoid_world: tuple[tuple[float, float, float], ...] = (),
                  visited: Sequence[Stance] = ()) -> StepDecision:
        """``ClimbPlanner.next_step`` in the worker."""
        return self._pool.submit(_next_step, state, goal, avoid_world,
                                 tuple(visited)).result()

    def plan(self, state: PlannerState, goal: ClimbGoal, max_steps: int = 10) -> Plan:
        """``ClimbPlanner.plan`` in the worker."""
        return self._pool.submit(_plan, state, goal, max_steps).result()

    def suggest(self, state: PlannerState, limb: str, goal: ClimbGoal,
                count: int = 3) -> Suggestions:
        """``ClimbPlanner.suggest`` in the worker."""
        return self._pool.submit(_suggest, state, limb, goal, count).result()

    def close(self) -> None:
        """Stop the worker process."""
        self._pool.shutdown(wait=True, cancel_futures=True)
