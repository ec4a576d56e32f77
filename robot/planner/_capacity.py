"""What a grip on the map can be expected to hold, and whether a stance asks more of one.

The paper's grippers hold 150 N and 10 N·m on good pumice, less on poorer rock. The map
measures two things that grade a hold: its graspability score (how well the spine ring fits
the rock) and how much of the palm bears on the rock (the share of the scanned points under
the palm, within ``palm_radius_m`` along the wall, whose height lies within
``bearing_depth_m`` of the foot's). A hold is expected to carry ``F_max * q * b`` and
``M_max * q * b`` with ``q = (score - 50) / 50`` (nothing below a score of 50) and ``b`` the
bearing: the same grading the simulated world applies, computed here from the map alone.
The planner refuses a step whose predicted grip loads come within ``load_margin`` (20 %) of
a hold's capacity, force or tilting moment. The loads are predicted the way the stance really
shares them, by stiffness (:mod:`robot.planner._chain_load`: the compliant servos, the goals
the robot commanded, its kinematics), not by least norm: the newest grip carries almost
nothing until the base sags onto it, an old one much more than an even share. A hold is
rated by the poorest spot within ``placement_error_m`` (3 mm) of where the estimate puts the
foot, and within ``height_error_m`` (2 mm) deeper or higher: a foot lands a few millimetres
from where it was sent, and off a rock's top the bearing, so the capacity, falls steeply
(seed 5: a foot estimated 2.6 mm higher than it was held 57 N, not the 127 N rated there,
and slipped at 62 N). With today's estimator the estimated feet were -1.8 to +1.4 mm off the
world's along the wall's normal and at most 2.3 mm along the wall over 108 grips of seeds 0
and 1's 3 m walls: 3 mm and 2 mm cover that (rated within 3 mm in height, the world held at
least 0.98 of the rating; 3 mm left 519 of seed 0's 1493 holds rated 76 N, 2 mm 715).

A new hold must be rated for at least ``min_hold_fraction`` (half) of the robot's weight (a
cheap screen), and for what it would carry once any other limb lets go next, with the margin
(:meth:`new_hold_overload`, predicted by ``StepChecks`` on the stance after the grip): a grip
of the three left carries up to about two thirds of the weight (61 N of the 95 N predicted
on seed 0's 3 m wall); with the bar alone a hold rated 52 N was taken, and from then on no
other limb could let go (seed 0: every release of limb_0 or limb_1 would have loaded it to
44-53 N). A new hold is rated over ``placement_error_m + landing_error_m``
(6 mm) along the wall and ``height_error_m + landing_height_error_m`` (3 mm) in and out of
it: the foot lands a millimetre or two from where it was sent and is then rated where the
estimate puts it (seed 1: limb_2's hold, rated 76 N or more where it was chosen, was rated
41 N around the estimated foot 1.6 mm away, the world holding 99 N; seed 0: limb_1's new
hold, estimated 1.4 mm higher than the foot, 37 N, the world 124 N).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from robot._description import RobotDescription
from robot.planner._chain_load import GripLoads

FloatArray = NDArray[np.float64]

_MEMO_SIZE = 20_000
"""Ratings remembered (a wall's holds, and the feet of the stances planned from)."""


class GripCapacityMap:
    """Expected holding force [N] and moment [N·m] of a grip at a point of the map."""

    def __init__(self, description: RobotDescription, terrain: Any, *,
                 bearing_depth_m: float = 0.008, load_margin: float = 0.2,
                 placement_error_m: float = 0.003, height_error_m: float = 0.002,
                 min_hold_fraction: float = 0.5, landing_error_m: float = 0.003,
                 landing_height_error_m: float = 0.001) -> None:
        if not 0.0 <= load_margin < 1.0:
            raise ValueError(f"load_margin must be in [0, 1), got {load_margin!r}")
        points = np.asarray(terrain.points_input, dtype=float)
        rotation = np.asarray(terrain.rotation, dtype=float)
        self.normal = rotation[:, 2] / np.linalg.norm(rotation[:, 2])
        self.axes = rotation[:, :2] / np.linalg.norm(rotation[:, :2], axis=0)
        raw = getattr(terrain, "score_float", None)
        self.score = np.asarray(terrain.score if raw is None else raw, dtype=float)
        self.heights = points @ self.normal
        self.tree = cKDTree(points @ self.axes)
        self.palm_radius_m = description.gripper.grasp_search_radius_m
        self.bearing_depth_m = bearing_depth_m
        self.force_n = description.gripper.holding_force_n
        self.moment_nm = description.gripper.holding_moment_nm
        for name, value in (("placement_error_m", placement_error_m),
                            ("height_error_m", height_error_m),
                            ("landing_error_m", landing_error_m),
                            ("landing_height_error_m", landing_height_error_m)):
            if not 0.0 <= value <= 0.05:
                raise ValueError(f"{name} must be in [0, 0.05] m, got {value!r}")
        self.height_error_m = height_error_m
        self.landing_error_m = landing_error_m
        """How far [m] a foot may land from the foothold it was sent to: a new hold is rated
        by its poorest spot within ``placement_error_m + landing_error_m`` (the rating made
        once it grips is centred where it landed, as the estimate puts it)."""
        self.landing_height_error_m = landing_height_error_m
        """How much higher or deeper [m] the estimate may put a landed foot than the foothold
        (measured: -1.8 to +1.4 mm on seeds 0 and 1's 3 m walls, the estimate's error, part of
        which ``height_error_m`` covers): a new hold is also rated
        ``height_error_m + landing_height_error_m`` in and out of the wall."""
        self.load_margin = load_margin
        if not 0.0 <= min_hold_fraction <= 2.0:
            raise ValueError(f"min_hold_fraction must be in [0, 2], got {min_hold_fraction!r}")
        self.min_hold_fraction = min_hold_fraction
        self.min_hold_n = min_hold_fraction * description.total_mass_kg * 9.81
        """The least force capacity [N] a new hold is chosen with."""
        self._worst: dict[tuple[float, float, float, bool],
                          tuple[float, float, float, float]] = {}
        self.placement_error_m = placement_error_m
        """How far [m] a foot may be from where the estimate puts it: a hold is rated by the
        poorest spot within this of the foot (capacity falls steeply off a rock's top)."""
        """A grip may be loaded to ``1 - load_margin`` of its expected capacity."""

    def at(self, foot_world: ArrayLike) -> tuple[float, float, float, float]:
        """``(force_n, moment_nm, score, bearing)`` expected of a grip at ``foot_world``."""
        foot = np.asarray(foot_world, dtype=float).reshape(1, 3)
        return self._rate(foot, self.tree.query_ball_point(foot @ self.axes,
                                                           self.palm_radius_m))[0]

    def _rate(self, feet: FloatArray, near: Any) -> list[tuple[float, float, float, float]]:
        """:meth:`at` of every row of ``feet`` (N, 3), given the points under each palm."""
        rated = []
        for foot, under in zip(feet, near, strict=True):
            if not under:
                rated.append((0.0, 0.0, 0.0, 0.0))
                continue
            score = float(np.max(self.score[under]))
            height = float(foot @ self.normal)
            bearing = float(np.mean(np.abs(self.heights[under] - height)
                                    <= self.bearing_depth_m))
            quality = max(0.0, min(1.0, (score - 50.0) / 50.0))
            rated.append((self.force_n * quality * bearing, self.moment_nm * quality * bearing,
                          score, bearing))
        return rated

    def at_worst(self, foot_world: ArrayLike, *, landing: bool = False
                 ) -> tuple[float, float, float, float]:
        """:meth:`at` at the poorest (by force capacity) of the foot, eight spots
        ``placement_error_m`` around it in the wall plane and two ``height_error_m`` in and out
        of the wall (the bearing counts the rock within a few millimetres of the palm's height,
        so a foot a little deeper or higher than estimated bears differently). ``landing``:
        a foothold not yet gripped, also eight spots ``placement_error_m + landing_error_m``
        around it and two ``height_error_m + landing_height_error_m`` in and out of the wall
        (the foot lands that far off, and is then rated where the estimate puts it)."""
        foot = np.asarray(foot_world, dtype=float)
        key = (float(foot[0]), float(foot[1]), float(foot[2]), landing)
        known = self._worst.get(key)
        if known is not None:  # the same hold is rated again for every stance it is near
            return known
        radii = [self.placement_error_m]
        heights = [self.height_error_m]
        if landing:
            radii.append(self.placement_error_m + self.landing_error_m)
            heights.append(self.height_error_m + self.landing_height_error_m)
        spots = [foot]
        spots += [foot + radius * (math.cos(angle) * self.axes[:, 0]
                                   + math.sin(angle) * self.axes[:, 1])
                  for radius in radii if radius > 0.0
                  for angle in np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False).tolist()]
        spots += [foot + sign * height * self.normal for height in heights if height > 0.0
                  for sign in (-1.0, 1.0)]
        feet = np.array(spots)
        # one query for every spot (the height spots share the palm's points with the foot)
        rated = self._rate(feet, self.tree.query_ball_point(feet @ self.axes,
                                                            self.palm_radius_m))
        worst = rated[0]
        for each in rated[1:]:
            if each[0] < worst[0]:
                worst = each
        if len(self._worst) >= _MEMO_SIZE:
            self._worst.clear()
        self._worst[key] = worst
        return worst

    def too_weak(self, foot_world: ArrayLike) -> str:
        """Why a new hold at ``foot_world`` is too weak to stand on, or ``""``."""
        force, _, score, bearing = self.at_worst(foot_world, landing=True)
        if force >= self.min_hold_n:
            return ""
        reach = self.placement_error_m + self.landing_error_m
        return (f"the hold (score {score:.0f}, bearing {100 * bearing:.0f} %) is rated "
                f"{force:.0f} N within {1000 * reach:.0f} mm of it, under the "
                f"{self.min_hold_n:.0f} N ({100 * self.min_hold_fraction:.0f} % of the "
                "robot's weight) a new grip needs")

    def new_hold_overload(
        self, loads: GripLoads, limb: str, foothold_world: ArrayLike, situation: str
    ) -> str:
        """Why ``limb``'s new hold at ``foothold_world`` would carry its predicted ``loads``
        within the margin of its rating where the foot may land, or ``""``."""
        force_cap, moment_cap, score, bearing = self.at_worst(foothold_world, landing=True)
        allowed = 1.0 - self.load_margin
        load, tilt = loads.load_n(limb), loads.tilt_nm(limb)
        if load <= allowed * force_cap and tilt <= allowed * moment_cap:
            return ""
        what = (f"{load:.0f} N of the ~{force_cap:.0f} N" if load / max(force_cap, 1e-9)
                >= tilt / max(moment_cap, 1e-9) else f"{tilt:.1f} N·m of the ~{moment_cap:.1f} N·m")
        return (f"{limb}'s new hold (score {score:.0f}, bearing {100 * bearing:.0f} %) would "
                f"carry {what} it can hold {situation} (the stiffness-shared load must stay "
                f"{100 * self.load_margin:.0f} % below it)")

    def overload(
        self, loads: GripLoads, feet_world: Mapping[str, FloatArray], situation: str
    ) -> str:
        """Why a grip of the predicted ``loads`` would come within the margin of its
        capacity (the worst one, in words), or ``""``. ``feet_world`` are the grips' places."""
        return self.overloaded(loads, feet_world, situation)[1]

    def overloaded(
        self, loads: GripLoads, feet_world: Mapping[str, FloatArray], situation: str
    ) -> tuple[str | None, str]:
        """The limb whose grip :meth:`overload` names (None when none) and the words."""
        worst_limb: str | None = None
        worst = ""
        worst_ratio = 0.0
        allowed = 1.0 - self.load_margin
        for limb in loads.foot_forces:
            force_cap, moment_cap, score, bearing = self.at_worst(feet_world[limb])
            load, tilt = loads.load_n(limb), loads.tilt_nm(limb)
            ratios = (load / (allowed * force_cap) if force_cap > 0 else math.inf,
                      tilt / (allowed * moment_cap) if moment_cap > 0 else math.inf)
            ratio = max(ratios)
            if ratio > 1.0 and ratio > worst_ratio:
                worst_ratio, worst_limb = ratio, limb
                what = (f"{load:.0f} N of the ~{force_cap:.0f} N" if ratios[0] >= ratios[1]
                        else f"{tilt:.1f} N·m of the ~{moment_cap:.1f} N·m")
                worst = (f"{limb}'s hold (score {score:.0f}, bearing {100 * bearing:.0f} %) "
                         f"would carry {what} it can hold {situation} (the stiffness-shared "
                         f"load must stay {100 * self.load_margin:.0f} % below it)")
        return worst_limb, worst
