"""Limb kinematics in the base frame: FK, analytic IK, Jacobians and static joint torques.

The foot is the palm centre (see :mod:`robot.kinematics._chain` for the joint conventions).
"""

from robot.kinematics._chain import LimbChain, limb_chain, point_jacobian
from robot.kinematics._forward import LimbFK, limb_forward
from robot.kinematics._inverse import limb_inverse
from robot.kinematics._jacobian import limb_angular_jacobian, limb_jacobian
from robot.kinematics._rigid_fit import rigid_fit
from robot.kinematics._torques import (
    foot_torques_for_chain,
    gravity_torques_for_chain,
    limb_com_in_base,
    limb_gravity_torques,
    limb_joint_torques,
    limb_link_masses,
    limb_mass_points,
)

__all__ = [
    "LimbChain",
    "LimbFK",
    "foot_torques_for_chain",
    "gravity_torques_for_chain",
    "limb_angular_jacobian",
    "limb_chain",
    "limb_com_in_base",
    "limb_forward",
    "limb_gravity_torques",
    "limb_inverse",
    "limb_jacobian",
    "limb_joint_torques",
    "limb_link_masses",
    "limb_mass_points",
    "point_jacobian",
    "rigid_fit",
]
