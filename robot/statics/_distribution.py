"""How the stance feet share the robot's weight: the split that loads the joints least.

Two splits, both relative to each joint's torque limit: the quadratic one (the sum of squared
relative loads; the default prediction, see :func:`split_loads_quadratic`) and the minimax one
below, which also bounds every grip's capacity (used when the quadratic split would break one).

Three or four grips hold the robot with more unknowns (a force and a moment per foot) than the
six equations of equilibrium; the split the statics return decides every torque prediction.
Least-norm forces ignore the joints and put ~20 N of up-slope shear on every foot, loading the
unreduced yaw joints; the real robot's joints and servos share the load so that no joint works
much harder than the others need to. This module takes the split that minimises the largest
joint load *relative to that joint's limit* (max |tau_j| / tau_limit_j over the stance joints), a
linear program (HiGHS through :func:`scipy.optimize.linprog`), subject to

- equilibrium of the whole robot (forces and moments about the centre of mass),
- each grip's capacity, in the palm frame (normal ``n`` out of the rock, tangents ``t1, t2``):
  pull ``-f.n <= F``, shear ``|f.t1|, |f.t2| <= F / sqrt(2)`` (the box inside the circle
  ``|f_t| <= F``), tilt moments ``|m.t1|, |m.t2| <= M / sqrt(2)``, and no moment about the
  palm normal (the palm's yaw is passive); compression ``f.n <= 10 F`` (rock takes it).
  ``F`` and ``M`` are the gripper's rated 150 N / 10 N·m at best (paper), less on poor rock.

A second program keeps that optimum (within 1e-6) and minimises the sum of the stance joints'
relative loads, so joints that do not set the maximum are not loaded for nothing and the answer
is unique in practice. When no split within the capacities balances the robot, the capacities
are dropped (``within_capacity`` false: the grips would slip); when not even that balances (one
or two collinear feet that cannot take the moment), the caller falls back to least squares.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

COMPRESSION_FACTOR = 10.0
"""The rock takes compression up to this many times the grip's pull capacity."""
_RATIO_SLACK = 1e-6


@dataclass(frozen=True)
class FootLoadModel:
    """One stance foot, linearised for the program.

    ``position_world (3,)`` [m] and ``palm_normal_world (3,)`` (out of the rock);
    ``gravity_torques (4,)`` [N·m] of the limb's own weight; ``torque_map (4, 6)``: the joint
    torques [N·m] per unit terrain force [N] and moment [N·m] on the foot (W), so that the
    limb's torques are ``gravity_torques + torque_map @ [f; m]``; ``limits_nm (4,)`` the joints'
    torque limits; ``capacity_n`` and ``capacity_nm`` the grip's rated pull and moment.
    """

    position_world: FloatArray
    palm_normal_world: FloatArray
    gravity_torques: FloatArray
    torque_map: FloatArray
    limits_nm: FloatArray
    capacity_n: float
    capacity_nm: float


@dataclass(frozen=True)
class LoadSplit:
    """The chosen split: terrain force [N, W] and moment [N·m, W] per foot, by input order."""

    forces_world: list[FloatArray]
    moments_world: list[FloatArray]
    load_ratio: float
    within_capacity: bool


def _tangents(normal: FloatArray) -> tuple[FloatArray, FloatArray]:
    n = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def split_loads(
    feet: Sequence[FootLoadModel],
    com_world: FloatArray,
    weight_world: FloatArray,
    *,
    use_capacity: bool = True,
) -> LoadSplit | None:
    """The torque-aware split of ``weight_world`` [N, W, the robot's weight m g] over ``feet``.

    Returns None when no split balances the robot (the caller falls back to least squares).
    With ``use_capacity`` the grips' capacities bound the split; if that is infeasible the
    split is searched again without them and ``within_capacity`` is false.
    """
    n = len(feet)
    if n == 0:
        return None
    n_x = 6 * n + 1  # f_k, m_k per foot, then t
    t_col = 6 * n
    # equilibrium: sum f = -weight; sum (p - c) x f + m = 0; m.n = 0 per foot
    a_eq = np.zeros((6 + n, n_x))
    b_eq = np.zeros(6 + n)
    b_eq[:3] = -np.asarray(weight_world, dtype=float)
    for k, foot in enumerate(feet):
        a_eq[:3, 6 * k : 6 * k + 3] = np.eye(3)
        a_eq[3:6, 6 * k : 6 * k + 3] = _skew(foot.position_world - com_world)
        a_eq[3:6, 6 * k + 3 : 6 * k + 6] = np.eye(3)
        a_eq[6 + k, 6 * k + 3 : 6 * k + 6] = foot.palm_normal_world
    rows: list[FloatArray] = []
    rhs: list[float] = []
    ratio_rows: list[FloatArray] = []  # tau_j / L_j = const + row @ x, for stage 2
    ratio_consts: list[float] = []
    for k, foot in enumerate(feet):
        for j in range(4):
            limit = float(foot.limits_nm[j])
            row = np.zeros(n_x)
            row[6 * k : 6 * k + 6] = foot.torque_map[j] / limit
            const = float(foot.gravity_torques[j]) / limit
            ratio_rows.append(row)
            ratio_consts.append(const)
            up = row.copy()
            up[t_col] = -1.0
            rows.append(up)
            rhs.append(-const)  # const + row x <= t
            down = -row
            down[t_col] = -1.0
            rows.append(down)
            rhs.append(const)  # -(const + row x) <= t
    cap_rows: list[FloatArray] = []
    cap_rhs: list[float] = []
    for k, foot in enumerate(feet):
        normal = foot.palm_normal_world / np.linalg.norm(foot.palm_normal_world)
        t1, t2 = _tangents(normal)
        shear = foot.capacity_n / math.sqrt(2.0)
        tilt = foot.capacity_nm / math.sqrt(2.0)
        for direction, bound, offset in (
            (-normal, foot.capacity_n, 0),  # pull: -f.n <= F
            (normal, COMPRESSION_FACTOR * foot.capacity_n, 0),
            (t1, shear, 0), (-t1, shear, 0), (t2, shear, 0), (-t2, shear, 0),
            (t1, tilt, 3), (-t1, tilt, 3), (t2, tilt, 3), (-t2, tilt, 3),
        ):
            row = np.zeros(n_x)
            row[6 * k + offset : 6 * k + offset + 3] = direction
            cap_rows.append(row)
            cap_rhs.append(float(bound))
    bounds = [(None, None)] * (6 * n) + [(0.0, None)]
    cost = np.zeros(n_x)
    cost[t_col] = 1.0
    within = use_capacity
    for attempt in ((True, False) if use_capacity else (False,)):
        a_ub = np.array(rows + (cap_rows if attempt else []))
        b_ub = np.array(rhs + (cap_rhs if attempt else []))
        first = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds,
                        method="highs")
        if first.status == 0:
            within = attempt
            break
        logger.debug("no split %s capacities: %s", "within" if attempt else "without",
                     first.message)
    else:
        return None
    best = float(first.x[t_col])
    # stage 2: keep the optimum, spread the rest: minimise the sum of |tau_j| / L_j
    m_rows = len(ratio_rows)
    n_y = n_x + m_rows
    a2: list[FloatArray] = []
    b2: list[float] = []
    for row, rhs_value in zip(a_ub, b_ub, strict=True):
        a2.append(np.concatenate([row, np.zeros(m_rows)]))
        b2.append(float(rhs_value))
    for i, (row, const) in enumerate(zip(ratio_rows, ratio_consts, strict=True)):
        for sign in (1.0, -1.0):
            r = np.zeros(n_y)
            r[:n_x] = sign * row
            r[n_x + i] = -1.0
            a2.append(r)
            b2.append(-sign * const)
    cap_t = np.zeros(n_y)
    cap_t[t_col] = 1.0
    a2.append(cap_t)
    b2.append(best * (1.0 + _RATIO_SLACK) + _RATIO_SLACK)
    cost2 = np.concatenate([np.zeros(n_x), np.ones(m_rows)])
    a_eq2 = np.hstack([a_eq, np.zeros((a_eq.shape[0], m_rows))])
    second = linprog(cost2, A_ub=np.array(a2), b_ub=np.array(b2), A_eq=a_eq2, b_eq=b_eq,
                     bounds=bounds + [(0.0, None)] * m_rows, method="highs")
    x = second.x[:n_x] if second.status == 0 else first.x
    forces = [x[6 * k : 6 * k + 3].copy() for k in range(n)]
    moments = [x[6 * k + 3 : 6 * k + 6].copy() for k in range(n)]
    return LoadSplit(forces, moments, best, within)


def _equilibrium(
    feet: Sequence[FootLoadModel], com_world: FloatArray, weight_world: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``E x = b``: force and moment balance about the centre of mass, no palm-yaw moment."""
    n = len(feet)
    a_eq = np.zeros((6 + n, 6 * n))
    b_eq = np.zeros(6 + n)
    b_eq[:3] = -np.asarray(weight_world, dtype=float)
    for k, foot in enumerate(feet):
        a_eq[:3, 6 * k : 6 * k + 3] = np.eye(3)
        a_eq[3:6, 6 * k : 6 * k + 3] = _skew(foot.position_world - com_world)
        a_eq[3:6, 6 * k + 3 : 6 * k + 6] = np.eye(3)
        a_eq[6 + k, 6 * k + 3 : 6 * k + 6] = foot.palm_normal_world
    return a_eq, b_eq


def _within_capacity(foot: FootLoadModel, force: FloatArray, moment: FloatArray) -> bool:
    normal = foot.palm_normal_world / np.linalg.norm(foot.palm_normal_world)
    t1, t2 = _tangents(normal)
    tol = 1e-6
    shear = foot.capacity_n / math.sqrt(2.0) + tol
    tilt = foot.capacity_nm / math.sqrt(2.0) + tol
    return bool(
        -float(force @ normal) <= foot.capacity_n + tol
        and float(force @ normal) <= COMPRESSION_FACTOR * foot.capacity_n + tol
        and abs(float(force @ t1)) <= shear and abs(float(force @ t2)) <= shear
        and abs(float(moment @ t1)) <= tilt and abs(float(moment @ t2)) <= tilt
    )


def split_loads_quadratic(
    feet: Sequence[FootLoadModel],
    com_world: FloatArray,
    weight_world: FloatArray,
    *,
    regularisation: float = 1e-6,
) -> LoadSplit | None:
    """The split minimising ``sum_j (tau_j / limit_j)^2`` over the stance joints (equilibrium
    as equality constraints, solved in closed form from the KKT system, ~0.1 ms).

    A compliant closed chain with no pre-stress settles where ``sum tau_j^2 / k_j`` is least
    (``k_j`` the joint's stiffness); servo stiffness grows with the reducer much as the torque
    limit does, so this is the prediction nearest to what the servos then carry. Returns None
    when the robot cannot be balanced or the split breaks a grip's capacity (the caller then
    takes the linear program, which bounds the capacities).
    """
    n = len(feet)
    if n == 0:
        return None
    a_eq, b_eq = _equilibrium(feet, com_world, weight_world)
    rows = []
    consts = []
    for k, foot in enumerate(feet):
        for j in range(4):
            row = np.zeros(6 * n)
            row[6 * k : 6 * k + 6] = foot.torque_map[j] / foot.limits_nm[j]
            rows.append(row)
            consts.append(float(foot.gravity_torques[j] / foot.limits_nm[j]))
    a = np.array(rows)
    g = np.array(consts)
    hessian = a.T @ a + regularisation * np.eye(6 * n)
    kkt = np.block([[hessian, a_eq.T], [a_eq, np.zeros((a_eq.shape[0], a_eq.shape[0]))]])
    rhs = np.concatenate([-a.T @ g, b_eq])
    solution, *_ = np.linalg.lstsq(kkt, rhs, rcond=None)
    x = solution[: 6 * n]
    if float(np.linalg.norm(a_eq @ x - b_eq)) > 1e-6 * max(1.0, float(np.linalg.norm(b_eq))):
        return None
    forces = [x[6 * k : 6 * k + 3].copy() for k in range(n)]
    moments = [x[6 * k + 3 : 6 * k + 6].copy() for k in range(n)]
    if not all(_within_capacity(f, fo, mo) for f, fo, mo in zip(feet, forces, moments,
                                                                  strict=True)):
        return None
    ratio = float(np.max(np.abs(a @ x + g)))
    return LoadSplit(forces, moments, ratio, True)


def grip_capacities(
    names: Sequence[str],
    default_n: float,
    default_nm: float,
    capacity: Mapping[str, tuple[float, float]] | None,
) -> dict[str, tuple[float, float]]:
    """Each stance foot's (pull [N], moment [N·m]) capacity: ``capacity[name]`` or the default."""
    given = dict(capacity or {})
    out = {}
    for name in names:
        force, moment = given.get(name, (default_n, default_nm))
        if not (math.isfinite(force) and math.isfinite(moment) and force >= 0 and moment >= 0):
            raise ValueError(
                f"{name}: grip capacity must be finite and >= 0, got {force} N, {moment} N·m"
            )
        out[name] = (float(force), float(moment))
    return out
