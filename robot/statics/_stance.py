"""What holds the robot: foot forces and joint torques for a base pose and its gripping feet.

Quasi-static equilibrium of the whole robot: the terrain's reactions at the stance feet balance
gravity on the base and on every limb link. The system is under-determined with three or more
feet; the least-norm forces are returned (the internal squeeze is unknown without compliance).
With one or two feet (or collinear ones) point forces cannot balance the moments, and the grips'
moments join in, least-norm too, never about the palm normal (the passive palm yaw is free).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from robot._description import LIMB_NAMES, RobotDescription
from robot.errors import StaticsError, UnknownNameError, UnreachableError
from robot.kinematics import (
    foot_torques_for_chain,
    gravity_torques_for_chain,
    limb_chain,
    limb_inverse,
)
from robot.statics._com import robot_com_world

logger = logging.getLogger(__name__)

GRAVITY_WORLD = np.array([0.0, 0.0, -9.81])
"""Earth gravity in W [m/s^2] (architecture: W is z up)."""
_MOMENT_LENGTH_M = 0.1  # weights grip moments against forces in the least-norm fallback


class StanceSolution(NamedTuple):
    """Equilibrium of the robot on its stance feet.

    ``foot_forces_world``: force [N, W] the terrain applies on each stance foot (what its grip
    must hold). ``foot_moments_world``: moment [N·m, W] the grip applies (zero unless needed).
    ``joint_torques``: torque [N·m] each of the 16 joints applies to its distal link.
    ``joint_positions``: the ``(4,)`` joint angles [rad] used per limb. ``com_world`` [m, W],
    ``total_mass_kg``, and ``residual`` [N, N·m]: the norm of the unbalanced wrench, ~0 when the
    stance can hold the robot.
    """

    foot_forces_world: dict[str, np.ndarray]
    foot_moments_world: dict[str, np.ndarray]
    joint_torques: dict[str, float]
    joint_positions: dict[str, np.ndarray]
    com_world: np.ndarray
    total_mass_kg: float
    residual: float


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _check_pose(T_world_base: object) -> np.ndarray:
    T = np.asarray(T_world_base, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise StaticsError(f"T_world_base must be a finite 4x4 matrix, got shape {T.shape}")
    rotation = T[:3, :3]
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise StaticsError("T_world_base's rotation is not a proper rotation matrix")
    return T


def _check_names(names: object, what: str) -> None:
    for name in names:  # type: ignore[attr-defined]
        if name not in LIMB_NAMES:
            raise UnknownNameError(f"{what}: unknown limb {name!r}; valid: {list(LIMB_NAMES)}")


def solve_stance(
    description: RobotDescription,
    T_world_base: object,
    stance_feet_world: Mapping[str, object],
    gravity_world: object = GRAVITY_WORLD,
    *,
    joint_positions: Mapping[str, object] | None = None,
    stance_normals_world: Mapping[str, object] | None = None,
) -> StanceSolution:
    """Foot forces and joint torques that hold the robot at ``T_world_base`` (4x4, W <- B).

    ``stance_feet_world`` maps each gripping limb's name to its foot (palm centre) [m, W].
    Joint angles come from ``joint_positions`` (limb name -> (4,) rad) when given; otherwise a
    stance limb's are solved by IK (palm parallel to ``stance_normals_world[limb]``, default the
    base's z) and a swing limb takes its nominal stance. Raises ``StaticsError`` with no stance
    foot or a bad pose, ``UnreachableError`` when a stance foot is out of its limb's reach.
    """
    T = _check_pose(T_world_base)
    if not stance_feet_world:
        raise StaticsError("no stance foot: at least one gripping foot is needed to hold the robot")
    _check_names(stance_feet_world, "stance_feet_world")
    given_q = dict(joint_positions or {})
    _check_names(given_q, "joint_positions")
    normals = dict(stance_normals_world or {})
    g = np.asarray(gravity_world, dtype=float).reshape(3)
    rotation, origin = T[:3, :3], T[:3, 3]
    g_base = rotation.T @ g

    q_by_limb: dict[str, np.ndarray] = {}
    feet: dict[str, np.ndarray] = {}
    for limb in description.limbs:
        if limb.name in stance_feet_world:
            feet[limb.name] = np.asarray(stance_feet_world[limb.name], dtype=float).reshape(3)
        if limb.name in given_q:
            q_by_limb[limb.name] = np.asarray(given_q[limb.name], dtype=float).reshape(4)
        elif limb.name in feet:
            foot_base = rotation.T @ (feet[limb.name] - origin)
            normal_w = normals.get(limb.name)
            normal_base = (
                np.array([0.0, 0.0, 1.0])
                if normal_w is None
                else rotation.T @ np.asarray(normal_w, dtype=float).reshape(3)
            )
            try:
                q_by_limb[limb.name] = limb_inverse(limb, foot_base, normal_base)
            except UnreachableError as exc:
                raise UnreachableError(f"stance foot cannot be held: {exc}") from exc
        else:
            q_by_limb[limb.name] = limb.nominal_stance.as_array()

    chains = {limb.name: limb_chain(limb, q_by_limb[limb.name]) for limb in description.limbs}
    com, total_mass = robot_com_world(description, T, q_by_limb, chains=chains)
    names = list(feet)
    wrench = np.concatenate([-total_mass * g, np.zeros(3)])
    a_force = np.zeros((6, 3 * len(names)))
    for k, name in enumerate(names):
        a_force[:3, 3 * k : 3 * k + 3] = np.eye(3)
        a_force[3:, 3 * k : 3 * k + 3] = _skew(feet[name] - com)
    forces_flat, *_ = np.linalg.lstsq(a_force, wrench, rcond=None)
    residual = float(np.linalg.norm(a_force @ forces_flat - wrench))
    moments = {name: np.zeros(3) for name in names}
    if residual > 1e-6 * max(1.0, float(np.linalg.norm(wrench))):
        # point forces cannot balance: let the grips' moments (not about the palm normal) help
        bases = []
        for name in names:
            palm_normal = rotation @ chains[name].palm_normal_in_base
            _, _, vt = np.linalg.svd(palm_normal.reshape(1, 3))
            bases.append(vt[1:].T)  # (3,2) orthogonal to the palm normal
        a_moment = np.zeros((6, 2 * len(names)))
        for k, basis in enumerate(bases):
            a_moment[3:, 2 * k : 2 * k + 2] = basis * _MOMENT_LENGTH_M
        a_full = np.hstack([a_force, a_moment])
        solution, *_ = np.linalg.lstsq(a_full, wrench, rcond=None)
        forces_flat = solution[: 3 * len(names)]
        for k, name in enumerate(names):
            m = solution[3 * len(names) + 2 * k : 3 * len(names) + 2 * k + 2]
            moments[name] = bases[k] @ m * _MOMENT_LENGTH_M
        residual = float(np.linalg.norm(a_full @ solution - wrench))
    forces = {name: forces_flat[3 * k : 3 * k + 3].copy() for k, name in enumerate(names)}

    torques: dict[str, float] = {}
    for limb in description.limbs:
        chain = chains[limb.name]
        tau = gravity_torques_for_chain(limb, chain, g_base)
        if limb.name in forces:
            # the foot pushes on the terrain with minus the terrain's reaction
            tau = tau + foot_torques_for_chain(
                chain, -(rotation.T @ forces[limb.name]), -(rotation.T @ moments[limb.name])
            )
        for name, value in zip(limb.joint_names, tau.tolist(), strict=True):
            torques[name] = value
    if residual > 1e-6:
        logger.debug("stance %s cannot balance the robot: residual %.3g", names, residual)
    return StanceSolution(forces, moments, torques, q_by_limb, com, total_mass, residual)
