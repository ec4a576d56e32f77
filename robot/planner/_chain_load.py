"""How the robot's own model says its grips share the load: a compliant closed chain.

A position-mode servo with no integral gain is a spring about its goal
(``robot.control._high_level.joint_compliance_rad_per_nm``: the P gain the robot configured,
the stall torque and the reducer), so the stance limbs do not share the weight the way a
least-norm (or any rigid) statics solution says: a limb that gripped last carries only what
the base's later sag puts on it, an old one what every earlier release and base move loaded it
with. The robot can predict that sharing from what it knows: its goals (what it commanded),
its joint angles and base pose (the estimate), where its feet gripped (forward kinematics at
the estimate), its links' masses and the joint stiffness it configured.

The model: the gripped feet are held by the rock as stiff springs (``grip_stiffness_n_m`` on
the palm centre, ``grip_tilt_nm_rad`` on the palm normal; no moment about the normal, the palm
yaw is passive). The base pose and the stance limbs' angles settle where the potential energy
(joint springs about their goals, grip springs, gravity on every mass) is least: Gauss-Newton
over the six base coordinates and four angles per stance limb, each step re-evaluating
gravity, a trust region keeping each step small. A joint asked for more than its servo's
stall torque yields (its spring is clipped there). Free limbs hang at the angles given (the
sag feed-forward puts a swinging foot where it was sent), adding only their weight.

The rock's stiffness is not something the robot measures; the prediction depends little on
it as long as the grips are much stiffer than the limbs (the values are a stated assumption).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot._description import LimbDescription, RobotDescription
from robot.kinematics import (
    LimbChain,
    gravity_torques_for_chain,
    limb_chain,
    limb_mass_points,
    point_jacobian,
)

FloatArray = NDArray[np.float64]

GRIP_STIFFNESS_N_M = 1.0e5
"""Assumed stiffness [N/m] of a grip's hold on the palm centre (much stiffer than a limb)."""
GRIP_TILT_NM_RAD = 100.0
"""Assumed stiffness [N·m/rad] of a grip against tilting its palm normal."""
_MAX_STEP_M = 0.005
_MAX_STEP_RAD = 0.05


def _skew(v: NDArray[np.floating]) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rotation(w: NDArray[np.floating]) -> FloatArray:
    """Rotation matrix of the rotation vector ``w`` [rad] (Rodrigues)."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3) + _skew(w)
    k = _skew(w / angle)
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


@dataclass(frozen=True)
class GripLoads:
    """The predicted settled chain.

    ``T_world_base`` (4, 4); ``q`` per limb (4,) [rad] (deflection included); ``foot_forces``
    and ``tilt_moments`` [N, N·m, W] the rock applies on each stance foot (the tilting part:
    none about the palm normal); ``converged`` whether the last step was below the tolerance.
    """

    T_world_base: FloatArray
    q: dict[str, FloatArray]
    foot_forces: dict[str, FloatArray]
    tilt_moments: dict[str, FloatArray]
    converged: bool

    def load_n(self, limb: str) -> float:
        """The norm of the force [N] on ``limb``'s grip."""
        return float(np.linalg.norm(self.foot_forces[limb]))

    def tilt_nm(self, limb: str) -> float:
        """The norm of the tilting moment [N·m] on ``limb``'s grip."""
        return float(np.linalg.norm(self.tilt_moments[limb]))


class ChainLoadModel:
    """Predicts grip loads of a stance from the robot's own model (module docstring).

    Parameters
    ----------
    description : the robot (links, masses, stall torques, reducers).
    compliance_rad_per_nm : each joint's compliance [rad/(N·m)] as the robot configured it.
    gravity_world : (3,) [m/s², W].
    """

    def __init__(
        self,
        description: RobotDescription,
        compliance_rad_per_nm: Mapping[str, float],
        gravity_world: FloatArray,
        *,
        grip_stiffness_n_m: float = GRIP_STIFFNESS_N_M,
        grip_tilt_nm_rad: float = GRIP_TILT_NM_RAD,
        max_iterations: int = 20,
        tolerance: float = 1e-6,
    ) -> None:
        self.description = description
        self.gravity_world = np.asarray(gravity_world, dtype=float).reshape(3)
        self.k_t = float(grip_stiffness_n_m)
        self.k_r = float(grip_tilt_nm_rad)
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self._limbs: dict[str, LimbDescription] = {limb.name: limb for limb in description.limbs}
        self._stiffness = {
            limb.name: np.array([1.0 / compliance_rad_per_nm[j] for j in limb.joint_names])
            for limb in description.limbs
        }
        self._limit = {
            limb.name: np.array([description.stall_torque_joint_nm(j)
                                 for j in limb.joint_names])
            for limb in description.limbs
        }

    def feet_world(
        self, T_world_base: FloatArray, q_by_limb: Mapping[str, FloatArray], limbs: list[str]
    ) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Foot (3,) and palm normal (3,) in W of ``limbs`` by forward kinematics."""
        R, o = T_world_base[:3, :3], T_world_base[:3, 3]
        feet = {}
        for name in limbs:
            chain = limb_chain(self._limbs[name], np.asarray(q_by_limb[name], dtype=float))
            feet[name] = (R @ chain.foot_in_base + o, R @ chain.palm_normal_in_base)
        return feet

    def settle(
        self,
        T_world_base: FloatArray,
        goals: Mapping[str, FloatArray],
        anchors: Mapping[str, tuple[FloatArray, FloatArray]],
        q_now: Mapping[str, FloatArray],
    ) -> GripLoads:
        """Settle the stance limbs ``anchors`` (foot (3,), palm normal (3,) in W each) with
        their joints springing about ``goals`` (4,) [rad]; every other limb hangs at
        ``q_now`` (4,) [rad]. ``T_world_base`` and ``q_now`` warm-start the solve."""
        stance = [name for name in self._limbs if name in anchors]
        if not stance:
            raise ValueError("a stance needs at least one grip to settle on")
        T = np.array(T_world_base, dtype=float)
        q = {name: np.asarray(q_now[name], dtype=float).copy() for name in self._limbs}
        chains: dict[str, LimbChain] = {n: limb_chain(self._limbs[n], q[n]) for n in self._limbs}
        n = 6 + 4 * len(stance)
        base = self.description.base
        base_mass = float(base.mass_kg)
        base_com = np.asarray(base.com_in_base_m, dtype=float)
        forces: dict[str, FloatArray] = {}
        tilts: dict[str, FloatArray] = {}
        step = math.inf
        for _ in range(self.max_iterations):
            R, o = T[:3, :3], T[:3, 3]
            g_base = R.T @ self.gravity_world
            H = np.zeros((n, n))
            grad = np.zeros(n)
            rows = []
            for k, name in enumerate(stance):
                limb, b = self._limbs[name], 6 + 4 * k
                chain = limb_chain(limb, q[name])
                chains[name] = chain
                foot_b, normal_b = chain.foot_in_base, chain.palm_normal_in_base
                jf = point_jacobian(chain, foot_b)
                ax = chain.axes_in_base  # (4, 3); d normal / dq = axis x normal, (3, 4)
                jn = np.stack([ax[:, 1] * normal_b[2] - ax[:, 2] * normal_b[1],
                               ax[:, 2] * normal_b[0] - ax[:, 0] * normal_b[2],
                               ax[:, 0] * normal_b[1] - ax[:, 1] * normal_b[0]])
                anchor, normal = anchors[name]
                a_t = np.zeros((3, n))
                a_t[:, 0:3] = np.eye(3)
                a_t[:, 3:6] = -_skew(R @ foot_b)
                a_t[:, b:b + 4] = R @ jf
                r_t = R @ foot_b + o - np.asarray(anchor, dtype=float)
                a_n = np.zeros((3, n))
                a_n[:, 3:6] = -_skew(R @ normal_b)
                a_n[:, b:b + 4] = R @ jn
                r_n = R @ normal_b - np.asarray(normal, dtype=float)
                rows.append((a_t, r_t, a_n, r_n))
                H += self.k_t * (a_t.T @ a_t) + self.k_r * (a_n.T @ a_n)
                grad += self.k_t * (a_t.T @ r_t) + self.k_r * (a_n.T @ r_n)
                stiffness, limit = self._stiffness[name], self._limit[name]
                d = q[name] - np.asarray(goals[name], dtype=float)
                spring = stiffness * d
                yielded = np.abs(spring) > limit
                grad[b:b + 4] += np.where(yielded, np.sign(d) * limit, spring)
                H[b:b + 4, b:b + 4] += np.diag(
                    np.where(yielded, 0.01 * stiffness, stiffness) + 1e-6)
                grad[b:b + 4] += gravity_torques_for_chain(limb, chain, g_base)
            first_moment = base_mass * base_com
            mass = base_mass
            for name, limb in self._limbs.items():
                masses, points = limb_mass_points(limb, chains[name])
                first_moment = first_moment + masses @ points
                mass += float(masses.sum())
            com = R @ (first_moment / mass) + o
            weight = mass * self.gravity_world
            grad[0:3] -= weight
            grad[3:6] -= np.cross(com - o, weight)
            H[0:6, 0:6] += np.eye(6) * 1e-3  # one grip's free palm yaw leaves a spin free
            delta = np.linalg.solve(H, -grad)
            largest = max(float(np.max(np.abs(delta[0:3]))) / _MAX_STEP_M,
                          float(np.max(np.abs(delta[3:]))) / _MAX_STEP_RAD, 1.0)
            delta = delta / largest
            T = T.copy()
            T[:3, 3] = o + delta[0:3]
            T[:3, :3] = _rotation(delta[3:6]) @ R
            for k, name in enumerate(stance):
                q[name] = q[name] + delta[6 + 4 * k:10 + 4 * k]
                a_t, r_t, a_n, r_n = rows[k]
                forces[name] = -self.k_t * (r_t + a_t @ delta)
                normal = np.asarray(anchors[name][1], dtype=float)
                moment = self.k_r * np.cross(r_n + normal + a_n @ delta, normal)
                tilts[name] = moment - (moment @ normal) * normal
            step = float(np.max(np.abs(delta)))
            if step < self.tolerance:
                break
        return GripLoads(T, q, forces, tilts, step < self.tolerance)
