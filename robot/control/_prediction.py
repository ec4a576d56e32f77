"""Predictions the safety checks need: joint torques and stability of a stance (via statics).

A stance is the set of limbs whose grippers hold. For a base pose and joint angles it gives
the joint torques that hold the robot (the torque-aware split of :mod:`robot.statics`, the one
force distribution every torque margin, overload prediction and refusal rests on) and the
tumble stability margin of the holding feet; both before anything moves.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Collection, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot._description import RobotDescription
from robot.control import safety
from robot.control._grip_stability import grip_stability_margin
from robot.errors import StaticsError
from robot.kinematics import LimbChain, limb_chain, limb_forward, limb_gravity_torques
from robot.statics import robot_com_world, solve_stance, tumble_stability_margin

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class StancePredictor:
    """Torques and stability of the robot for a base pose, joint angles and holding limbs.

    ``gravity_world`` [m/s², W] is the direction the model (or the IMU) gives.
    ``grip_capacity_fraction`` is the share of a grip's rated holding force and moment the
    stability margin may count on (the paper's grippers slipped while the base moved).
    """

    def __init__(
        self,
        description: RobotDescription,
        gravity_world: ArrayLike,
        grip_capacity_fraction: float = 0.5,
    ) -> None:
        if not 0.0 <= grip_capacity_fraction <= 1.0:
            raise ValueError(
                f"grip_capacity_fraction must be in [0, 1], got {grip_capacity_fraction}"
            )
        self.description = description
        self.gravity_world = np.asarray(gravity_world, dtype=float).reshape(3)
        self.holding_force_n = grip_capacity_fraction * description.gripper.holding_force_n
        self.holding_moment_nm = grip_capacity_fraction * description.gripper.holding_moment_nm
        self.torque_limits_nm: dict[str, float] = {
            name: description.stall_torque_joint_nm(name) for name in description.joint_names
        }

    def feet_world(
        self, T_world_base: FloatArray, q_by_limb: Mapping[str, FloatArray], limbs: Collection[str]
    ) -> dict[str, FloatArray]:
        """Feet [m, W] of ``limbs`` at joint angles ``q_by_limb`` (limb → (4,) rad)."""
        rotation, origin = T_world_base[:3, :3], T_world_base[:3, 3]
        return {
            limb: rotation @ limb_forward(self.description.limb(limb), q_by_limb[limb]).foot_in_base
            + origin
            for limb in limbs
        }

    def margin_m(
        self,
        T_world_base: FloatArray,
        q_by_limb: Mapping[str, FloatArray],
        stance: Collection[str],
        *,
        chains: Mapping[str, LimbChain] | None = None,
    ) -> float:
        """Gripping tumble stability margin [m] of the ``stance`` feet (see ``_grip_stability``).

        NaN with fewer than three feet. ``chains`` (limb -> FK at ``q_by_limb``) may pass what
        the caller already computed: the estimator does, 200 times a second. Either way each
        limb's FK is computed once, for its foot and for the centre of mass.
        """
        if len(stance) < 3:
            return math.nan
        if chains is None:
            chains = {limb.name: limb_chain(limb, q_by_limb[limb.name])
                      for limb in self.description.limbs}
        rotation, origin = T_world_base[:3, :3], T_world_base[:3, 3]
        feet = {limb: rotation @ chains[limb].foot_in_base + origin for limb in sorted(stance)}
        com, mass = robot_com_world(self.description, T_world_base, q_by_limb, chains=chains)
        return grip_stability_margin(
            np.array(list(feet.values())),
            com,
            mass,
            gravity_world=self.gravity_world,
            outward_world=T_world_base[:3, 2],
            holding_force_n=self.holding_force_n,
            holding_moment_nm=self.holding_moment_nm,
        )

    def tumble_margin_m(
        self,
        T_world_base: FloatArray,
        q_by_limb: Mapping[str, FloatArray],
        stance: Collection[str],
    ) -> float:
        """Plain tumble stability margin [m] (no grip counted, statics); NaN below three feet."""
        if len(stance) < 3:
            return math.nan
        feet = self.feet_world(T_world_base, q_by_limb, sorted(stance))
        com, _ = robot_com_world(self.description, T_world_base, q_by_limb)
        try:
            return float(tumble_stability_margin(np.array(list(feet.values())), com,
                                                 self.gravity_world))
        except StaticsError as exc:
            logger.debug("no stability margin: %s", exc)
            return math.nan

    def torques_nm(
        self,
        T_world_base: FloatArray,
        q_by_limb: Mapping[str, FloatArray],
        stance: Collection[str],
    ) -> dict[str, float]:
        """Joint torques [N·m] of all 16 joints while ``stance`` holds the robot.

        Without any holding foot, only each limb's own weight is counted.
        """
        if stance:
            feet = self.feet_world(T_world_base, q_by_limb, sorted(stance))
            solution = solve_stance(
                self.description,
                T_world_base,
                feet,
                self.gravity_world,
                joint_positions={limb: np.asarray(q) for limb, q in q_by_limb.items()},
                distribution="torque",
            )
            return dict(solution.joint_torques)
        gravity_base = T_world_base[:3, :3].T @ self.gravity_world
        torques: dict[str, float] = {}
        for limb in self.description.limbs:
            tau = limb_gravity_torques(limb, q_by_limb[limb.name], gravity_base)
            torques.update(zip(limb.joint_names, tau.tolist(), strict=True))
        return torques

    def margins_nm(self, torques_nm: Mapping[str, float]) -> dict[str, float]:
        """``limit - |τ|`` [N·m] per joint in ``torques_nm``."""
        return safety.torque_margins_nm(torques_nm, self.torque_limits_nm)
