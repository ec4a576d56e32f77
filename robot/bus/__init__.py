"""The Dynamixel bus: the only code that talks to the servos (Protocol 2.0, dynamixel-sdk)."""

from robot.bus._motor import MotorSpec

__all__ = ["MotorSpec"]
