"""The controllers, the state estimator and the safety checks, behind the RobotSystem facade."""

from robot.control import commands, safety
from robot.control.commands import CommandResult

__all__ = ["CommandResult", "commands", "safety"]
