"""The controllers, the state estimator and the safety checks, behind the RobotSystem facade.

``RobotSystem`` owns the bus thread and the control loop; commands are the dataclasses in
:mod:`robot.control.commands`, the rules are the pure functions in :mod:`robot.control.safety`.
"""

from robot.control import commands, safety
from robot.control._grip_belief import GRIP_STATES, GripState
from robot.control._settings import ControlSettings
from robot.control._state import (
    FootholdPreview,
    JointTelemetry,
    LimbTelemetry,
    PrimitiveStatus,
    RobotState,
)
from robot.control._system import RobotSystem, wall_base_pose
from robot.control.commands import CommandResult
from robot.control.safety import SafetyLimits

__all__ = [
    "GRIP_STATES",
    "CommandResult",
    "ControlSettings",
    "FootholdPreview",
    "GripState",
    "JointTelemetry",
    "LimbTelemetry",
    "PrimitiveStatus",
    "RobotState",
    "RobotSystem",
    "SafetyLimits",
    "commands",
    "safety",
    "wall_base_pose",
]
