"""The quasi-static climbing world behind the emulated chain: wall, grips, gravity and loads.

Gripping feet are held by the rock (position and palm normal; the passive palm yaw is free).
The servos are position-controlled springs (``robot.sim._compliance``): the base pose and the
stance limbs' true joint angles settle where the joint springs (about the motors' positions),
the grips and gravity balance, so the load sharing follows from stiffness and position errors,
and a base move the limbs do not follow exactly squeezes the chain. Swing limbs hang from the
base, deflected by their own weight. The horns feel the motors' torques through their
reducers; where they really are (motor + deflection) is
:meth:`ClimbingModel.present_horn_positions_rad`.

A gripper that closes (past ``grip_closed_fraction`` of its travel) while its palm touches the
surface holds what the rock under the palm can hold (``robot.sim._grip_capacity``: nothing below
a score of 50, up to 150 N / 10 N·m); otherwise it closes on nothing and is ``"slipped"``. The
spines resist a gripper only while it closes further into the bite (that current rise is how
the controller knows it bit); a gripper standing still carries nothing: its worm self-locks
against the cable tension, so the motor needs no holding current (the paper's reason for the
worm). A held foot whose force or moment exceeds its grip's capacity comes off the rock: the
anchor is gone and the chain re-settles, which the encoders and currents show. A limb with any
joint whose torque is off (cut, or an overloaded servo) is limp: its grip still holds the foot
but it carries no load, so the other stance limbs take its share (the paper's cascading
overloads). With no grip that carries the robot it falls onto its safety rope (an anchor
``rope_anchor_up_m`` up-slope of the start, ``rope_slack_m`` of slack): the base slides down the
wall and every limb hangs; a servo with torque off is then backdriven by its limb's weight.
The robot starts placed by hand on graspable holds (``robot.sim._start``): until every joint
servo has had torque on, the hand holds it (no limb is limp, no grip slips), so switching the
servos on one by one cannot drop it.

Frames: the wall and a scored terrain's points are in the world frame W
(``graspability.WallFrame``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np

from graspability import GraspabilityLookup, WallFrame
from robot._description import RobotDescription
from robot.errors import ConfigError, UnreachableError
from robot.kinematics import (
    limb_chain,
    limb_inverse,
)
from robot.sim._compliance import (
    DEFAULT_P_GAIN,
    ClosedChain,
    JointSprings,
    Settled,
    horn_stiffness_nm_per_rad,
)
from robot.sim._grip_capacity import (
    MIN_HOLD_SCORE,
    GripCapacity,
    GripCapacityModel,
    WeakHolds,
)
from robot.sim._start import START_SEARCH_RADIUS_M, start_footholds

logger = logging.getLogger(__name__)

GripTruth = Literal["gripped", "open", "slipped"]
"""Truth of one gripper: holding the rock, open, or closed without holding (missed or slipped)."""

_TICKS_PER_RAD = 4096.0 / (2.0 * math.pi)


_MOVED_RAD = 0.1 * 2.0 * math.pi / 4096.0
"""A horn change smaller than this [rad] (a tenth of a tick) does not re-settle the chain."""

_COLLAPSE_SOLVES = 3
"""Solves in a row that do not settle before the chain counts as collapsing (a joint yields)."""

_LOOKUPS: dict[tuple[int, float, float, int], tuple[Any, GraspabilityLookup]] = {}
"""The last terrain's lookup (holding the terrain, so its id stays its own)."""


class _Surface:
    """Where the rock is: the flat wall (holds everywhere), or a scored terrain's points (W)
    judged by the one rule of :class:`graspability.GraspabilityLookup`."""

    def __init__(self, wall: WallFrame, terrain: Any | None, threshold: int,
                 radius_m: float) -> None:
        self.wall = wall
        self.x_axis, self.up_slope, self.normal = wall.x_axis, wall.up_slope, wall.normal
        self.threshold = threshold
        self.terrain = terrain
        self.lookup: GraspabilityLookup | None = None
        if terrain is None:
            return
        key = (id(terrain), radius_m, wall.incline_deg, threshold)
        cached = _LOOKUPS.get(key)
        if cached is not None and cached[0] is terrain:
            self.lookup = cached[1]
            return
        try:
            self.lookup = GraspabilityLookup(terrain, radius_m, wall=wall,
                                             threshold_percent=threshold)
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        _LOOKUPS.clear()  # one terrain at a time: a server searching for a start reuses it
        _LOOKUPS[key] = (terrain, self.lookup)

    def height_under(self, point_w: np.ndarray, radius_m: float) -> float:
        """Surface height [m, along n] under ``point_w`` (0 on the flat wall)."""
        if self.lookup is None:
            return 0.0
        return self.lookup.height_under(point_w, radius_m)

    def graspable_at(self, point_w: np.ndarray) -> bool:
        """The one rule: a point within the palm's radius scores >= threshold."""
        if self.lookup is None:
            return True
        return self.lookup.graspable_at(point_w)


class ClimbingModel:
    """The simulated robot on the wall; implements :class:`robot.sim.LoadModel`.

    Parameters
    ----------
    description : the robot.
    terrain : a scored terrain (``points_input (K,3)`` in W, ``score (K,)``), or None for a flat,
        everywhere graspable wall.
    incline_deg : wall incline [deg] in (0, 90].
    grasp_threshold : score [percent] at or above which a grip holds.
    start_on_wall_m : where the robot is placed by hand: base centre's (x, up-slope) coordinates
        on the wall [m]; it starts in the nominal stance, all four feet gripped.
    grip_stiffness_n_m : spring [N/m] of a held foot against the closed chain's misfit.
    statics_period_s : the closed chain is re-settled at most this often [s] while nothing changes
        but the joint angles (quasi-static; a grip event re-solves at once).
    bite_torque_nm : horn torque [N·m] the spines resist with when the gripper closes on rock
        (the current rise that tells the estimator it bit); only while it is closing.
    """

    def __init__(
        self,
        description: RobotDescription,
        terrain: Any | None = None,
        incline_deg: float = 60.0,
        grasp_threshold: int = 90,
        *,
        start_on_wall_m: tuple[float, float] = (0.0, 0.0),
        grip_stiffness_n_m: float = 1.0e5,
        statics_period_s: float = 0.01,
        bite_torque_nm: float = 1.0,
        gravity_m_s2: float = 9.81,
        weak_holds: WeakHolds | None = None,
        min_hold_score: float = MIN_HOLD_SCORE,
        start_search_radius_m: float = START_SEARCH_RADIUS_M,
        rope_anchor_up_m: float = 0.3,
        rope_slack_m: float = 0.15,
    ) -> None:
        if not 0.0 < incline_deg <= 90.0:
            raise ConfigError(f"incline_deg must be in (0, 90], got {incline_deg}")
        if not 0 <= grasp_threshold <= 100:
            raise ConfigError(f"grasp_threshold must be a percent in 0..100, got {grasp_threshold}")
        if rope_anchor_up_m < 0 or rope_slack_m < 0:
            raise ConfigError("rope_anchor_up_m and rope_slack_m must be >= 0")
        if grip_stiffness_n_m <= 0 or statics_period_s < 0 or bite_torque_nm < 0:
            raise ConfigError(
                "grip_stiffness_n_m must be > 0, statics_period_s and bite_torque_nm >= 0"
            )
        self.description = description
        self.incline_deg = float(incline_deg)
        self.grasp_threshold = int(grasp_threshold)
        self.grip_stiffness_n_m = float(grip_stiffness_n_m)
        self.statics_period_s = float(statics_period_s)
        self.bite_torque_nm = float(bite_torque_nm)
        self.gravity_world = np.array([0.0, 0.0, -gravity_m_s2])
        self.wall = WallFrame(self.incline_deg)
        self._surface = _Surface(self.wall, terrain, self.grasp_threshold,
                                 description.gripper.grasp_search_radius_m)
        self.weak_holds = weak_holds
        self.start_search_radius_m = float(start_search_radius_m)
        self._capacity_model = {
            limb.name: GripCapacityModel(
                limb.gripper, self._surface.lookup, wall=self.wall, weak=weak_holds,
                min_hold_score=min_hold_score,
            )
            for limb in description.limbs
        }
        self._specs = description.motor_specs()
        self._limbs = description.limbs
        self._limb_by_name = {limb.name: limb for limb in self._limbs}
        self._lock = threading.Lock()
        self._default_horn_k = {
            joint.id: horn_stiffness_nm_per_rad(
                description.servo_model(joint.model).stall_torque_nm, DEFAULT_P_GAIN
            )
            for limb in description.limbs
            for joint in limb.joints
        }
        self._joint_limits = {
            limb.name: np.array([description.stall_torque_joint_nm(j.name) for j in limb.joints])
            for limb in description.limbs
        }
        palm_radius = description.gripper.grasp_search_radius_m
        self._chain = ClosedChain(
            description, self.gravity_world, grip_stiffness_n_m=self.grip_stiffness_n_m,
            floor=(self._surface.normal,
                   lambda point_w: self._surface.height_under(point_w, palm_radius)),
        )
        self.rope_anchor_up_m = float(rope_anchor_up_m)
        self.rope_length_m = float(rope_anchor_up_m + rope_slack_m)
        self.events: deque[str] = deque(maxlen=100)
        """What happened in the world (slips, falls), newest last (truth)."""
        self.event_count = 0
        """Events so far (``events`` keeps the last 100)."""
        self.solves = 0
        self.solve_seconds = 0.0
        self._place(start_on_wall_m)

    # ---- start state ----------------------------------------------------------------------
    def _place(self, start_on_wall_m: tuple[float, float]) -> None:
        surface = self._surface
        n = surface.normal
        rotation = surface.wall.base_rotation  # base x up-slope, z out of the wall
        nominal_feet = {
            limb.name: limb_chain(limb, limb.nominal_stance.as_array()).foot_in_base
            for limb in self._limbs
        }
        feet = start_footholds(self.description, surface.wall, surface.lookup, start_on_wall_m,
                               search_radius_m=self.start_search_radius_m,
                               capacity_n=lambda foot, name: self._capacity_model[name]
                               .at(foot).force_n,
                               min_capacity_n=0.5 * self.description.total_mass_kg
                               * float(np.linalg.norm(self.gravity_world)))
        if self.weak_holds is not None and self.weak_holds.start_tested:  # tugged by hand
            for foot in feet.values():
                s_m, t_m, _ = surface.wall.to_wall(foot)
                self.weak_holds.tested_by_hand(float(s_m), float(t_m))
        centre = surface.wall.from_wall([start_on_wall_m[0], start_on_wall_m[1], 0.0])
        base_height = -float(np.mean([f[2] for f in nominal_feet.values()]))
        mean_height = float(np.mean([surface.wall.height(f) for f in feet.values()]))
        origin = centre + (mean_height + base_height) * n
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = rotation, origin
        self._T = T
        self._q: dict[str, np.ndarray] = {}
        self._anchor: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for limb in self._limbs:
            foot_w = feet[limb.name]
            try:
                q = limb_inverse(limb, rotation.T @ (foot_w - origin), np.array([0.0, 0.0, 1.0]))
            except UnreachableError as exc:
                raise ConfigError(
                    f"cannot place the robot at {start_on_wall_m}: {limb.name}: {exc}"
                ) from exc
            self._q[limb.name] = q
            self._anchor[limb.name] = (foot_w, n.copy())
        self._grip: dict[str, GripTruth] = {limb.name: "gripped" for limb in self._limbs}
        self._capacity: dict[str, GripCapacity] = {
            name: self._capacity_model[name].at(a[0]) for name, a in self._anchor.items()
        }
        self._closure = {limb.name: 1.0 for limb in self._limbs}
        self._feet_world = {name: a[0].copy() for name, a in self._anchor.items()}
        self._forces: dict[str, np.ndarray] = {}
        self._fallen = False
        self._hand_held = True  # placed by hand: held until every joint servo has torque on
        self._loads: dict[int, float] = {}
        self._last_horns: dict[int, float] | None = None
        self._last_enabled: dict[int, bool] | None = None
        self._since_solve_s = math.inf
        self._last_stiffness: dict[int, float] | None = None
        self._unsettled = False
        self._dirty = True
        self._unsettled_solves = 0
        self._start_q = {name: q.copy() for name, q in self._q.items()}
        self._chains = {limb.name: limb_chain(limb, self._q[limb.name]) for limb in self._limbs}
        self._springs = {
            limb.name: JointSprings(
                self._q[limb.name].copy(),
                np.array([self._default_horn_k[j.id] * self._specs[j.name].reduction ** 2
                          * self._specs[j.name].efficiency for j in limb.joints]),
                self._joint_limits[limb.name],
            )
            for limb in self._limbs
        }
        self._motor_torques: dict[str, np.ndarray] = {}
        self._moments: dict[str, np.ndarray] = {}
        self._present_horns = {
            joint.id: self._specs[joint.name].joint_to_horn(float(q))
            for limb in self._limbs
            for joint, q in zip(limb.joints, self._q[limb.name], strict=True)
        }
        self._rope_anchor = T[:3, 3] + self.rope_anchor_up_m * self.wall.up_slope
        # placed, the robot settles on its grips at once (the servos at the factory gains):
        # the start pose is the settled one, not the IK pose it sags from
        self._accept(self._chain.settle(self._T, self._springs, dict(self._anchor), self._q))

    def start_joint_positions(self) -> dict[str, np.ndarray]:
        """The ``(4,)`` joint angles [rad] per limb of the hand-placed start stance."""
        return {name: q.copy() for name, q in self._start_q.items()}

    def start_horn_positions_rad(self) -> dict[int, float]:
        """Horn angle [rad, 0 at tick 2048] of every servo at the start (grippers closed)."""
        horns: dict[int, float] = {}
        for limb in self._limbs:
            for joint, q in zip(limb.joints, self._start_q[limb.name], strict=True):
                horns[joint.id] = self._specs[joint.name].joint_to_horn(float(q))
            horns[limb.gripper_id] = limb.gripper.closed_horn_rad
        return horns

    def start_positions_tick(self) -> dict[int, float]:
        """:meth:`start_horn_positions_rad` as Present Position ticks, for ``EmulatedChain``."""
        return {i: 2048.0 + h * _TICKS_PER_RAD for i, h in self.start_horn_positions_rad().items()}

    # ---- truth for tests and the demo (copies, thread-safe) -------------------------------
    def base_pose_world(self) -> np.ndarray:
        """4x4 ``T_world_base`` of the simulated robot."""
        with self._lock:
            return self._T.copy()

    def foot_positions_world(self) -> dict[str, np.ndarray]:
        """Each limb's palm centre [m, W]."""
        with self._lock:
            return {name: p.copy() for name, p in self._feet_world.items()}

    def grip_states(self) -> dict[str, GripTruth]:
        """``"gripped"``, ``"open"`` or ``"slipped"`` per limb."""
        with self._lock:
            return dict(self._grip)

    def foot_forces_world(self) -> dict[str, np.ndarray]:
        """Force [N, W] the terrain applies on each gripped foot, as of the last solve."""
        with self._lock:
            return {name: f.copy() for name, f in self._forces.items()}

    def foot_moments_world(self) -> dict[str, np.ndarray]:
        """Moment [N·m, W] the terrain applies on each gripped foot, as of the last solve."""
        with self._lock:
            return {name: m.copy() for name, m in self._moments.items()}

    def joint_positions(self) -> dict[str, np.ndarray]:
        """The true ``(4,)`` joint angles [rad] per limb (the servos' deflection included)."""
        with self._lock:
            return {name: q.copy() for name, q in self._q.items()}

    def joint_torques(self) -> dict[str, float]:
        """Torque [N·m] each joint's motor applies, by joint name, as of the last solve."""
        with self._lock:
            out: dict[str, float] = {}
            for limb in self._limbs:
                tau = self._motor_torques.get(limb.name, np.zeros(4))
                out.update(zip(limb.joint_names, tau.tolist(), strict=True))
            return out

    def grip_capacities(self) -> dict[str, GripCapacity]:
        """What each held grip can hold at its spot (truth: includes hidden weak holds)."""
        with self._lock:
            return dict(self._capacity)

    @property
    def fallen(self) -> bool:
        """True once no grip holds the robot."""
        with self._lock:
            return self._fallen

    # ---- the LoadModel --------------------------------------------------------------------
    def horn_torques(
        self,
        horn_positions_rad: Mapping[int, float],
        torque_enabled: Mapping[int, bool],
        dt_s: float,
        *,
        stiffness_nm_per_rad: Mapping[int, float] | None = None,
    ) -> dict[int, float]:
        """External load [N·m] on each horn (the servo must produce the opposite to hold).

        ``horn_positions_rad`` are the motors' positions (the springs' rest angles);
        ``stiffness_nm_per_rad`` each servo's horn stiffness (default: the factory P gain).
        :meth:`present_horn_positions_rad` then gives where the horns really are.
        """
        with self._lock:
            self._since_solve_s += max(0.0, float(dt_s))
            horns = dict(horn_positions_rad)
            enabled = dict(torque_enabled)
            stiffness = dict(stiffness_nm_per_rad or {})
            last = self._last_horns
            # a change the encoders could see (a tenth of a tick), not rounding noise
            moved = (last is None or horns.keys() != last.keys()
                     or any(abs(h - last[i]) > _MOVED_RAD for i, h in horns.items())
                     or enabled != self._last_enabled or stiffness != self._last_stiffness)
            if moved:
                self._last_horns = horns
            self._last_enabled, self._last_stiffness = enabled, stiffness
            before = dict(self._closure)
            if moved:
                self._read_servos(horns, enabled, stiffness)
            changed = self._update_grips()
            self._dirty = self._dirty or moved  # a change waits for the period, never lost
            if changed or self._unsettled or (
                self._dirty and self._since_solve_s >= self.statics_period_s
            ):
                self._dirty = False
                self._since_solve_s = 0.0
                started = time.thread_time()
                self._loads = self._solve(enabled)
                self.solve_seconds += time.thread_time() - started  # CPU, not GIL waits
                self.solves += 1
            loads = dict(self._loads)
            for limb in self._limbs:  # the worm holds a gripper that is not closing
                if self._closure[limb.name] <= before[limb.name] + 1e-9:
                    loads[limb.gripper_id] = 0.0
            return loads

    def present_horn_positions_rad(self) -> dict[int, float]:
        """Where each joint servo's horn really is [rad]: the motor's position plus the
        deflection its load causes (as of the last solve); grippers are not listed."""
        with self._lock:
            return dict(self._present_horns)

    def _read_servos(self, horns: Mapping[int, float], enabled: Mapping[int, bool],
                     stiffness: Mapping[int, float]) -> None:
        for limb in self._limbs:
            q = self._springs[limb.name].q_motor.copy()
            k = np.zeros(4)
            for j, joint in enumerate(limb.joints):
                spec = self._specs[joint.name]
                if joint.id in horns:
                    q[j] = spec.horn_to_joint(float(horns[joint.id]))
                horn_k = stiffness.get(joint.id, self._default_horn_k[joint.id])
                on = enabled.get(joint.id, True)
                if self._hand_held and not on:
                    horn_k = self._default_horn_k[joint.id]  # the hand holds the pose
                elif not on:
                    horn_k = 0.0
                k[j] = horn_k * spec.reduction**2 * spec.efficiency
            self._springs[limb.name] = JointSprings(q, k, self._joint_limits[limb.name])
            if limb.gripper_id in horns:
                self._closure[limb.name] = limb.gripper.closure_fraction(
                    float(horns[limb.gripper_id])
                )

    def _current_feet(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """FK foot and palm normal of every limb in W at the current base pose and angles."""
        rotation, origin = self._T[:3, :3], self._T[:3, 3]
        feet = {}
        for limb in self._limbs:
            chain = self._chains[limb.name]
            feet[limb.name] = (
                rotation @ chain.foot_in_base + origin,
                rotation @ chain.palm_normal_in_base,
            )
        return feet

    def _update_grips(self) -> bool:
        """Apply open/close transitions; return True if any grip changed."""
        changed = False
        feet: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
        for limb in self._limbs:
            grip = limb.gripper
            name, closed = limb.name, self._closure[limb.name] >= grip.grip_closed_fraction
            state = self._grip[name]
            if state != "open" and not closed:
                logger.info("%s: gripper opened (%s -> open)", name, state)
                self._grip[name] = "open"
                self._anchor.pop(name, None)
                self._capacity.pop(name, None)
                changed = True
            elif state == "open" and closed:
                if self._fallen:
                    self._grip[name] = "slipped"  # hanging on the rope, the palm is off the rock
                    changed = True
                    continue
                feet = feet or self._current_feet()
                foot_w, normal_w = feet[name]
                gap = float(foot_w @ self._surface.normal) - self._surface.height_under(
                    foot_w, grip.grasp_search_radius_m
                )
                if gap > grip.contact_tolerance_m:
                    logger.info("%s: closed %.4f m off the surface: holds nothing", name, gap)
                    self._grip[name] = "slipped"
                elif not (capacity := self._capacity_model[name].at(foot_w)).holds:
                    logger.info("%s: closed on rock that cannot hold (score %s): slips",
                                name, capacity.score)
                    self._grip[name] = "slipped"
                else:
                    logger.info("%s: gripped at %s (holds %.0f N / %.1f N·m)", name,
                                foot_w.round(4).tolist(), capacity.force_n, capacity.moment_nm)
                    self._grip[name] = "gripped"
                    self._anchor[name] = (foot_w.copy(), normal_w.copy())
                    self._capacity[name] = capacity
                changed = True
        return changed

    def _limp_limbs(self) -> set[str]:
        """Limbs with a joint whose torque is off: they cannot push, their grip only anchors."""
        return {name for name, spring in self._springs.items() if spring.limp}

    def _solve(self, torque_enabled: Mapping[int, bool]) -> dict[int, float]:
        if self._hand_held and all(torque_enabled.get(j.id, True)
                                   for limb in self._limbs for j in limb.joints):
            logger.info("every joint has torque on: the hand lets go of the robot")
            self._hand_held = False
        limp = set() if self._hand_held else self._limp_limbs()
        if not self._fallen:
            for _ in range(len(self._limbs) + 1):
                support = {n: a for n, a in self._anchor.items() if n not in limp}
                if not support and not self._hand_held:
                    self._fall("no grip carries the robot"
                               + (f" (limp: {sorted(limp)})" if limp else ""))
                    break
                held = frozenset(n for n in self._anchor if n in limp)
                settled = self._chain.settle(self._T, self._springs, support, self._q, held=held)
                slipped = []
                for name in support:
                    force = settled.foot_forces[name]
                    normal = support[name][1]
                    moment = settled.foot_moments[name]
                    tilt = moment - (moment @ normal) * normal  # none about the palm normal
                    load_n = float(np.linalg.norm(force))
                    why = self._capacity[name].exceeded_by(load_n, float(np.linalg.norm(tilt)))
                    if why is not None:
                        slipped.append((name, why, load_n))
                self._unsettled_solves = 0 if settled.converged else self._unsettled_solves + 1
                # an unsettled chain goes on settling next tick; one that will not settle is
                # collapsing (a joint yields), and its grips feel what the collapse does
                collapsing = self._unsettled_solves >= _COLLAPSE_SOLVES
                if not slipped or self._hand_held or not (settled.converged or collapsing):
                    self._accept(settled)
                    self._unsettled = not settled.converged
                    break
                for name, why, load_n in slipped:
                    self._slip(name, why, load_n)
        if self._fallen:
            self._accept(self._chain.settle(self._T, self._springs, {}, self._q,
                                            on_floor=False))
        return self._horn_loads(torque_enabled)

    def _accept(self, settled: Settled) -> None:
        self._T = settled.T_world_base
        self._q = {name: q.copy() for name, q in settled.q.items()}
        self._chains = dict(settled.chains)
        self._motor_torques = settled.motor_torques
        self._forces = {n: settled.foot_forces.get(n, np.zeros(3)) for n in self._anchor}
        self._moments = {n: settled.foot_moments.get(n, np.zeros(3)) for n in self._anchor}
        for name, (foot_w, _) in self._current_feet().items():
            self._feet_world[name] = (
                self._anchor[name][0].copy() if name in self._anchor else foot_w
            )
        for limb in self._limbs:
            for joint, q in zip(limb.joints, self._q[limb.name], strict=True):
                self._present_horns[joint.id] = self._specs[joint.name].joint_to_horn(float(q))

    def _event(self, text: str) -> None:
        self.events.append(text)
        self.event_count += 1

    def events_since(self, count: int) -> tuple[list[str], int]:
        """The events after the first ``count`` (as many as are kept) and the new count."""
        with self._lock:
            new = max(0, min(self.event_count - count, len(self.events)))
            return (list(self.events)[len(self.events) - new:], self.event_count)

    def _slip(self, name: str, why: str, load_n: float) -> None:
        """A grip loaded past its capacity lets go: the foot comes off the rock."""
        logger.warning("%s slips: %s", name, why)
        capacity = self._capacity[name]
        if capacity.break_load_n is not None and load_n > capacity.break_load_n:
            if self.weak_holds is not None:
                s_m, t_m, _ = self.wall.to_wall(self._anchor[name][0])
                self.weak_holds.break_at(float(s_m), float(t_m))
        self._grip[name] = "slipped"
        self._anchor.pop(name)
        self._capacity.pop(name, None)
        self._event(f"{name} slipped: {why}")

    def _fall(self, why: str) -> None:
        """Nothing holds the robot: it drops onto its safety rope and hangs there."""
        logger.warning("the robot falls onto its safety rope: %s", why)
        self._fallen = True
        for name in list(self._anchor):
            self._grip[name] = "slipped"  # torn off the rock as the body drops
            self._anchor.pop(name)
            self._capacity.pop(name, None)
        origin = self._T[:3, 3]
        offset = origin - self._rope_anchor
        in_plane = offset - (offset @ self.wall.normal) * self.wall.normal
        length = float(np.linalg.norm(in_plane))
        if length < self.rope_length_m:
            direction = in_plane / length if length > 1e-9 else -self.wall.up_slope
            T = self._T.copy()
            T[:3, 3] = (self._rope_anchor + self.rope_length_m * direction
                        + (offset @ self.wall.normal) * self.wall.normal)
            self._T = T
        self._event(f"fell onto the safety rope: {why}")

    def _horn_loads(self, torque_enabled: Mapping[int, bool]) -> dict[int, float]:
        loads: dict[int, float] = {}
        for limb in self._limbs:
            tau = self._motor_torques.get(limb.name, np.zeros(4))
            for joint, value in zip(limb.joints, tau.tolist(), strict=True):
                if self._hand_held and not torque_enabled.get(joint.id, True):
                    loads[joint.id] = 0.0  # the hand carries what this servo cannot
                    continue
                loads[joint.id] = -self._specs[joint.name].joint_torque_to_horn(value)
        bite_from = 0.8
        for limb in self._limbs:
            grip = limb.gripper
            closing = 1.0 if grip.closed_horn_rad > grip.open_horn_rad else -1.0
            closure = self._closure[limb.name]
            touching = self._grip[limb.name] == "gripped" or self._near_surface(limb.name)
            if torque_enabled.get(limb.gripper_id, False) and touching and closure > bite_from:
                # the spines resist closing once they bite (the worm self-locks against the rest)
                loads[limb.gripper_id] = (
                    -closing * self.bite_torque_nm * (closure - bite_from) / (1.0 - bite_from)
                )
            else:
                loads[limb.gripper_id] = 0.0
        return loads

    def _near_surface(self, name: str) -> bool:
        if self._fallen:
            return False
        foot_w = self._feet_world[name]
        grip = self._limb_by_name[name].gripper
        tol, radius = grip.contact_tolerance_m, grip.grasp_search_radius_m
        return (
            float(foot_w @ self._surface.normal) - self._surface.height_under(foot_w, radius) <= tol
        )
