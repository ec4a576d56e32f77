"""Where the hand puts the feet at the start: on rock the map scores graspable.

A person placing the robot on the wall puts each palm on a hold, not on whatever lies under
the nominal stance. For each limb the nominal foothold (the nominal stance's foot, flat on the
wall around the start location) is kept when the map scores it graspable
(:meth:`graspability.GraspabilityLookup.graspable_at`) or a graspable point within
``search_radius_m`` of it (in the wall plane): the one whose grip holds most (``capacity_n``,
else the best score), the nearer of equal ones; a hold must bear ``min_capacity_n`` (the world
asks for half the robot's weight: a hand does not trust less). No graspable rock that close is a
:class:`~robot.errors.ConfigError` naming the limb.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from graspability import GraspabilityLookup, WallFrame
from robot._description import RobotDescription
from robot.errors import ConfigError
from robot.kinematics import limb_chain

START_SEARCH_RADIUS_M = 0.08
"""How far [m] from its nominal foothold the hand looks for a hold for each foot (well inside
the limb's reach: IK still has to place the foot there)."""


_CANDIDATES = 24


def nominal_footholds(
    description: RobotDescription, wall: WallFrame, start_on_wall_m: tuple[float, float]
) -> dict[str, np.ndarray]:
    """Each limb's nominal foot [m, W] on the wall plane (height 0) for a base at the start."""
    rotation = wall.base_rotation
    centre = wall.from_wall([start_on_wall_m[0], start_on_wall_m[1], 0.0])
    feet = {}
    for limb in description.limbs:
        foot = limb_chain(limb, limb.nominal_stance.as_array()).foot_in_base
        feet[limb.name] = centre + rotation @ np.array([foot[0], foot[1], 0.0])
    return feet


def start_footholds(
    description: RobotDescription,
    wall: WallFrame,
    lookup: GraspabilityLookup | None,
    start_on_wall_m: tuple[float, float],
    *,
    search_radius_m: float = START_SEARCH_RADIUS_M,
    capacity_n: Callable[[np.ndarray, str], float] | None = None,
    min_capacity_n: float = 0.0,
) -> dict[str, np.ndarray]:
    """The palm centre [m, W] of each limb at the start, on graspable rock (module text).

    On the flat wall (``lookup`` None) the nominal footholds. Raises ``ConfigError`` naming the
    limb when no graspable point lies within ``search_radius_m`` of its nominal foothold, or
    when there is no terrain under it at all.
    """
    if not (math.isfinite(search_radius_m) and search_radius_m >= 0.0):
        raise ConfigError(f"start search radius must be >= 0 m, got {search_radius_m}")
    nominal = nominal_footholds(description, wall, start_on_wall_m)
    if lookup is None:
        return nominal
    n = wall.normal
    feet: dict[str, np.ndarray] = {}
    for limb in description.limbs:
        radius = limb.gripper.grasp_search_radius_m
        planar = nominal[limb.name]
        h = lookup.height_under(planar, radius)
        if not math.isfinite(h):
            raise ConfigError(
                f"no terrain under {limb.name}'s foot at the start location {start_on_wall_m}"
            )
        foot = planar + h * n
        s0, t0, _ = wall.to_wall(planar)
        wall_xy = wall.to_wall(lookup.points)[:, :2]
        distance = np.hypot(wall_xy[:, 0] - s0, wall_xy[:, 1] - t0)
        spots = [(0.0, foot)] if lookup.graspable_at(foot) else []
        near = np.flatnonzero((distance <= search_radius_m) & lookup.graspable)
        # the best-scoring candidates (the nearer of equal scores) are rated, not all of them
        near = near[np.lexsort((distance[near], -lookup.score[near]))][:_CANDIDATES]
        for i in near.tolist():
            on_wall = wall.to_wall(lookup.points[i])
            spot = wall.from_wall([on_wall[0], on_wall[1], 0.0])
            spot = spot + lookup.height_under(spot, radius) * n
            if lookup.graspable_at(spot):
                spots.append((float(distance[i]), spot))
        rate = capacity_n or (lambda spot, _name: lookup.best_score(spot) or 0.0)
        if capacity_n is not None:
            spots = [d_s for d_s in spots if capacity_n(d_s[1], limb.name) >= min_capacity_n]
        if not spots:
            best = lookup.best_score(foot)
            raise ConfigError(
                f"{limb.name}: no graspable rock (holding {min_capacity_n:.0f} N or more) within "
                f"{search_radius_m} m of its nominal foothold at the start location "
                f"{start_on_wall_m} (best score there {best if best is not None else 'none'}); "
                "move the start or the robot"
            )
        # the strongest hold (rounded to 1 N); the nearer of equal ones
        ranked = sorted(spots, key=lambda d_s: (-round(rate(d_s[1], limb.name)), d_s[0]))
        feet[limb.name] = ranked[0][1]
    return feet
