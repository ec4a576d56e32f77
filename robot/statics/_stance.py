"""What holds the robot: foot forces and joint torques for a base pose and its gripping feet.

Quasi-static equilibrium of the whole robot: the terrain's reactions at the stance feet balance
gravity on the base and on every limb link. The system is under-determined with three or more
feet. ``distribution="torque"`` returns the split that loads the joints least relative to their
limits (the least sum of squared ``tau_j / limit_j``, closed form), within each grip's capacity
(else the minimax linear program that bounds them; :mod:`robot.statics._distribution`): the one
prediction of foot forces the control's torque margins, overload predictions and refusals rest
on. ``"minimax"`` is the linear program alone (the largest ``tau_j / limit_j``, ~3 ms). The
default ``"least_norm"`` keeps the old least-norm forces (grip moments only when point forces
cannot balance, never about the palm normal: the passive palm yaw is free), cheap enough for
the simulated world's 5 ms physics tick; it is also the fallback when no split balances the
robot.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Literal, NamedTuple

import numpy as np

from robot._description import LIMB_NAMES, RobotDescription
from robot.errors import StaticsError, UnknownNameError, UnreachableError
from robot.kinematics import (
    LimbChain,
    foot_torques_for_chain,
    gravity_torques_for_chain,
    limb_chain,
    limb_inverse,
)
from robot.statics._com import robot_com_world
from robot.statics._distribution import (
    FootLoadModel,
    grip_capacities,
    split_loads,
    split_loads_quadratic,
)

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
    stance can hold the robot. ``load_ratio``: the largest ``|tau_j| / limit_j`` over the stance
    joints (limit: the joint's stall torque) of the torque-aware split (NaN for least-norm);
    ``within_capacity``: whether every foot's force and moment is within its grip's capacity.
    """

    foot_forces_world: dict[str, np.ndarray]
    foot_moments_world: dict[str, np.ndarray]
    joint_torques: dict[str, float]
    joint_positions: dict[str, np.ndarray]
    com_world: np.ndarray
    total_mass_kg: float
    residual: float
    load_ratio: float = math.nan
    within_capacity: bool = True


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
    distribution: Literal["torque", "minimax", "least_norm"] = "least_norm",
    grip_capacity: Mapping[str, tuple[float, float]] | None = None,
) -> StanceSolution:
    """Foot forces and joint torques that hold the robot at ``T_world_base`` (4x4, W <- B).

    ``stance_feet_world`` maps each gripping limb's name to its foot (palm centre) [m, W].
    Joint angles come from ``joint_positions`` (limb name -> (4,) rad) when given; otherwise a
    stance limb's are solved by IK (palm parallel to ``stance_normals_world[limb]``, default the
    base's z) and a swing limb takes its nominal stance. Raises ``StaticsError`` with no stance
    foot or a bad pose, ``UnreachableError`` when a stance foot is out of its limb's reach.
    ``distribution`` picks the split (see the module docstring); ``grip_capacity`` maps a limb
    to its grip's (pull [N], moment [N·m]) capacity, default the gripper's rated
    ``holding_force_n`` / ``holding_moment_nm``.
    """
    if distribution not in ("torque", "minimax", "least_norm"):
        raise StaticsError(
            f"distribution must be 'torque', 'minimax' or 'least_norm', got {distribution!r}"
        )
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
    if distribution in ("torque", "minimax"):
        split = _torque_split(description, names=names, feet=feet, chains=chains,
                              rotation=rotation, com=com, weight_world=total_mass * g,
                              g_base=g_base, grip_capacity=grip_capacity,
                              quadratic=distribution == "torque")
        if split is not None:
            forces_t, moments_t, ratio, within = split
            torques_t = _joint_torques(description, chains=chains, g_base=g_base,
                                       rotation=rotation, forces=forces_t, moments=moments_t)
            return StanceSolution(forces_t, moments_t, torques_t, q_by_limb, com, total_mass,
                                  0.0, ratio, within)
        logger.debug("no torque-aware split balances %s: least squares", names)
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
    torques = _joint_torques(description, chains=chains, g_base=g_base, rotation=rotation,
                             forces=forces, moments=moments)
    if residual > 1e-6:
        logger.debug("stance %s cannot balance the robot: residual %.3g", names, residual)
    capacity = grip_capacities(names, description.gripper.holding_force_n,
                               description.gripper.holding_moment_nm, grip_capacity)
    within = all(
        float(np.linalg.norm(forces[n])) <= capacity[n][0]
        and float(np.linalg.norm(moments[n])) <= capacity[n][1]
        for n in names
    )
    return StanceSolution(forces, moments, torques, q_by_limb, com, total_mass, residual,
                          math.nan, within)


def _joint_torques(
    description: RobotDescription,
    *,
    chains: Mapping[str, LimbChain],
    g_base: np.ndarray,
    rotation: np.ndarray,
    forces: Mapping[str, np.ndarray],
    moments: Mapping[str, np.ndarray],
) -> dict[str, float]:
    """All 16 joint torques [N·m]: each limb's weight, plus its foot's load if it stands."""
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
    return torques


_UNIT = np.eye(3)


def _torque_split(
    description: RobotDescription,
    *,
    names: list[str],
    feet: Mapping[str, np.ndarray],
    chains: Mapping[str, LimbChain],
    rotation: np.ndarray,
    com: np.ndarray,
    weight_world: np.ndarray,
    g_base: np.ndarray,
    grip_capacity: Mapping[str, tuple[float, float]] | None,
    quadratic: bool,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], float, bool] | None:
    """The torque-aware split over the stance feet, or None when none balances the robot."""
    capacity = grip_capacities(names, description.gripper.holding_force_n,
                               description.gripper.holding_moment_nm, grip_capacity)
    models = []
    for name in names:
        limb = description.limb(name)
        chain = chains[name]
        torque_map = np.zeros((4, 6))
        for i in range(3):  # linear in the load: one column per unit force / moment (B)
            torque_map[:, i] = -foot_torques_for_chain(chain, _UNIT[i], np.zeros(3))
            torque_map[:, 3 + i] = -foot_torques_for_chain(chain, np.zeros(3), _UNIT[i])
        torque_map = np.hstack([torque_map[:, :3] @ rotation.T, torque_map[:, 3:] @ rotation.T])
        models.append(FootLoadModel(
            position_world=feet[name],
            palm_normal_world=rotation @ chain.palm_normal_in_base,
            gravity_torques=gravity_torques_for_chain(limb, chain, g_base),
            torque_map=torque_map,
            limits_nm=np.array([description.stall_torque_joint_nm(j) for j in limb.joint_names]),
            capacity_n=capacity[name][0],
            capacity_nm=capacity[name][1],
        ))
    split = split_loads_quadratic(models, com, weight_world) if quadratic else None
    if split is None:
        split = split_loads(models, com, weight_world)
    if split is None:
        return None
    forces = dict(zip(names, split.forces_world, strict=True))
    moments = dict(zip(names, split.moments_world, strict=True))
    return forces, moments, split.load_ratio, split.within_capacity
