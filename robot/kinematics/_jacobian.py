"""The foot Jacobian: how the palm centre moves in B per joint, and how the palm turns."""

from __future__ import annotations

import numpy as np

from robot._description import LimbDescription
from robot.kinematics._chain import limb_chain, point_jacobian


def limb_jacobian(limb: LimbDescription, q: object) -> np.ndarray:
    """``(3,4)`` d(foot_in_base)/dq [m/rad] at joint angles ``q`` [rad] (analytic)."""
    chain = limb_chain(limb, q)
    return point_jacobian(chain, chain.foot_in_base)


def limb_angular_jacobian(limb: LimbDescription, q: object) -> np.ndarray:
    """``(3,4)`` palm angular velocity in B per joint rate [(rad/s)/(rad/s)]: the joint axes."""
    return limb_chain(limb, q).axes_in_base.T.copy()
