"""Joint torques from forces at the foot and from the limb's own weight (statics, J^T f)."""

from __future__ import annotations

import numpy as np

from robot._description import LimbDescription
from robot.kinematics._chain import LimbChain, limb_chain, point_jacobian


def limb_joint_torques(
    limb: LimbDescription,
    q: object,
    force_in_base: object,
    moment_in_base: object | None = None,
) -> np.ndarray:
    """``(4,)`` joint torques [N·m] the joints must apply so the foot pushes on the world with
    ``force_in_base`` [N, B] (and ``moment_in_base`` [N·m, B], optional): ``J^T f + Jw^T m``.

    Sign convention: torque is what each motor applies to its distal link. The world's reaction
    on the foot is the negative of ``force_in_base``.
    """
    return foot_torques_for_chain(limb_chain(limb, q), force_in_base, moment_in_base)


def foot_torques_for_chain(
    chain: LimbChain, force_in_base: object, moment_in_base: object | None = None
) -> np.ndarray:
    """:func:`limb_joint_torques` for an already computed chain (saves the FK in loops)."""
    force = np.asarray(force_in_base, dtype=float).reshape(3)
    tau = point_jacobian(chain, chain.foot_in_base).T @ force
    if moment_in_base is not None:
        tau = tau + chain.axes_in_base @ np.asarray(moment_in_base, dtype=float).reshape(3)
    return tau


# Lumped masses sit at: the pitch1 axis (shoulder), mid-thigh, mid-shank, the wrist axis, and
# half-way from the wrist axis to the palm (gripper). As weights of [o_pitch1, o_pitch2, o_wrist,
# foot] (all links are straight between the axes):
_MASS_POINT_WEIGHTS = np.array(
    [
        [1.0, 0.0, 0.0, 0.0],
        [0.5, 0.5, 0.0, 0.0],
        [0.0, 0.5, 0.5, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.5, 0.5],
    ]
)
_MASS_LAST_JOINT = (0, 1, 2, 2, 3)  # the last joint that moves each mass
# distal[j, k] = 1 if mass k moves with joint j
_DISTAL = np.array([[1.0 if last >= j else 0.0 for last in _MASS_LAST_JOINT] for j in range(4)])


def limb_mass_points(limb: LimbDescription, chain: LimbChain) -> tuple[np.ndarray, np.ndarray]:
    """``(5,)`` lumped masses [kg] and their ``(5,3)`` positions [m, B] (shoulder, thigh, shank,
    wrist servo, gripper)."""
    m = limb.masses
    masses = np.array([m.shoulder_kg, m.thigh_kg, m.shank_kg, m.wrist_kg, m.gripper_kg])
    points = np.vstack([chain.origins_in_base[1:], chain.foot_in_base])
    return masses, _MASS_POINT_WEIGHTS @ points


def limb_link_masses(
    limb: LimbDescription, chain: LimbChain
) -> list[tuple[float, np.ndarray, int]]:
    """Lumped masses of a limb as ``(mass_kg, position_in_base, last_joint_moving_it)``."""
    masses, points = limb_mass_points(limb, chain)
    return [
        (float(mass), point, last)
        for mass, point, last in zip(masses, points, _MASS_LAST_JOINT, strict=True)
    ]


def limb_com_in_base(limb: LimbDescription, q: object) -> np.ndarray:
    """Centre of mass of the whole limb [m, B] at joint angles ``q``."""
    parts = limb_link_masses(limb, limb_chain(limb, q))
    total = sum(mass for mass, _, _ in parts)
    return sum((mass * pos for mass, pos, _ in parts), np.zeros(3)) / total


def limb_gravity_torques(limb: LimbDescription, q: object, gravity_in_base: object) -> np.ndarray:
    """``(4,)`` joint torques [N·m] that hold the limb's own weight (base held fixed).

    ``gravity_in_base`` is the gravity acceleration [m/s^2] expressed in B.
    """
    return gravity_torques_for_chain(limb, limb_chain(limb, q), gravity_in_base)


def gravity_torques_for_chain(
    limb: LimbDescription, chain: LimbChain, gravity_in_base: object
) -> np.ndarray:
    """:func:`limb_gravity_torques` for an already computed chain."""
    g = np.asarray(gravity_in_base, dtype=float).reshape(3)
    masses, points = limb_mass_points(limb, chain)
    # the motors cancel gravity's moment about axis j of everything distal to joint j
    first_moments = _DISTAL @ (masses[:, None] * points)
    lever = (first_moments - (_DISTAL @ masses)[:, None] * chain.origins_in_base).T
    moment = np.array(
        [
            lever[1] * g[2] - lever[2] * g[1],
            lever[2] * g[0] - lever[0] * g[2],
            lever[0] * g[1] - lever[1] * g[0],
        ]
    )
    return -(chain.axes_in_base * moment.T).sum(axis=1)
