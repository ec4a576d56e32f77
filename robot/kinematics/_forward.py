"""Forward kinematics: joint angles -> foot (palm centre) position and palm normal in B."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from robot._description import LimbDescription
from robot.kinematics._chain import limb_chain


class LimbFK(NamedTuple):
    """Where a limb's foot is. ``foot_in_base (3,)`` [m] is the palm centre; ``palm_normal_in_base
    (3,)`` the unit palm normal (from palm into the gripper); ``joint_origins_in_base (4,3)`` [m]
    the yaw, pitch1, pitch2 and wrist axes' positions, for drawing."""

    foot_in_base: np.ndarray
    palm_normal_in_base: np.ndarray
    joint_origins_in_base: np.ndarray


def limb_forward(limb: LimbDescription, q: object) -> LimbFK:
    """Foot position and palm normal in the base frame B for joint angles ``q`` (4,) [rad].

    No limit check: FK of any angles is defined (the checks belong to IK and the controllers).
    """
    chain = limb_chain(limb, q)
    return LimbFK(chain.foot_in_base, chain.palm_normal_in_base, chain.origins_in_base)
