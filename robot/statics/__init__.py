"""Statics of the robot on the wall: stance forces, joint torques, stability and torque margins."""

from robot.statics._com import robot_com_world
from robot.statics._stability import tumble_stability_margin
from robot.statics._stance import GRAVITY_WORLD, StanceSolution, solve_stance
from robot.statics._torque_margin import joint_torque_limits_nm, joint_torque_margins

__all__ = [
    "GRAVITY_WORLD",
    "StanceSolution",
    "joint_torque_limits_nm",
    "joint_torque_margins",
    "robot_com_world",
    "solve_stance",
    "tumble_stability_margin",
]
