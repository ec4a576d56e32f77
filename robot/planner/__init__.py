"""The step planner: foothold suggestions, the free gait and whole plans (pure functions).

From a scored terrain, the estimated state (:class:`PlannerState`, which counts only the
grips :func:`counted_grips` allows) and a goal on the wall (:class:`ClimbGoal`), the
:class:`ClimbPlanner` ranks footholds for a limb, picks the next step (which limb, which
foothold, or a base move) and sequences whole plans; every step passes the checks a manual
command would (:class:`StepChecks`). Nothing here talks to a robot. Start at ``_gait.py``.
"""

from robot.planner._checks import BaseCheck, StepChecks, SwingCheck
from robot.planner._footholds import FootholdOption, PlannerParams, Suggestions
from robot.planner._gait import MAX_PLAN_STEPS, ClimbPlanner, Plan, PlanStep, StepDecision
from robot.planner._goal import ClimbGoal, up_slope
from robot.planner._holds import HoldMap, hold_map
from robot.planner._state import PlannerState, counted_grips, state_from_robot
from robot.planner._visited import Stance, remember, stance_of

__all__ = [
    "MAX_PLAN_STEPS",
    "BaseCheck",
    "ClimbGoal",
    "ClimbPlanner",
    "FootholdOption",
    "HoldMap",
    "Plan",
    "PlanStep",
    "PlannerParams",
    "PlannerState",
    "Stance",
    "StepChecks",
    "StepDecision",
    "Suggestions",
    "SwingCheck",
    "counted_grips",
    "hold_map",
    "remember",
    "stance_of",
    "state_from_robot",
    "up_slope",
]
