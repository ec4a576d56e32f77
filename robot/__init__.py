"""The robot core: description, kinematics, statics, URDF, bus, simulation and control."""

from robot._description import (
    JOINT_SUFFIXES,
    LIMB_NAMES,
    BusSettings,
    GripperSettings,
    JointDescription,
    LimbDescription,
    RobotDescription,
    ServoModel,
    load_robot_description,
    robot_description_from_dict,
)
from robot.errors import ConfigError, RobotError, StaticsError, UnknownNameError, UnreachableError

__all__ = [
    "JOINT_SUFFIXES",
    "LIMB_NAMES",
    "BusSettings",
    "ConfigError",
    "GripperSettings",
    "JointDescription",
    "LimbDescription",
    "RobotDescription",
    "RobotError",
    "ServoModel",
    "StaticsError",
    "UnknownNameError",
    "UnreachableError",
    "load_robot_description",
    "robot_description_from_dict",
]
