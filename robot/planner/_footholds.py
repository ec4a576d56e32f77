"""Foothold suggestions for one limb, ranked, each checked as the operator's command would be.

Candidates are the holds (:mod:`robot.planner._holds`) near where the limb should go next: its
nominal place under the base, ``lead_m`` ahead towards the goal. Each is first screened with
the cheap tests (inverse kinematics at the foothold, the joints' distance to their limits),
then the best screened ones get the full checks of :class:`~robot.planner._checks.StepChecks`
(release, swing path, torques and stability of the carrying stance, stability after the grip).
The ranking weighs, on comparable 0..1 scales: graspability, reach margin, the stability
margins while swinging and after, the smallest joint torque margin, and progress towards the
goal (closeness to the target point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot._description import LimbDescription, RobotDescription
from robot.control.commands import CommandResult
from robot.errors import UnreachableError
from robot.kinematics import limb_chain, limb_forward, limb_inverse
from robot.planner._checks import StepChecks, SwingCheck
from robot.planner._holds import HoldMap
from robot.planner._state import PlannerState

FloatArray = NDArray[np.float64]


AVOID_RADIUS_M = 0.03
"""Holds this close [m] to a place where a grip failed are not proposed again."""
REVISIT_RADIUS_M = 0.015
"""A foot this close [m] to where it stood is in the same place (for the loop guard)."""


@dataclass(frozen=True)
class PlannerParams:
    """How the planner walks.

    Attributes
    ----------
    lead_m : how far ahead of its nominal place (towards the goal) a foot is put [m].
    search_radius_m : holds this close to a limb's target are candidates [m].
    min_step_m : a foot behind its target by less than this does not step [m].
    max_base_step_m : longest base move of one step [m].
    min_base_step_m : shortest base move worth making [m].
    max_lag_m : a base move may leave no foot further than this behind its target [m].
    full_checks : screened candidates per limb that get the full checks.
    side_steps_m : sideways base moves tried, in order, when a limb has no hold ahead [m].
    """

    lead_m: float = 0.03
    search_radius_m: float = 0.13
    min_step_m: float = 0.02
    max_base_step_m: float = 0.06
    min_base_step_m: float = 0.008
    max_lag_m: float = 0.15
    full_checks: int = 6
    side_steps_m: tuple[float, ...] = (0.03, 0.06)

    def __post_init__(self) -> None:
        for name in ("lead_m", "search_radius_m", "min_step_m", "max_base_step_m",
                     "min_base_step_m", "max_lag_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 0.5):
                raise ValueError(f"{name} must be in (0, 0.5] m, got {value!r}")
        if self.min_base_step_m > self.max_base_step_m:
            raise ValueError("min_base_step_m must not exceed max_base_step_m")
        if not all(math.isfinite(v) and 0.0 < v <= 0.2 for v in self.side_steps_m) or \
                len(self.side_steps_m) > 4:
            raise ValueError(f"side_steps_m must be at most 4 moves in (0, 0.2] m, got "
                             f"{self.side_steps_m!r}")
        if not 1 <= self.full_checks <= 50:
            raise ValueError(f"full_checks must be 1..50, got {self.full_checks!r}")


@dataclass(frozen=True)
class FootholdOption:
    """One proposed foothold for a limb, with what the checks predict for it.

    ``rank`` is the weighted score (higher is better); ``progress_m`` how far the foot moves
    towards the goal [m]; ``reach_margin_rad`` the smallest distance of the joints at the
    foothold from their limits; margins as in :class:`~robot.planner._checks.SwingCheck`.
    """

    limb: str
    point_world: tuple[float, float, float]
    normal_world: tuple[float, float, float]
    graspability: float
    progress_m: float
    reach_margin_rad: float
    stability_margin_m: float
    stability_after_m: float
    min_torque_margin_nm: float
    duration_s: float
    rank: float
    q_goal: tuple[float, ...]


@dataclass(frozen=True)
class Suggestions:
    """The feasible footholds for a limb, best first, or why there is none (``reason``)."""

    limb: str
    options: tuple[FootholdOption, ...]
    reason: str = ""
    target_world: tuple[float, float, float] | None = None


def nominal_feet_base(description: RobotDescription) -> dict[str, FloatArray]:
    """Each limb's foot [m, B] in the nominal stance (the homing pose)."""
    return {limb.name: limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base
            for limb in description.limbs}


def foot_world(description: RobotDescription, state: PlannerState, limb: str) -> FloatArray:
    """Where the estimate puts ``limb``'s foot [m, W]."""
    T = state.T_world_base
    fk = limb_forward(description.limb(limb), state.limb_q(description, limb))
    return np.asarray(T[:3, :3] @ fk.foot_in_base + T[:3, 3], dtype=float)


def limb_target(
    description: RobotDescription, nominal_base: FloatArray, state: PlannerState,
    direction: FloatArray, lead_m: float,
) -> FloatArray:
    """Where ``limb`` should step [m, W]: its nominal place under the base, ``lead_m`` ahead
    along ``direction`` (in the wall plane), at the base plane's foot height."""
    T = state.T_world_base
    return np.asarray(T[:3, :3] @ nominal_base + T[:3, 3] + lead_m * direction, dtype=float)


def limb_extension(limb: LimbDescription, q: FloatArray) -> float:
    """How far the wrist is from the pitch1 axis at angles ``q`` (4,) [rad], as a share of
    thigh + shank (1: the limb's full reach)."""
    chain = limb_chain(limb, np.asarray(q, dtype=float))
    reach = limb.geometry.thigh_m + limb.geometry.shank_m
    return float(np.linalg.norm(chain.origins_in_base[3] - chain.origins_in_base[1])) / reach


def _unit_clip(value: float, scale: float) -> float:
    if not math.isfinite(value):
        return 0.0
    return max(-1.0, min(1.0, value / scale))


def suggest_footholds(
    description: RobotDescription,
    checks: StepChecks,
    holds: HoldMap,
    *,
    state: PlannerState,
    limb: str,
    direction: FloatArray,
    params: PlannerParams,
    count: int = 3,
    require_progress_m: float | None = None,
    avoid_world: tuple[tuple[float, float, float], ...] = (),
    max_extension: float | None = None,
    exclude_world: tuple[FloatArray, ...] = (),
) -> Suggestions:
    """The ``count`` best feasible footholds for ``limb`` (see the module docstring).

    ``direction`` (3,) is the unit direction towards the goal in the wall plane.
    ``require_progress_m`` drops footholds that advance the foot less than that [m];
    ``avoid_world`` drops holds within ``AVOID_RADIUS_M`` of these points [m, W] (where a grip
    failed its pull test: the rock there looked graspable and was not); ``exclude_world``
    drops footholds within ``REVISIT_RADIUS_M`` of these points [m, W] (where the limb stood
    in a stance the climb was already in: the loop guard, :mod:`robot.planner._visited`).
    """
    nominal = nominal_feet_base(description)[limb]
    target = limb_target(description, nominal, state, direction, params.lead_m)
    target_t = (float(target[0]), float(target[1]), float(target[2]))
    if state.grip.get(limb) not in ("open", "slipped") and limb not in state.holding:
        return Suggestions(limb, (), f"{limb} is {state.grip.get(limb)}: neither gripping "
                           "firmly nor open", target_t)
    if limb in state.holding:
        release = checks.release(state, limb)
        if not release.accepted:
            return Suggestions(limb, (), f"{limb} cannot let go: {release.message}", target_t)
        overload = checks.release_overload(state, limb)
        if overload:
            return Suggestions(limb, (), f"{limb} cannot let go: {overload}", target_t)
    if len(holds) == 0:
        return Suggestions(limb, (), "the terrain has no graspable hold at all", target_t)
    here = foot_world(description, state, limb)
    # near the target, and between the foot and its target (a limb far behind may reach no
    # hold around its target, but one on the way)
    near = np.union1d(holds.near(target, params.search_radius_m),
                      holds.near(0.5 * (here + target), params.search_radius_m))
    if near.size == 0:
        return Suggestions(
            limb, (), f"no graspable hold within {100 * params.search_radius_m:.0f} cm of "
            f"{limb}'s next place", target_t)
    T = state.T_world_base
    rotation, origin = T[:3, :3], T[:3, 3]
    normal_world = holds.normal_world
    if float(normal_world @ T[:3, 2]) < 0:
        normal_world = -normal_world
    normal_base = rotation.T @ normal_world
    limb_description = description.limb(limb)
    lower, upper = limb_description.lower_rad, limb_description.upper_rad
    screened: list[tuple[float, int, FloatArray, float, float, FloatArray]] = []
    unreachable = weak = revisits = 0
    weakest = ""
    capacity = checks.capacity
    avoid = np.asarray(avoid_world, dtype=float).reshape(-1, 3)
    surface = checks.surface
    wall_normal = np.asarray(surface.wall.normal, dtype=float)
    for index in near.tolist():
        point = holds.points_world[index]
        # the palm comes to rest on the highest rock under it, not on the scanned point
        depth = surface.depth_below_surface(point)
        if depth is not None and depth > 0.0:
            point = point + depth * wall_normal
        if avoid.size and float(np.min(np.linalg.norm(avoid - point, axis=1))) < AVOID_RADIUS_M:
            continue
        progress = float((point - here) @ direction)
        if require_progress_m is not None and progress < require_progress_m:
            continue
        if any(float(np.linalg.norm(point - np.asarray(p))) < REVISIT_RADIUS_M
               for p in exclude_world):
            revisits += 1
            continue
        rating = 1.0
        if capacity is not None:
            weak_why = capacity.too_weak(point)
            if weak_why:  # rated before the costly checks: a weak hold takes no check's place
                weak += 1
                weakest = weakest or weak_why
                continue
            rating = min(1.0, capacity.at_worst(point, landing=True)[0] / capacity.force_n)
        try:
            q = limb_inverse(limb_description, rotation.T @ (point - origin), normal_base)
        except UnreachableError:
            unreachable += 1
            continue
        if max_extension is not None and limb_extension(limb_description, q) > max_extension:
            unreachable += 1
            continue
        reach = float(min(np.min(q - lower), np.min(upper - q)))
        planar = point - target
        planar = planar - float(planar @ T[:3, 2]) * T[:3, 2]
        distance = float(np.linalg.norm(planar))
        bearing = 1.0 if holds.bearing is None else float(holds.bearing[index])
        # the hold's rating (its poorest spot within the placement error, of the gripper's
        # 150 N) weighs most: a hold barely strong enough now blocks the next releases
        cheap = (0.3 * holds.score[index] / 100.0 + 0.2 * bearing + 0.8 * rating
                 + 0.3 * _unit_clip(reach, 0.5) - 1.0 * distance / params.search_radius_m)
        screened.append((cheap, index, q, reach, progress, point))
    if not screened:
        parts = []
        if unreachable:
            parts.append(f"{unreachable} hold(s) near {limb}'s next place out of its reach")
        if weak:
            parts.append(f"{weak} too weak (the best: {weakest})")
        if revisits:
            parts.append(f"{revisits} would return to a stance already stood in without "
                         "progress since")
        why = ("; ".join(parts) if parts else f"no hold ahead of {limb} within "
               f"{100 * params.search_radius_m:.0f} cm of its next place")
        return Suggestions(limb, (), why, target_t)
    screened.sort(key=lambda row: -row[0])
    options: list[FootholdOption] = []
    refusals: list[CommandResult] = []
    for cheap, index, _q, reach, progress, point in screened[: max(params.full_checks, count)]:
        check: SwingCheck = checks.swing(state, limb, point, normal_world)
        if not check.result.accepted or check.q_goal is None:
            refusals.append(check.result)
            continue
        rank = (cheap + 0.5 * _unit_clip(check.stability_margin_m, 0.1)
                + 0.3 * _unit_clip(check.stability_after_m, 0.1)
                + 0.3 * _unit_clip(check.min_torque_margin_nm, 1.0))
        options.append(FootholdOption(
            limb=limb,
            point_world=tuple(float(v) for v in point),  # type: ignore[arg-type]
            normal_world=tuple(float(v) for v in normal_world),  # type: ignore[arg-type]
            graspability=float(holds.score[index]),
            progress_m=progress,
            reach_margin_rad=reach,
            stability_margin_m=check.stability_margin_m,
            stability_after_m=check.stability_after_m,
            min_torque_margin_nm=check.min_torque_margin_nm,
            duration_s=check.duration_s,
            rank=rank,
            q_goal=tuple(float(v) for v in check.q_goal),
        ))
        # one step asked for: the first candidate (by the cheap ranking) that passes is taken
        # (a second full check changed few choices and was a third of a plan's time)
        wanted = count if count == 1 else min(params.full_checks, count + 1)
        if len(options) >= count and len(options) + len(refusals) >= wanted:
            break
    options.sort(key=lambda option: -option.rank)
    if not options:
        first = refusals[0]
        return Suggestions(
            limb, (), f"{len(refusals)} hold(s) near {limb}'s next place refused by the "
            f"checks; the best: {first.message} ({first.code})", target_t)
    return Suggestions(limb, tuple(options[:count]), "", target_t)
