"""What a grip on the map can be expected to hold, and whether a stance asks more of one.

The paper's grippers hold 150 N and 10 N·m on good pumice, less on poorer rock. The map
measures two things that grade a hold: its graspability score (how well the spine ring fits
the rock) and how much of the palm bears on the rock (the share of the scanned points under
the palm, within ``palm_radius_m`` along the wall, whose height lies within
``bearing_depth_m`` of the foot's). A hold is expected to carry ``F_max * q * b`` and
``M_max * q * b`` with ``q = (score - 50) / 50`` (nothing below a score of 50) and ``b`` the
bearing: the same grading the simulated world applies, computed here from the map alone.
The planner refuses a step whose carrying stance (least-norm statics) would load a grip beyond
``load_fraction`` (half) of that, since the world shares the load by stiffness, not by
least norm: the controller's stability margin counts half the *rated* grip
everywhere, so a poor start hold or a rounded top would otherwise be overloaded.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from robot._description import RobotDescription
from robot.statics import solve_stance

FloatArray = NDArray[np.float64]


class GripCapacityMap:
    """Expected holding force [N] and moment [N·m] of a grip at a point of the map."""

    def __init__(self, description: RobotDescription, terrain: Any, *,
                 bearing_depth_m: float = 0.008, load_fraction: float = 0.5) -> None:
        if not 0.0 < load_fraction <= 1.0:
            raise ValueError(f"load_fraction must be in (0, 1], got {load_fraction!r}")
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
        self.load_fraction = load_fraction

    def at(self, foot_world: ArrayLike) -> tuple[float, float, float, float]:
        """``(force_n, moment_nm, score, bearing)`` expected of a grip at ``foot_world``."""
        foot = np.asarray(foot_world, dtype=float)
        near = self.tree.query_ball_point(foot @ self.axes, self.palm_radius_m)
        if not near:
            return 0.0, 0.0, 0.0, 0.0
        score = float(np.max(self.score[near]))
        height = float(foot @ self.normal)
        bearing = float(np.mean(np.abs(self.heights[near] - height) <= self.bearing_depth_m))
        quality = max(0.0, min(1.0, (score - 50.0) / 50.0))
        return (self.force_n * quality * bearing, self.moment_nm * quality * bearing, score,
                bearing)

    def overload(
        self, description: RobotDescription, T_world_base: FloatArray, *,
        feet_world: Mapping[str, FloatArray], q_by_limb: Mapping[str, FloatArray],
        gravity_world: FloatArray, situation: str,
    ) -> str:
        """Why a grip of the stance ``feet_world`` would carry too much, or ``""``."""
        if not feet_world:
            return ""
        solution = solve_stance(description, T_world_base, dict(feet_world), gravity_world,
                                joint_positions=dict(q_by_limb))
        worst = ""
        worst_ratio = 0.0
        for limb, force in solution.foot_forces_world.items():
            capacity, _, score, bearing = self.at(feet_world[limb])
            load = float(np.linalg.norm(force))
            ratio = load / (self.load_fraction * capacity) if capacity > 0 else math.inf
            if ratio > 1.0 and ratio > worst_ratio:
                worst_ratio = ratio
                worst = (f"{limb}'s hold (score {score:.0f}, bearing {100 * bearing:.0f} %) "
                         f"would carry {load:.0f} N {situation}, over "
                         f"{100 * self.load_fraction:.0f} % of the ~{capacity:.0f} N it can hold")
        return worst
