"""The same checks a manual command gets, run on a predicted state.

A plan is only as safe as its worst intermediate stance. Rather than a second copy of the
rules, each step of a plan is submitted, as the operator's commands would be, to a private
:class:`~robot.control._high_level.HighLevelController` looking at the *predicted* state:
select and release the limb (the grips left must hold), swing it to the foothold (reach and
joint limits along the path, the torques and the stability of the stance that carries the
robot meanwhile), and move the base (all four grips, reach, torques and stability at the end).
The controller's primitives are discarded after each check: nothing here moves anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control._grip_belief import GRIP_STATES, GripState
from robot.control._high_level import ControlView, HighLevelController
from robot.control._prediction import StancePredictor
from robot.control._sag import free_limb_sag_offset
from robot.control._settings import ControlSettings
from robot.control._terrain import KnownSurface
from robot.control.commands import (
    LIMB_NAMES,
    CommandResult,
    MoveBase,
    Release,
    SelectSwingLimb,
    SetFoothold,
)
from robot.errors import UnreachableError
from robot.kinematics import limb_inverse
from robot.planner._capacity import GripCapacityMap
from robot.planner._chain_load import ChainLoadModel, GripLoads
from robot.planner._state import PlannerState

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SwingCheck:
    """A checked swing: the first refusal (or ok), the joint goal and the predictions.

    ``stability_margin_m`` is the margin of the grips that carry the robot while the limb
    swings, ``stability_after_m`` that of the stance once it grips again; torque margins are
    ``limit - |τ|`` [N·m] of the carrying stance along the path.
    """

    result: CommandResult
    q_goal: FloatArray | None = None
    stability_margin_m: float = math.nan
    stability_after_m: float = math.nan
    torque_margins_nm: dict[str, float] = field(default_factory=dict)
    duration_s: float = 0.0
    loads: GripLoads | None = None
    """The predicted loads of the carrying stance with the limb at its goal."""

    @property
    def min_torque_margin_nm(self) -> float:
        """The smallest joint torque margin [N·m] (NaN when none was predicted)."""
        return min(self.torque_margins_nm.values()) if self.torque_margins_nm else math.nan


@dataclass(frozen=True)
class BaseCheck:
    """A checked base move: the result, the pose and joint angles after it, the margins."""

    result: CommandResult
    T_world_base: FloatArray | None = None
    q_by_limb: dict[str, FloatArray] = field(default_factory=dict)
    stability_margin_m: float = math.nan
    min_torque_margin_nm: float = math.nan
    duration_s: float = 0.0
    goals_by_limb: dict[str, FloatArray] = field(default_factory=dict)
    """The joint goals at the end of the move (``q_by_limb`` is where the limbs settle)."""


class StepChecks:
    """Submit a step's commands to a private controller on a predicted state (module doc)."""

    def __init__(
        self,
        description: RobotDescription,
        settings: ControlSettings | None = None,
        surface: KnownSurface | None = None,
        capacity: GripCapacityMap | None = None,
    ) -> None:
        self.description = description
        self.settings = settings or ControlSettings()
        self.predictor = StancePredictor(description, self.settings.gravity_world)
        self._controller = HighLevelController(description, self.settings, self.predictor,
                                               surface)
        self.surface_incline_deg = self._controller.surface.wall.incline_deg
        self.capacity = capacity
        """Expected grip capacities from the map; None checks none (a bare wall)."""
        self.loads = ChainLoadModel(description, self._controller.compliance_rad_per_nm,
                                    self.predictor.gravity_world)
        """How the stance shares the load (the robot's own compliance model)."""
        self._released: tuple[PlannerState, str, GripLoads] | None = None
        self._memo_state: PlannerState | None = None
        self._memo: dict[tuple[object, ...], SwingCheck | BaseCheck] = {}

    def _remembered(self, state: PlannerState, key: tuple[object, ...]
                    ) -> SwingCheck | BaseCheck | None:
        """A check already made from this very ``state`` (a plan checks a step when it
        chooses it and again when it predicts its outcome); the memory holds one state."""
        if state is not self._memo_state:
            self._memo_state, self._memo = state, {}
        return self._memo.get(key)

    def stance_loads(
        self, state: PlannerState, stance: list[str], q_by_limb: dict[str, FloatArray],
        goals_by_limb: dict[str, FloatArray], T_guess: FloatArray | None = None,
    ) -> tuple[GripLoads, dict[str, FloatArray]]:
        """Loads of ``stance`` gripping where ``state`` puts its feet, the joints springing
        about ``goals_by_limb``; the other limbs hang at ``q_by_limb``. Also the feet [m, W]."""
        anchors = self.loads.feet_world(state.T_world_base, state.q_by_limb(self.description),
                                        stance)
        loads = self.loads.settle(state.T_world_base if T_guess is None else T_guess,
                                  goals_by_limb, anchors, q_by_limb)
        return loads, {name: foot for name, (foot, _) in anchors.items()}

    def released_loads(self, state: PlannerState, limb: str) -> GripLoads:
        """The loads of the grips left once ``limb`` lets go of ``state`` (remembered for the
        last state asked about, since every candidate foothold starts from it)."""
        cached = self._released
        if cached is not None and cached[0] is state and cached[1] == limb:
            return cached[2]
        stance = [name for name in state.holding if name != limb]
        loads, _ = self.stance_loads(state, stance, state.q_by_limb(self.description),
                                     state.goals_by_limb(self.description))
        self._released = (state, limb, loads)
        return loads

    def release_overload(self, state: PlannerState, limb: str) -> str:
        """Why letting go of ``limb`` would overload a grip left, or ``""``."""
        return self.release_blocker(state, limb)[1]

    def release_blocker(self, state: PlannerState, limb: str) -> tuple[str | None, str]:
        """The limb whose grip letting go of ``limb`` would overload (None: none) and why."""
        if self.capacity is None:
            return None, ""
        stance = [name for name in state.holding if name != limb]
        if not stance:
            return None, ""
        loads = self.released_loads(state, limb)
        feet = self.loads.feet_world(state.T_world_base, state.q_by_limb(self.description),
                                     stance)
        return self.capacity.overloaded(loads, self.on_rock({n: f for n, (f, _) in feet.items()}),
                                        f"once {limb} lets go")

    def on_rock(self, feet_world: dict[str, FloatArray]) -> dict[str, FloatArray]:
        """Gripped feet [m, W] where a hold is rated: at their estimated place along the wall,
        on the rock under the palm (the map's highest rock within the palm's radius). A palm
        grips where it rests on the rock (the free foot is put down onto it first), and the
        map knows the rock's height better than the estimate does: the estimated feet drifted
        up to 2.4 mm off along the wall's normal over a climb (seed 1's 3 m wall, limb_2,
        14 steps), and off a rock's top 2 mm of height halve a rating (69 N there, 32 N within
        the height error; the world held 89 N)."""
        normal = np.asarray(self.surface.wall.normal, dtype=float)
        placed = {}
        for limb, foot in feet_world.items():
            depth = self.surface.depth_below_surface(foot)
            placed[limb] = foot if depth is None else np.asarray(foot, dtype=float) + depth * normal
        return placed

    def sag_goal(self, state: PlannerState, limb: str, q: FloatArray) -> FloatArray:
        """The goal the controller sends a free ``limb`` to put it at ``q``: its sag
        feed-forward (``robot.control._sag``) added."""
        gravity_base = state.T_world_base[:3, :3].T @ np.asarray(self.predictor.gravity_world)
        offset = free_limb_sag_offset(self.description, limb,
                                      self._controller.compliance_rad_per_nm, gravity_base)
        return np.asarray(q, dtype=float) + offset(np.asarray(q, dtype=float))

    @property
    def surface(self) -> KnownSurface:
        """The rock as the robot knows it (the wall plane and the scored map)."""
        return self._controller.surface

    @property
    def limits(self) -> object:
        """The safety limits the checks keep (``robot.control.SafetyLimits``)."""
        return self.settings.safety

    def _view(self, state: PlannerState) -> ControlView:
        # the grip states as the controller names them (the plan counts exactly its counted
        # ones); an unknown label is taken as a closed grip not counted on
        grip: dict[str, GripState] = {}
        for limb in LIMB_NAMES:
            now = state.grip.get(limb, "open")
            grip[limb] = now if now in GRIP_STATES else "unverified"  # type: ignore[assignment]
        return ControlView(0.0, dict(state.positions_rad), state.T_world_base, grip,
                           dict(state.faults), state.torque_enabled)

    def _reset(self, swing_limb: str | None = None) -> None:
        controller = self._controller
        controller.motion = None
        controller.grippers.clear()
        controller.bus_requests.clear()
        controller.swing_limb = swing_limb

    def release(self, state: PlannerState, limb: str) -> CommandResult:
        """Would ``Release(limb)`` be accepted now (after selecting it)?"""
        self._reset()
        view = self._view(state)
        controller = self._controller
        selected = controller.submit(SelectSwingLimb(limb), view)
        if not selected.accepted:
            return selected
        result = controller.submit(Release(limb), view)
        self._reset()
        return result

    def swing(
        self, state: PlannerState, limb: str, point_world: FloatArray, normal_world: FloatArray
    ) -> SwingCheck:
        """Would ``SetFoothold`` be accepted with ``limb`` released, and what would it do?

        ``state`` is the stance before the release; the limb's grip is taken as open.
        """
        key = ("swing", limb, *np.asarray(point_world, dtype=float).tolist(),
               *np.asarray(normal_world, dtype=float).tolist())
        known = self._remembered(state, key)
        if isinstance(known, SwingCheck):
            return known
        check = self._swing(state, limb, point_world, normal_world)
        self._memo[key] = check
        return check

    def _swing(
        self, state: PlannerState, limb: str, point_world: FloatArray, normal_world: FloatArray
    ) -> SwingCheck:
        released = state.with_limb(
            self.description, limb, state.limb_q(self.description, limb), "open"
        )
        self._reset(limb)
        view = self._view(released)
        controller = self._controller
        command = SetFoothold(limb, tuple(point_world), tuple(normal_world))  # type: ignore[arg-type]
        plan = controller.plan_swing(
            limb, np.asarray(command.point_world), np.asarray(command.normal_world), view
        )
        ready = controller.swing_readiness(limb, view)
        self._reset()
        result = plan.result if not plan.result.accepted else ready
        if not ready.accepted and plan.result.accepted:
            result = ready
        if plan.q_goal is None:
            return SwingCheck(result)
        stance = [name for name in state.holding if name != limb]
        after = released.with_limb(self.description, limb, plan.q_goal, "verified")
        stability_after = self.predictor.margin_m(
            after.T_world_base, after.q_by_limb(self.description), [*stance, limb]
        )
        loads: GripLoads | None = None
        if self.capacity is not None and result.accepted and stance:
            why = self.capacity.too_weak(point_world) or self.release_overload(state, limb)
            if not why:
                released_loads = self.released_loads(state, limb)
                q_end = state.q_by_limb(self.description)
                q_end.update(released_loads.q)
                q_end[limb] = np.asarray(plan.q_goal, dtype=float)
                loads, feet = self.stance_loads(state, stance, q_end,
                                                state.goals_by_limb(self.description),
                                                released_loads.T_world_base)
                why = self.capacity.overload(loads, self.on_rock(feet),
                                             f"with {limb} at its foothold")
            if not why and loads is not None:
                why = self._new_hold_overload(state, limb, point_world, normal_world,
                                              q_goal=plan.q_goal, loads=loads)
            if why:
                result = CommandResult.refuse("stability", why)
        return SwingCheck(
            result,
            plan.q_goal,
            math.nan if plan.stability_margin_m is None else plan.stability_margin_m,
            stability_after,
            dict(plan.torque_margins_nm),
            float(sum(path.duration_s for _, path in plan.segments)),
            loads,
        )

    def after_swing(
        self, state: PlannerState, limb: str, point_world: FloatArray,
        normal_world: FloatArray, *, q_goal: FloatArray, loads: GripLoads | None,
    ) -> PlannerState:
        """The state once ``limb`` grips at its foothold: the stance settled as ``loads`` (the
        swing's check) predicts, the foot on the rock at the foothold from the sagged base (its
        goal from the unsagged base would put it millimetres into the rock), its goal the
        controller's (sag feed-forward); the grip counted (its pull test taken as passed)."""
        after = state
        q = np.asarray(q_goal, dtype=float)
        if loads is not None:
            after = state.with_base(self.description, loads.T_world_base,
                                    {n: v for n, v in loads.q.items()
                                     if n in state.holding and n != limb})
            T = after.T_world_base
            try:
                q = limb_inverse(self.description.limb(limb),
                                 T[:3, :3].T @ (np.asarray(point_world) - T[:3, 3]),
                                 T[:3, :3].T @ np.asarray(normal_world))
            except UnreachableError:
                pass
        return after.with_limb(self.description, limb, q, "verified",
                               self.sag_goal(after, limb, q))

    def _new_hold_overload(
        self, state: PlannerState, limb: str, point_world: FloatArray,
        normal_world: FloatArray, *, q_goal: FloatArray, loads: GripLoads,
    ) -> str:
        """Why the new hold would be overloaded when one of the other limbs lets go next, or
        ``""`` (the look-ahead a fixed bar stood in for: a hold rated 52 N, taken, then
        carried 44-53 N at every later release; seed 0's 3 m wall)."""
        assert self.capacity is not None
        after = self.after_swing(state, limb, point_world, normal_world, q_goal=q_goal,
                                 loads=loads)
        q_after, goals = after.q_by_limb(self.description), after.goals_by_limb(self.description)
        for other in after.holding:
            if other == limb:
                continue
            stance = [name for name in after.holding if name != other]
            next_loads, _ = self.stance_loads(after, stance, q_after, goals)
            why = self.capacity.new_hold_overload(
                next_loads, limb, point_world, f"once {other} lets go after {limb} grips there")
            if why:
                return why
        return ""

    def base_move(self, state: PlannerState, displacement_world: FloatArray) -> BaseCheck:
        """Would ``MoveBase(displacement_world)`` [m, W] be accepted, and where would it end?"""
        key = ("base", *np.asarray(displacement_world, dtype=float).tolist())
        known = self._remembered(state, key)
        if isinstance(known, BaseCheck):
            return known
        check = self._base_move(state, displacement_world)
        self._memo[key] = check
        return check

    def _base_move(self, state: PlannerState, displacement_world: FloatArray) -> BaseCheck:
        self._reset()
        view = self._view(state)
        controller = self._controller
        result = controller.submit(MoveBase(tuple(displacement_world)), view)  # type: ignore[arg-type]
        self._reset()
        if not result.accepted:
            return BaseCheck(result)
        _, plan = controller.low_level.base_move(
            view.q_by_limb(self.description), view.T_world_base,
            np.asarray(displacement_world, dtype=float),
        )
        assert plan is not None  # the accepted command planned the same move
        stance = list(LIMB_NAMES)
        torques = self.predictor.torques_nm(plan.T_world_base_final, plan.q_final, stance)
        margins = self.predictor.margins_nm(torques)
        stability = self.predictor.margin_m(plan.T_world_base_final, plan.q_final, stance)
        settled_T, settled_q = plan.T_world_base_final, dict(plan.q_final)
        # the controller moves the held goals by the path's change (each servo keeps the
        # standoff of the load it carries): the path's angles plus goal - angle at the start
        held = {limb: state.limb_goal(self.description, limb)
                - state.limb_q(self.description, limb) for limb in LIMB_NAMES}
        end_goals = {limb: np.asarray(q, dtype=float) + held[limb]
                     for limb, q in plan.q_final.items()}
        if self.capacity is not None:
            # the grips at the start, the middle and the end of the move
            duration = plan.path.duration_s
            q_now = state.q_by_limb(self.description)
            guess = state.T_world_base
            for fraction, when in ((0.0, "as the base move starts"),
                                   (0.5, "half way through the base move"),
                                   (1.0, "after the base move")):
                goals = self._path_goals(plan.joints, plan.path.sample(fraction * duration)[0])
                goals = {limb: goal + held[limb] for limb, goal in goals.items()}
                loads, feet = self.stance_loads(state, stance, q_now, goals, guess)
                why = self.capacity.overload(loads, self.on_rock(feet), when)
                if why:
                    return BaseCheck(CommandResult.refuse("stability", why))
                guess, q_now = loads.T_world_base, {**q_now, **loads.q}
            settled_T, settled_q = guess, q_now
        return BaseCheck(
            result, settled_T, settled_q, stability,
            min(margins.values()), plan.path.duration_s, end_goals,
        )

    def _path_goals(self, joints: tuple[str, ...], q: FloatArray) -> dict[str, FloatArray]:
        by_name = dict(zip(joints, np.asarray(q, dtype=float).tolist(), strict=True))
        return {limb: np.array([by_name[j] for j in self.description.limb(limb).joint_names])
                for limb in LIMB_NAMES}
