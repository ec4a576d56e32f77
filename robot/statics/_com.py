"""Where the robot's mass is: the centre of mass of base + limbs for a pose and joint angles."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from robot._description import RobotDescription
from robot.kinematics import LimbChain, limb_chain, limb_mass_points


def robot_com_world(
    description: RobotDescription,
    T_world_base: np.ndarray,
    joint_positions: Mapping[str, np.ndarray],
    *,
    chains: Mapping[str, LimbChain] | None = None,
) -> tuple[np.ndarray, float]:
    """Centre of mass [m, W] and total mass [kg] of the robot.

    ``joint_positions`` maps every limb name to its ``(4,)`` joint angles [rad]; ``chains``
    (limb name -> :class:`LimbChain`) may pass already computed FK instead.
    """
    rotation, origin = T_world_base[:3, :3], T_world_base[:3, 3]
    weighted = description.base.mass_kg * np.asarray(description.base.com_in_base_m, dtype=float)
    total = description.base.mass_kg
    for limb in description.limbs:
        chain = chains[limb.name] if chains else limb_chain(limb, joint_positions[limb.name])
        masses, points = limb_mass_points(limb, chain)
        weighted = weighted + masses @ points
        total += float(masses.sum())
    return rotation @ (weighted / total) + origin, total
