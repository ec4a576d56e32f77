"""The closed chain with compliant joints: how the stance limbs share the robot's weight.

**Servo stiffness.** An X-series servo in position mode is a spring about its goal: its position
P controller asks a PWM of ``KPP * error`` (``KPP = Position_P_Gain / 128``, error in ticks, PWM
885 = 100 %), and full PWM at a standstill gives the stall torque. So the horn stiffness is
``K_horn = stall_torque * KPP / 885`` [N·m per tick] = ``stall * KPP / 885 * 4096 / 2 pi``
[N·m/rad] (the default gain 800: 48.8 N·m/rad for an XM540-W270, 18.9 for an XM430-W350), up to
the stall torque, beyond which the servo gives way. Through a reducer of ratio ``r`` and
efficiency ``eta`` the joint is ``r^2 eta`` times stiffer (the 3.5:1 pitch joints: 570 N·m/rad).
The integral gain is 0 by default, so a loaded servo stays deflected: the horn sits at the motor's
goal-following position plus ``load / K_horn``, and that is what Present Position reads.

**Equilibrium.** The gripped feet are held by the rock (a stiff spring ``k_t`` on the palm centre
and ``k_r`` on the palm normal: no moment about the normal, the palm yaw is passive). The base
pose and the stance limbs' joint angles settle where the potential energy (joint springs about
the motors' positions, grip springs, gravity on every mass) is least: a few Gauss-Newton steps
over the 6 base coordinates and 4 angles per stance limb, warm-started from the last pose, each
re-evaluating gravity. Load sharing follows from stiffness and from position errors: a base move
the limbs do not follow exactly builds internal forces, bounded by each servo's stall torque
(a saturated joint yields). A swing limb deflects under its own weight only, until its foot
meets the rock: with a ``floor`` (the surface's normal and height), a free foot that would sag
below the surface rests on it instead, pressed there by the force its springs and weight put
along the normal (the reaction on the base, a few newtons of the limb's own weight, is left
out of the stance's balance).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from robot._description import LimbDescription, RobotDescription
from robot.kinematics import (
    LimbChain,
    gravity_torques_for_chain,
    limb_chain,
    limb_mass_points,
    point_jacobian,
)

PWM_FULL = 885.0
"""Goal PWM limit of the X series (100 %)."""
TICKS_PER_RAD = 4096.0 / (2.0 * math.pi)
DEFAULT_P_GAIN = 800
"""Factory Position P Gain of the XM430/XM540."""


_MAX_STEP_M = 0.005
_MAX_REST_RAD = 0.2
"""A free foot is pushed back onto the rock by at most this much joint deflection; deeper,
it is a limb swept through the rock (no contact model for that), and it hangs."""
_MAX_STEP_RAD = 0.05
_FLANK_DEPTH_M = 0.01
_MAX_SLIDE_M = 0.005
"""A free foot pushed back onto the rock may slide this far [m] along the wall (the rock under
it is uneven); further, it slid off the flank of a rock it ran into (there is no friction in
the push), and it stops where its sag first met the rock instead."""
"""A free foot's sag that would put it deeper than this [m] under the rock beside it ran into
that rock's flank (a foot pressing onto the rock under it sinks a few millimetres at most)."""


def horn_stiffness_nm_per_rad(stall_torque_nm: float, p_gain: float) -> float:
    """Horn stiffness [N·m/rad] of a servo in position mode with Position P Gain ``p_gain``."""
    return stall_torque_nm * (p_gain / 128.0) / PWM_FULL * TICKS_PER_RAD


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rotvec(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` [rad] (Rodrigues)."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3) + _skew(w)
    k = _skew(w / angle)
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


Floor = tuple[np.ndarray, Callable[[np.ndarray], float]]
"""The rock a free foot rests on: the surface normal (3,) [W] and ``height(point_w)`` [m]
along it under a point."""


@dataclass(frozen=True)
class JointSprings:
    """One limb's joints as springs: motor rest angles ``q_motor (4,)`` [rad], stiffness
    ``stiffness (4,)`` [N·m/rad] (0 = torque off) and the torque where each yields ``limit (4,)``
    [N·m], all at the joint (after the reducer)."""

    q_motor: np.ndarray
    stiffness: np.ndarray
    limit: np.ndarray

    @property
    def limp(self) -> bool:
        """A joint with torque off: the limb cannot push."""
        return bool(np.any(self.stiffness <= 0.0))

    def torque(self, q: np.ndarray) -> np.ndarray:
        """Torque [N·m] the motors apply at angles ``q``: spring towards the motor, clipped."""
        return np.clip(self.stiffness * (self.q_motor - q), -self.limit, self.limit)


@dataclass(frozen=True)
class Settled:
    """The settled closed chain.

    ``T_world_base`` (4, 4); ``q`` per limb (4,) [rad] (true joint angles, deflection included);
    ``motor_torques`` per limb (4,) [N·m]; ``foot_forces`` / ``foot_moments`` [N, N·m, W] that
    the rock applies on each stance foot; ``iterations`` and ``step`` (the last update's size);
    ``converged`` when that step was below the tolerance (else the next settle goes on from here).
    """

    T_world_base: np.ndarray
    q: dict[str, np.ndarray]
    motor_torques: dict[str, np.ndarray]
    foot_forces: dict[str, np.ndarray]
    foot_moments: dict[str, np.ndarray]
    chains: dict[str, LimbChain]
    iterations: int
    step: float
    converged: bool


class ClosedChain:
    """Settles the robot on its stance grips (module text).

    ``grip_stiffness_n_m`` (k_t) and ``grip_rotation_nm_rad`` (k_r) are the rock's hold on a
    foot; ``max_iterations`` and ``tolerance`` bound the Gauss-Newton steps.
    """

    def __init__(
        self,
        description: RobotDescription,
        gravity_world: np.ndarray,
        *,
        grip_stiffness_n_m: float = 1.0e5,
        grip_rotation_nm_rad: float = 100.0,
        max_iterations: int = 12,
        tolerance: float = 1e-6,
        floor: Floor | None = None,
    ) -> None:
        self.description = description
        self.floor = floor
        """The rock's surface a free foot rests on (None: free feet hang in the air)."""
        self.gravity_world = np.asarray(gravity_world, dtype=float)
        self.k_t = float(grip_stiffness_n_m)
        self.k_r = float(grip_rotation_nm_rad)
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self._limbs: dict[str, LimbDescription] = {limb.name: limb for limb in description.limbs}

    def swing_angles(
        self, limb: LimbDescription, springs: JointSprings, R_world_base: np.ndarray,
        origin_world: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, LimbChain]:
        """A free limb: its angles deflected by its own weight (resting on the :attr:`floor`
        when the base's ``origin_world`` is given and the foot would sink into it), motor
        torques, chain."""
        g_base = R_world_base.T @ self.gravity_world
        q = springs.q_motor.copy()
        tau = np.zeros(4)
        k = springs.stiffness
        stiff = k > 0.0
        safe = np.where(stiff, k, 1.0)
        for _ in range(2):  # the deflection is small: two fixed-point steps
            chain = limb_chain(limb, q)
            tau = gravity_torques_for_chain(limb, chain, g_base)
            q = np.where(stiff, springs.q_motor - np.clip(tau, -springs.limit, springs.limit)
                         / safe, springs.q_motor)
        chain = limb_chain(limb, q)
        if self.floor is not None and origin_world is not None and bool(np.all(stiff)):
            q, tau, chain = self._rest_on_floor(limb, springs, (R_world_base, origin_world),
                                                q, chain)
        return q, tau, chain

    def _rest_on_floor(
        self, limb: LimbDescription, springs: JointSprings,
        base: tuple[np.ndarray, np.ndarray], q: np.ndarray, chain: LimbChain,
    ) -> tuple[np.ndarray, np.ndarray, LimbChain]:
        """Push a sunk foot back onto the surface by the normal force that puts it there:
        ``q = q_sagged + C J^T n f`` with ``f`` from the foot's depth over the limb's
        compliance along the normal (Newton steps until it rests within 0.2 mm: pushed out,
        the foot also moves sideways onto other rock; a foot above the rock is left)."""
        assert self.floor is not None
        normal_w, height = self.floor
        R, o = base
        n_base = R.T @ normal_w
        compliance = 1.0 / springs.stiffness
        q_sagged = q.copy()
        force = 0.0
        touched = self._sag_stopped_by_a_flank(limb, springs, base, q_sagged)
        if touched is not None:
            return touched
        for _ in range(8):
            foot_w = R @ chain.foot_in_base + o
            depth = height(foot_w) - float(foot_w @ normal_w)
            if (depth <= 1e-6 and force == 0.0) or abs(depth) < 2e-4:
                break  # above the rock, or resting on it
            lever = point_jacobian(chain, chain.foot_in_base).T @ n_base  # dq per unit force
            reach = float(lever @ (compliance * lever))  # m of foot along n per newton
            force = max(force + depth / max(reach, 1e-9), 0.0)
            push = compliance * lever * force
            largest = float(np.max(np.abs(push)))
            if largest > _MAX_REST_RAD:  # far inside the rock: not a foot resting on it
                return q_sagged, springs.torque(q_sagged), limb_chain(limb, q_sagged)
            q = q_sagged + push
            chain = limb_chain(limb, q)
        if force > 0.0:
            sagged_w = R @ limb_chain(limb, q_sagged).foot_in_base + o
            moved = R @ chain.foot_in_base + o - sagged_w
            slide = float(np.linalg.norm(moved - float(moved @ normal_w) * normal_w))
            if slide > _MAX_SLIDE_M:  # pushed out sideways onto other rock: it met a flank
                touched = self._sag_stopped_by_a_flank(limb, springs, base, q_sagged,
                                                       any_depth=True)
                if touched is not None:
                    return touched
        return q, springs.torque(q), chain

    def _sag_stopped_by_a_flank(
        self, limb: LimbDescription, springs: JointSprings,
        base: tuple[np.ndarray, np.ndarray], q_sagged: np.ndarray, *,
        any_depth: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, LimbChain] | None:
        """A foot that sags sideways into the flank of a taller rock (more than
        ``_FLANK_DEPTH_M`` under its top) from where the motors hold it above the rock stops
        where it first touches: the sag path ``q_motor -> q_sagged`` is cut at the last point
        on or above the rock, and the rock carries the rest of the limb's weight. (Pushing it
        out along the wall's normal instead lifted a foot 49 mm onto the stone beside it with
        the pitch joints at their stall torque, an overload fault, seed 0's 3 m wall.)
        None when the foot is not in that case (the Newton push handles a foot pressing a few
        millimetres into the rock under it). ``any_depth``: at any depth (the push slid the
        foot more than ``_MAX_SLIDE_M`` along the wall: seed 1, 40 mm with limb_1's pitch
        joints at their stall torque, from 5.4 mm deep)."""
        assert self.floor is not None
        normal_w, height = self.floor
        R, o = base

        def depth(q: np.ndarray) -> tuple[float, LimbChain]:
            chain = limb_chain(limb, q)
            foot_w = R @ chain.foot_in_base + o
            return height(foot_w) - float(foot_w @ normal_w), chain

        sunk, _ = depth(q_sagged)
        if sunk <= (2e-4 if any_depth else _FLANK_DEPTH_M):
            return None
        start, chain = depth(springs.q_motor)
        if start > 2e-4:
            return None  # held inside the rock already: not a sag into a flank
        low, high = 0.0, 1.0
        for _ in range(12):
            middle = 0.5 * (low + high)
            inside, _ = depth(springs.q_motor + middle * (q_sagged - springs.q_motor))
            if inside > 2e-4:
                high = middle
            else:
                low = middle
        q = springs.q_motor + low * (q_sagged - springs.q_motor)
        return q, springs.torque(q), limb_chain(limb, q)

    def settle(
        self,
        T_world_base: np.ndarray,
        springs: Mapping[str, JointSprings],
        anchors: Mapping[str, tuple[np.ndarray, np.ndarray]],
        q_start: Mapping[str, np.ndarray],
        *,
        held: frozenset[str] = frozenset(),
        on_floor: bool = True,
    ) -> Settled:
        """Settle the base and the stance limbs (``anchors``: foot (3,) and palm normal (3,) in W
        per gripped, not limp limb; none: the base stays, every limb hangs from it).
        ``q_start`` warm-starts the stance angles. ``held`` limbs (limp but gripped) keep their
        motors' angles and carry nothing: their joints cannot push, the grip holds the foot.
        ``on_floor``: free feet rest on the :attr:`floor` (False: a robot hanging from its
        rope, palms off the rock, every free limb hangs).

        The foot forces are those of the last linearisation advanced by its step (exact to
        first order in a step below ``tolerance``), so a converged settle costs one FK per limb
        and iteration.
        """
        stance = [name for name in self._limbs if name in anchors]
        T = np.array(T_world_base, dtype=float)
        q = {name: np.array(q_start.get(name, springs[name].q_motor), dtype=float)
             for name in stance}
        n = 6 + 4 * len(stance)
        step = 0.0
        iterations = 0
        chains: dict[str, LimbChain] = {}
        motor: dict[str, np.ndarray] = {}
        q_out: dict[str, np.ndarray] = {}
        for name in self._limbs:
            if name in held:
                q_out[name] = springs[name].q_motor.copy()
                chains[name] = limb_chain(self._limbs[name], q_out[name])
                motor[name] = np.zeros(4)
        forces: dict[str, np.ndarray] = {}
        moments: dict[str, np.ndarray] = {}
        base = self.description.base
        base_mass = base.mass_kg
        base_com = np.asarray(base.com_in_base_m, dtype=float)
        for iterations in range(1, self.max_iterations + 1):  # noqa: B007 - reported
            R, o = T[:3, :3], T[:3, 3]
            g_base = R.T @ self.gravity_world
            for name, limb in self._limbs.items():
                if name not in anchors and name not in held:
                    q_out[name], motor[name], chains[name] = self.swing_angles(
                        limb, springs[name], R, o if on_floor else None
                    )
            if not stance:
                break
            H = np.zeros((n, n))
            grad = np.zeros(n)
            residuals: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
            for k, name in enumerate(stance):
                limb, spring, b = self._limbs[name], springs[name], 6 + 4 * k
                chain = limb_chain(limb, q[name])
                chains[name] = chain
                f_base, n_base = chain.foot_in_base, chain.palm_normal_in_base
                jf = point_jacobian(chain, f_base)
                ax = chain.axes_in_base
                jn = np.stack([ax[:, 1] * n_base[2] - ax[:, 2] * n_base[1],
                               ax[:, 2] * n_base[0] - ax[:, 0] * n_base[2],
                               ax[:, 0] * n_base[1] - ax[:, 1] * n_base[0]])  # d normal / dq
                anchor, normal = anchors[name]
                rf = R @ f_base
                rn = R @ n_base
                a_t = np.zeros((3, n))
                a_t[:, 0:3] = np.eye(3)
                a_t[:, 3:6] = -_skew(rf)
                a_t[:, b : b + 4] = R @ jf
                r_t = rf + o - anchor
                a_n = np.zeros((3, n))
                a_n[:, 3:6] = -_skew(rn)
                a_n[:, b : b + 4] = R @ jn
                r_n = rn - normal
                residuals.append((a_t, r_t, a_n, r_n))
                H += self.k_t * (a_t.T @ a_t) + self.k_r * (a_n.T @ a_n)
                grad += self.k_t * (a_t.T @ r_t) + self.k_r * (a_n.T @ r_n)
                d = q[name] - spring.q_motor
                spring_torque = spring.stiffness * d
                saturated = np.abs(spring_torque) > spring.limit
                grad[b : b + 4] += np.where(saturated, np.sign(d) * spring.limit, spring_torque)
                H[b : b + 4, b : b + 4] += np.diag(
                    np.where(saturated, 0.01 * spring.stiffness, spring.stiffness) + 1e-6
                )
                grad[b : b + 4] += gravity_torques_for_chain(limb, chain, g_base)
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
            H[0:6, 0:6] += np.eye(6) * 1e-3  # a free palm yaw leaves one grip's base spin free
            delta = np.linalg.solve(H, -grad)
            # a trust region: far from equilibrium (a saturated joint, a big misfit) the
            # linearisation is poor, so no step moves the base or a joint by more than this
            largest = max(float(np.max(np.abs(delta[0:3]))) / _MAX_STEP_M,
                          float(np.max(np.abs(delta[3:]))) / _MAX_STEP_RAD, 1.0)
            delta = delta / largest
            T = T.copy()
            T[:3, 3] = o + delta[0:3]
            T[:3, :3] = _rotvec(delta[3:6]) @ R
            for k, name in enumerate(stance):
                q[name] = q[name] + delta[6 + 4 * k : 10 + 4 * k]
                a_t, r_t, a_n, r_n = residuals[k]
                forces[name] = -self.k_t * (r_t + a_t @ delta)
                normal_w = r_n + anchors[name][1] + a_n @ delta
                moments[name] = self.k_r * np.cross(normal_w, anchors[name][1])
            step = float(np.max(np.abs(delta)))
            if step < self.tolerance:
                break
        for name in stance:
            q_out[name] = q[name]
            motor[name] = springs[name].torque(q[name])
        converged = not stance or step < self.tolerance
        return Settled(T, q_out, motor, forces, moments, chains, iterations, step, converged)
