"""One limb's controller: inverse kinematics for foot targets and smooth joint paths to them.

There are four, one per limb, each with its own active path; the control loop samples all of
them every tick, so limbs move at the same time without waiting on each other.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot._description import LimbDescription, RobotDescription
from robot.control._trajectory import JointPath, plan_joint_path
from robot.errors import UnreachableError
from robot.kinematics import LimbFK, limb_forward, limb_inverse

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def joint_velocity_limits(
    description: RobotDescription, limb: LimbDescription, speed_fraction: float
) -> FloatArray:
    """Per joint (4,), ``speed_fraction`` of the servo's no-load speed at the joint [rad/s]."""
    limits = []
    for joint in limb.joints:
        rpm = description.servo_model(joint.model).no_load_speed_rpm
        limits.append(speed_fraction * rpm * 2.0 * np.pi / 60.0 / joint.reduction)
    return np.array(limits)


class LimbController:
    """IK, limit checks and joint paths of one limb (foot = palm centre, all in B).

    Parameters
    ----------
    limb : the limb's description.
    velocity_limit_rad_s, acceleration_limit_rad_s2 : (4,) per-joint limits of every path.
    """

    def __init__(
        self,
        limb: LimbDescription,
        velocity_limit_rad_s: ArrayLike,
        acceleration_limit_rad_s2: ArrayLike,
    ) -> None:
        self.limb = limb
        self.name = limb.name
        self.joint_names: tuple[str, ...] = limb.joint_names
        self.velocity_limit_rad_s = np.broadcast_to(
            np.asarray(velocity_limit_rad_s, dtype=float), (4,)
        ).copy()
        self.acceleration_limit_rad_s2 = np.broadcast_to(
            np.asarray(acceleration_limit_rad_s2, dtype=float), (4,)
        ).copy()
        if np.any(self.velocity_limit_rad_s <= 0) or np.any(self.acceleration_limit_rad_s2 <= 0):
            raise ValueError(f"{self.name}: joint velocity and acceleration limits must be > 0")

    def forward(self, q: ArrayLike) -> LimbFK:
        """Foot and palm normal in B at joint angles ``q`` (4,) [rad]."""
        return limb_forward(self.limb, q)

    def solve(self, foot_in_base: ArrayLike, normal_in_base: ArrayLike) -> FloatArray:
        """Joint angles (4,) [rad] for a foot target and surface normal in B.

        Raises ``UnreachableError`` (out of reach or past a joint limit).
        """
        return np.asarray(limb_inverse(self.limb, foot_in_base, normal_in_base), dtype=float)

    def solve_path(
        self, feet_in_base: FloatArray, normals_in_base: FloatArray, q_start: ArrayLike
    ) -> FloatArray:
        """IK at every sample of a foot path (M, 3) with its palm normals (M, 3) → (M, 4) [rad].

        The first row is ``q_start`` itself (the limb is there now). Raises ``UnreachableError``
        naming the sample, and refuses branch flips (a jump of more than 0.5 rad in any joint
        between neighbouring samples), which would swing the limb through the rock.
        """
        rows = [np.asarray(q_start, dtype=float)]
        for index in range(1, feet_in_base.shape[0]):
            try:
                q = self.solve(feet_in_base[index], normals_in_base[index])
            except UnreachableError as exc:
                fraction = index / max(feet_in_base.shape[0] - 1, 1)
                raise UnreachableError(f"{exc} ({100 * fraction:.0f}% along the path)") from exc
            jump = float(np.max(np.abs(q - rows[-1])))
            if jump > 0.5:
                raise UnreachableError(
                    f"{self.name}: the path needs the limb to flip configuration "
                    f"({jump:.2f} rad jump between samples)"
                )
            rows.append(q)
        return np.array(rows)

    def plan(self, waypoints_rad: FloatArray, min_duration_s: float = 0.0) -> JointPath:
        """Time joint waypoints (M, 4) within this limb's velocity and acceleration limits."""
        return plan_joint_path(
            waypoints_rad,
            self.velocity_limit_rad_s,
            self.acceleration_limit_rad_s2,
            min_duration_s=min_duration_s,
        )

    def within_limits(self, q: ArrayLike, margin_rad: float = 0.0) -> bool:
        """True if every joint of ``q`` (4,) is inside its limits less ``margin_rad``."""
        values = np.asarray(q, dtype=float)
        return bool(
            np.all(values >= self.limb.lower_rad + margin_rad)
            and np.all(values <= self.limb.upper_rad - margin_rad)
        )
