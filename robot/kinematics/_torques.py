"""Joint torques from forces at the foot and from the limb's own weight (statics, J^T f)."""

from __future__ import annotations

import math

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


def limb_link_masses(
    limb: LimbDescription, chain: LimbChain
) -> list[tuple[float, np.ndarray, int]]:
    """Lumped masses of a limb as ``(mass_kg, position_in_base, last_joint_moving_it)``."""
    m = limb.masses
    geo = limb.geometry
    t1, t2, t3 = chain.link_angles_rad.tolist()
    radial = chain.radial_in_base
    up = np.array([0.0, 0.0, 1.0])
    o_pitch1, o_pitch2, o_wrist = chain.origins_in_base[1:]
    thigh_mid = o_pitch1 + 0.5 * geo.thigh_m * (math.cos(t1) * radial + math.sin(t1) * up)
    shank_mid = o_pitch2 + 0.5 * geo.shank_m * (math.cos(t2) * radial + math.sin(t2) * up)
    gripper_mid = 0.5 * (o_wrist + chain.foot_in_base)
    return [
        (m.shoulder_kg, o_pitch1, 0),
        (m.thigh_kg, thigh_mid, 1),
        (m.shank_kg, shank_mid, 2),
        (m.wrist_kg, o_wrist, 2),
        (m.gripper_kg, gripper_mid, 3),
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
    parts = limb_link_masses(limb, chain)
    masses = np.array([mass for mass, _, _ in parts])
    weighted = masses[:, None] * np.array([pos for _, pos, _ in parts])
    last = np.array([k for _, _, k in parts])
    distal = (last[None, :] >= np.arange(4)[:, None]).astype(float)  # (4 joints, 5 masses)
    # the motors cancel gravity's moment about axis j of everything distal to joint j
    lever = distal @ weighted - (distal @ masses)[:, None] * chain.origins_in_base
    moment = lever[:, [1, 2, 0]] * g[[2, 0, 1]] - lever[:, [2, 0, 1]] * g[[1, 2, 0]]
    return -np.einsum("ij,ij->i", chain.axes_in_base, moment)
