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
from robot.planner._capacity import GripCapacityMap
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
        if self.capacity is not None and result.accepted:
            q_after = after.q_by_limb(self.description)
            feet = self.predictor.feet_world(after.T_world_base, q_after, stance)
            why = self.capacity.overload(
                self.description, after.T_world_base, feet_world=feet, q_by_limb=q_after,
                gravity_world=self.predictor.gravity_world, situation=f"while {limb} swings")
            if why:
                result = CommandResult.refuse("stability", why)
        return SwingCheck(
            result,
            plan.q_goal,
            math.nan if plan.stability_margin_m is None else plan.stability_margin_m,
            stability_after,
            dict(plan.torque_margins_nm),
            float(sum(path.duration_s for _, path in plan.segments)),
        )

    def base_move(self, state: PlannerState, displacement_world: FloatArray) -> BaseCheck:
        """Would ``MoveBase(displacement_world)`` [m, W] be accepted, and where would it end?"""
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
        if self.capacity is not None:
            feet = self.predictor.feet_world(plan.T_world_base_final, plan.q_final, stance)
            why = self.capacity.overload(
                self.description, plan.T_world_base_final, feet_world=feet,
                q_by_limb=plan.q_final, gravity_world=self.predictor.gravity_world,
                situation="after the base move")
            if why:
                return BaseCheck(CommandResult.refuse("stability", why))
        return BaseCheck(
            result, plan.T_world_base_final, dict(plan.q_final), stability,
            min(margins.values()), plan.path.duration_s,
        )
