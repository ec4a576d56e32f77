"""Protocol commands to robot commands: the one place the wire meets ``robot.control``."""

from __future__ import annotations

from app import protocol
from robot.control import commands as robot_commands

__all__ = ["SERVER_ONLY_TYPES", "to_robot_command"]

SERVER_ONLY_TYPES: frozenset[str] = frozenset({
    "heartbeat", "take_control", "preview_foothold",
    "suggest_footholds", "plan_climb", "execute_plan", "plan_control",  # the planner's (#12)
})
"""Client commands the server answers itself; none reaches ``RobotSystem.submit`` as it is (a
running plan submits its own steps, which the hub counts as ``planner:<command>``)."""


def to_robot_command(message: protocol.Command) -> robot_commands.Command:
    """The ``robot.control.commands`` value for a validated protocol command.

    Raises ``ValueError`` (the robot's own argument checks) or ``TypeError`` for a message of
    :data:`SERVER_ONLY_TYPES`.
    """
    match message:
        case protocol.SelectSwingLimb(limb=limb):
            return robot_commands.SelectSwingLimb(limb)
        case protocol.SetFoothold(limb=limb, point_world_m=point, normal_world=normal):
            return robot_commands.SetFoothold(limb, point, normal)
        case protocol.JogLimb(limb=limb, velocity_world_m_s=velocity):
            return robot_commands.JogLimb(limb, velocity)
        case protocol.MoveBase(displacement_world_m=displacement, duration_s=duration):
            return robot_commands.MoveBase(displacement, duration)
        case protocol.Grip(limb=limb):
            return robot_commands.Grip(limb)
        case protocol.Release(limb=limb, override_min_grips=override):
            return robot_commands.Release(limb, override)
        case protocol.Stop():
            return robot_commands.Stop()
        case protocol.TorqueOff(confirm=confirm, held_by_person=held):
            return robot_commands.TorqueOff(confirm, held_by_person=held)
        case protocol.TorqueOn():
            return robot_commands.TorqueOn()
        case protocol.RebootJoint(joint=joint):
            return robot_commands.RebootJoint(joint)
        case protocol.PullTest(limb=limb):  # branch belief (issue #11)
            return robot_commands.PullTest(limb)
    raise TypeError(f"{message.type} is answered by the server, not sent to the robot")
