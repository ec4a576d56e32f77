"""The free gait: which limb next, which foothold, when the base moves, and a whole plan.

Each step is chosen from the (estimated or predicted) state alone, so the same function
replans after every executed step. The rule, in order:

1. nothing moves with a fault or the torque off;
2. a limb that is not gripping (a grip that missed) steps first, to its best foothold;
3. the limb furthest behind its target (its nominal place under the base, ``lead_m`` ahead
   towards the goal) steps, if it is behind by at least ``min_step_m`` and a foothold passes
   the checks; the next furthest if not;
4. otherwise the base moves towards the goal, as far as the checks allow (down from
   ``max_base_step_m``) without leaving any foot more than ``max_lag_m`` behind;
5. otherwise no step is possible, and the reason says, for every limb and the base, why.

No step may end in a stance the climb already stood in (the loop guard,
:mod:`robot.planner._visited`): the caller passes the stances so far (``plan`` keeps them
itself), and a step back into one of them is not proposed; when only such steps are left, the
reason says so.

A plan is this rule applied to the predicted state after each step (the swing's joint goal
with the limb gripping; the base move's end pose and joint angles) until the goal, a step
limit or a dead end. Every step of it has passed the same checks as the operator's commands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control._settings import ControlSettings
from robot.control._terrain import KnownSurface
from robot.control.commands import LIMB_NAMES
from robot.planner._capacity import GripCapacityMap
from robot.planner._checks import BaseCheck, StepChecks
from robot.planner._footholds import (
    PlannerParams,
    Suggestions,
    foot_world,
    limb_extension,
    limb_target,
    nominal_feet_base,
    suggest_footholds,
)
from robot.planner._goal import ClimbGoal
from robot.planner._holds import HoldMap, hold_map
from robot.planner._state import PlannerState
from robot.planner._visited import LoopGuard, Stance, remember, stance_of

FloatArray = NDArray[np.float64]

STRETCHED = 0.93
"""A limb whose wrist is this share of its reach from the pitch1 axis is stretched."""
MAX_PLAN_STEPS = 200
"""The longest plan computed at once (a bound on the work)."""


@dataclass(frozen=True)
class PlanStep:
    """One step: a swing of ``limb`` to ``point_world`` or a base move by ``displacement``.

    Margins are what the checks predict: ``stability_margin_m`` the least stability margin
    during the step [m], ``stability_after_m`` once it is done, ``min_torque_margin_nm`` the
    smallest joint torque margin [N·m]; ``why`` says in words why this step.
    """

    kind: Literal["swing", "base"]
    limb: str | None
    point_world: tuple[float, float, float] | None
    normal_world: tuple[float, float, float] | None
    displacement_world: tuple[float, float, float] | None
    stability_margin_m: float
    stability_after_m: float
    min_torque_margin_nm: float
    graspability: float | None
    duration_s: float
    why: str
    q_goal: tuple[float, ...] | None = None


@dataclass(frozen=True)
class StepDecision:
    """The next step, or ``None`` with the reason; ``reached`` once at the goal."""

    step: PlanStep | None
    reached: bool = False
    reason: str = ""
    remaining_m: float = math.nan


@dataclass(frozen=True)
class Plan:
    """Steps in order, whether they reach the goal, and why the plan ends where it does."""

    steps: tuple[PlanStep, ...]
    reached: bool
    stopped_because: str
    remaining_m: float
    predicted_states: tuple[PlannerState, ...] = field(default=(), repr=False)


class ClimbPlanner:
    """Foothold suggestions, the next step and whole plans on one scored terrain.

    Parameters
    ----------
    description : the robot.
    terrain : the scored terrain (``graspability.ScoredTerrain``, points in W).
    incline_deg : the wall's incline (the plane the robot was placed on) [deg].
    settings : the controller's settings: the checks use its safety limits.
    params : how the planner walks (:class:`PlannerParams`).

    Pure: it keeps read-only data (the holds, a private checking controller) and never talks
    to a robot; every method takes the state to plan from.
    """

    def __init__(
        self,
        description: RobotDescription,
        terrain: Any,
        settings: ControlSettings | None = None,
        params: PlannerParams | None = None,
        *,
        incline_deg: float = 60.0,
    ) -> None:
        self.description = description
        self.params = params or PlannerParams()
        self.terrain = terrain
        # the checks know the rock as the robot does (the wall plane and the scored map)
        surface = KnownSurface(incline_deg, terrain,
                               palm_radius_m=description.gripper.grasp_search_radius_m)
        self.checks = StepChecks(description, settings, surface,
                                 GripCapacityMap(description, terrain))
        self.holds: HoldMap = hold_map(terrain)
        self._nominal = nominal_feet_base(description)

    # ---- suggestions ----------------------------------------------------------------------
    def suggest(
        self, state: PlannerState, limb: str, goal: ClimbGoal, count: int = 3
    ) -> Suggestions:
        """The ``count`` best footholds for ``limb`` now (best first), or why there is none."""
        if limb not in LIMB_NAMES:
            raise ValueError(f"unknown limb {limb!r}; valid limbs: {', '.join(LIMB_NAMES)}")
        if not 1 <= count <= 10:
            raise ValueError(f"count must be 1..10, got {count!r}")
        return suggest_footholds(
            self.description, self.checks, self.holds, state=state, limb=limb,
            direction=goal.direction(state.T_world_base), params=self.params, count=count,
        )

    def lags_m(self, state: PlannerState, direction: FloatArray) -> dict[str, float]:
        """How far [m] each foot is behind its target, along ``direction``."""
        return {
            limb: float((limb_target(self.description, self._nominal[limb], state, direction,
                                     self.params.lead_m)
                         - foot_world(self.description, state, limb)) @ direction)
            for limb in LIMB_NAMES
        }

    # ---- the next step --------------------------------------------------------------------
    def next_step(
        self, state: PlannerState, goal: ClimbGoal,
        avoid_world: tuple[tuple[float, float, float], ...] = (),
        visited: Sequence[Stance] = (),
    ) -> StepDecision:
        """The next step from ``state`` towards ``goal`` (the rule in the module docstring);
        no foothold within a few cm of ``avoid_world`` [m, W] (where grips failed), and no
        step back into one of the ``visited`` stances (the loop guard)."""
        T = state.T_world_base
        remaining = goal.remaining_m(T)
        if not state.torque_enabled:
            return StepDecision(None, reason="torque is off", remaining_m=remaining)
        if state.faults:
            names = ", ".join(sorted(state.faults))
            return StepDecision(None, reason=f"fault on {names}: recover it first",
                                remaining_m=remaining)
        holding = state.holding
        loose = [limb for limb in LIMB_NAMES if limb not in holding]
        direction = goal.direction(T)
        guard = LoopGuard(visited, stance_of(self.description, state) if visited else None)
        if loose:
            if len(loose) > 1:
                return StepDecision(
                    None, reason=f"{', '.join(loose)} not gripping: only {len(holding)} grips "
                    "to stand on", remaining_m=remaining)
            limb = loose[0]
            found = suggest_footholds(self.description, self.checks, self.holds, state=state,
                                      limb=limb, direction=direction, params=self.params,
                                      count=1, avoid_world=avoid_world,
                                      exclude_world=guard.footholds(limb))
            if not found.options:
                return StepDecision(None, reason=found.reason, remaining_m=remaining)
            return StepDecision(self._swing_step(found, f"{limb} is not gripping: re-grip"),
                                remaining_m=remaining)
        if goal.reached(T):
            return StepDecision(None, reached=True, reason="goal reached", remaining_m=remaining)
        lags = self.lags_m(state, direction)
        reasons: list[str] = []
        behind = sorted((limb for limb in LIMB_NAMES if lags[limb] >= self.params.min_step_m),
                        key=lambda limb: -lags[limb])
        stuck: list[str] = []
        for limb in behind:
            found = suggest_footholds(
                self.description, self.checks, self.holds, state=state, limb=limb,
                direction=direction, params=self.params, count=1,
                require_progress_m=0.5 * self.params.min_step_m, avoid_world=avoid_world,
                max_extension=STRETCHED,  # a stretched limb would block the next base move
                exclude_world=guard.footholds(limb),
            )
            if found.options:
                why = f"{limb} is {100 * lags[limb]:.1f} cm behind its place"
                return StepDecision(self._swing_step(found, why), remaining_m=remaining)
            reasons.append(found.reason)
            stuck.append(limb)
        # a limb far behind with no hold ahead: shift the base sideways so one comes in reach
        # before moving on (going on would leave it further behind, then nothing can move)
        far = [limb for limb in stuck if lags[limb] >= 0.5 * self.params.max_lag_m]
        if far:
            side = self._side_step(state, direction, far[0], avoid_world, guard)
            if isinstance(side, PlanStep):
                return StepDecision(side, remaining_m=remaining)
        base = self._base_step(state, direction, remaining, lags, guard)
        if isinstance(base, PlanStep):
            return StepDecision(base, remaining_m=remaining)
        reasons.append(base)
        relieved = self._relieving_step(state, direction, avoid_world, guard)
        if relieved is not None:
            return StepDecision(relieved, remaining_m=remaining)
        moved = self._repositioning_step(state, direction, avoid_world, guard)
        if moved is not None:
            return StepDecision(moved, remaining_m=remaining)
        if stuck and not far:
            side = self._side_step(state, direction, stuck[0], avoid_world, guard)
            if isinstance(side, PlanStep):
                return StepDecision(side, remaining_m=remaining)
            reasons.append(side)
        elif far:
            reasons.append(f"no sideways base move brings a hold ahead within {far[0]}'s reach")
        return StepDecision(None, reason="no step possible: " + "; ".join(reasons),
                            remaining_m=remaining)

    def _swing_step(self, found: Suggestions, why: str) -> PlanStep:
        option = found.options[0]
        return PlanStep(
            kind="swing", limb=option.limb, point_world=option.point_world,
            normal_world=option.normal_world, displacement_world=None,
            stability_margin_m=option.stability_margin_m,
            stability_after_m=option.stability_after_m,
            min_torque_margin_nm=option.min_torque_margin_nm,
            graspability=option.graspability, duration_s=option.duration_s, why=why,
            q_goal=option.q_goal,
        )

    @staticmethod
    def _base_move_step(displacement: FloatArray, check: BaseCheck, why: str) -> PlanStep:
        """The plan step of a checked base move (its margins are those of the move)."""
        return PlanStep(
            kind="base", limb=None, point_world=None, normal_world=None,
            displacement_world=tuple(float(v) for v in displacement),  # type: ignore[arg-type]
            stability_margin_m=check.stability_margin_m,
            stability_after_m=check.stability_margin_m,
            min_torque_margin_nm=check.min_torque_margin_nm, graspability=None,
            duration_s=check.duration_s, why=why, q_goal=None,
        )

    def _base_step(
        self, state: PlannerState, direction: FloatArray, remaining_m: float,
        lags: dict[str, float], guard: LoopGuard,
    ) -> PlanStep | str:
        params = self.params
        room = params.max_lag_m - max(lags.values())
        longest = min(params.max_base_step_m, remaining_m, room)
        if longest < params.min_base_step_m:
            if remaining_m < params.min_base_step_m:
                return f"the base is {100 * remaining_m:.1f} cm from the goal (too short a move)"
            return (f"the base cannot move: a foot is already {100 * max(lags.values()):.1f} cm "
                    "behind its place and no limb can step")
        tries = np.linspace(longest, params.min_base_step_m, 4)
        last = ""
        for distance in tries.tolist():
            displacement = distance * direction
            if guard.base(displacement):
                last = "it would be back in a stance already stood in"
                continue
            check = self.checks.base_move(state, displacement)
            if check.result.accepted:
                return self._base_move_step(
                    displacement, check,
                    f"all four feet placed: the base moves {100 * distance:.1f} cm")
            last = check.result.message
        return f"the base cannot move even {100 * params.min_base_step_m:.1f} cm: {last}"

    def _relieving_step(
        self, state: PlannerState, direction: FloatArray,
        avoid_world: tuple[tuple[float, float, float], ...], guard: LoopGuard,
    ) -> PlanStep | None:
        """When a grip too weak for what it would carry keeps the others from letting go:
        its limb steps to a hold rated for the robot (the new hold's rating is checked as
        every new hold's is), the weak grip most in the way first; None when none can.
        (Seeds 1 and 2's 3 m walls: one hold rated 27-45 N blocked every other release.)"""
        blocking: dict[str, int] = {}
        for limb in state.holding:
            blocker, _ = self.checks.release_blocker(state, limb)
            if blocker is not None:
                blocking[blocker] = blocking.get(blocker, 0) + 1
        for limb in sorted(blocking, key=lambda name: -blocking[name]):
            found = suggest_footholds(self.description, self.checks, self.holds, state=state,
                                      limb=limb, direction=direction, params=self.params,
                                      count=1, avoid_world=avoid_world,
                                      exclude_world=guard.footholds(limb))
            if found.options:
                return self._swing_step(
                    found, f"{limb}'s hold is too weak for the others to let go: it steps to "
                    "a stronger one")
        return None

    def _repositioning_step(
        self, state: PlannerState, direction: FloatArray,
        avoid_world: tuple[tuple[float, float, float], ...], guard: LoopGuard,
    ) -> PlanStep | None:
        """When the base cannot move: a limb far from its place in any direction (stretched
        sideways or out of reach of the next base move) steps closer to it, the furthest
        first; None when none can."""
        T = state.T_world_base
        outward = T[:3, 2]

        def off_place(limb: str, point: FloatArray) -> float:
            target = limb_target(self.description, self._nominal[limb], state, direction,
                                 self.params.lead_m)
            planar = point - target
            return float(np.linalg.norm(planar - float(planar @ outward) * outward))

        distances = {limb: off_place(limb, foot_world(self.description, state, limb))
                     for limb in LIMB_NAMES}
        extension = {limb: self._extension(limb, state.limb_q(self.description, limb))
                     for limb in LIMB_NAMES}
        # a limb near the end of its reach blocks every base move first, then the furthest off
        stretched = sorted((limb for limb in LIMB_NAMES if extension[limb] >= STRETCHED),
                           key=lambda name: -extension[name])
        others = sorted((limb for limb in LIMB_NAMES if limb not in stretched
                         and distances[limb] >= self.params.min_step_m),
                        key=lambda name: -distances[name])
        for limb in [*stretched, *others]:
            found = suggest_footholds(self.description, self.checks, self.holds, state=state,
                                      limb=limb, direction=direction, params=self.params,
                                      count=3, avoid_world=avoid_world,
                                      exclude_world=guard.footholds(limb))
            if limb in stretched:
                closer = [option for option in found.options
                          if self._extension(limb, np.array(option.q_goal))
                          <= extension[limb] - 0.03]
                why = f"{limb} is at {100 * extension[limb]:.0f} % of its reach"
            else:
                closer = [option for option in found.options
                          if off_place(limb, np.array(option.point_world))
                          <= distances[limb] - 0.5 * self.params.min_step_m]
                why = f"{limb}, {100 * distances[limb]:.1f} cm off its place,"
            if closer:
                chosen = Suggestions(limb, (closer[0],), "", found.target_world)
                return self._swing_step(chosen, f"the base cannot move: {why} steps closer "
                                        "to it")
        return None

    def _extension(self, limb: str, q: FloatArray) -> float:
        return limb_extension(self.description.limb(limb), q)

    def _side_step(
        self, state: PlannerState, direction: FloatArray, limb: str,
        avoid_world: tuple[tuple[float, float, float], ...], guard: LoopGuard,
    ) -> PlanStep | str:
        """A sideways base move (across ``direction``, in the wall plane) after which ``limb``
        has a foothold ahead, or why there is none. The side of the limb is tried first."""
        T = state.T_world_base
        across = np.cross(T[:3, 2], direction)
        across = across / max(float(np.linalg.norm(across)), 1e-12)
        foot_side = float((foot_world(self.description, state, limb) - T[:3, 3]) @ across)
        sides = (1.0, -1.0) if foot_side >= 0 else (-1.0, 1.0)
        for distance in self.params.side_steps_m:
            for sign in sides:
                displacement = sign * distance * across
                if guard.base(displacement):
                    continue
                check = self.checks.base_move(state, displacement)
                if not check.result.accepted or check.T_world_base is None:
                    continue
                after = state.with_base(self.description, check.T_world_base, check.q_by_limb,
                                        check.goals_by_limb or None)
                found = suggest_footholds(
                    self.description, self.checks, self.holds, state=after, limb=limb,
                    direction=direction, params=self.params, count=1,
                    require_progress_m=0.5 * self.params.min_step_m, avoid_world=avoid_world)
                if not found.options:
                    continue
                return self._base_move_step(
                    displacement, check,
                    f"{limb} has no hold ahead: the base moves {100 * distance:.1f} cm "
                    "sideways to bring one in reach")
        return f"no sideways base move brings a hold ahead within {limb}'s reach"

    # ---- whole plans ----------------------------------------------------------------------
    def apply(self, state: PlannerState, step: PlanStep) -> PlannerState:
        """The state predicted after ``step`` (a swing grips at its goal, the stance settled
        as the chain model says; a base move ends with the limbs settled about its goals)."""
        if step.kind == "swing":
            assert step.limb is not None and step.q_goal is not None
            point, normal = np.array(step.point_world), np.array(step.normal_world)
            check = self.checks.swing(state, step.limb, point, normal)
            return self.checks.after_swing(state, step.limb, point, normal,
                                           q_goal=np.array(step.q_goal), loads=check.loads)
        assert step.displacement_world is not None
        base = self.checks.base_move(state, np.array(step.displacement_world))
        if not base.result.accepted or base.T_world_base is None:
            raise ValueError(f"the base move no longer passes the checks: {base.result.message}")
        return state.with_base(self.description, base.T_world_base, base.q_by_limb,
                               base.goals_by_limb or None)

    def plan(self, state: PlannerState, goal: ClimbGoal, max_steps: int = 10) -> Plan:
        """Up to ``max_steps`` steps from ``state`` towards ``goal`` (module docstring)."""
        if not 1 <= max_steps <= MAX_PLAN_STEPS:
            raise ValueError(f"max_steps must be 1..{MAX_PLAN_STEPS}, got {max_steps!r}")
        steps: list[PlanStep] = []
        states: list[PlannerState] = []
        visited: list[Stance] = []
        current = state
        for _ in range(max_steps):
            remember(visited, stance_of(self.description, current))
            decision = self.next_step(current, goal, visited=visited)
            if decision.step is None:
                return Plan(tuple(steps), decision.reached, decision.reason,
                            goal.remaining_m(current.T_world_base), tuple(states))
            steps.append(decision.step)
            current = self.apply(current, decision.step)
            states.append(current)
        reached = goal.reached(current.T_world_base)
        return Plan(tuple(steps), reached,
                    "goal reached" if reached else f"step limit ({max_steps}) reached",
                    goal.remaining_m(current.T_world_base), tuple(states))
