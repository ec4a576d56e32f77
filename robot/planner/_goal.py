"""Where the climb goes: a point on the wall, or "up by d metres" from where the base is."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

MAX_GOAL_DISTANCE_M = 50.0
"""The farthest goal [m] a plan accepts (a bound on the work, not on the wall)."""


def _in_plane(vector: FloatArray, outward: FloatArray) -> FloatArray:
    """``vector`` with its component along the unit ``outward`` removed."""
    return vector - float(vector @ outward) * outward


@dataclass(frozen=True)
class ClimbGoal:
    """A goal for the base centre on the wall [m, W]; reached within ``tolerance_m`` [m].

    Distances are measured in the wall's plane (the base's x-y plane): the base keeps its
    stand-off from the wall, so only where it is along the wall counts.
    """

    point_world: tuple[float, float, float]
    tolerance_m: float = 0.01

    def __post_init__(self) -> None:
        point = np.asarray(self.point_world, dtype=float)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ValueError(f"point_world must be a finite 3-vector, got {self.point_world!r}")
        if not (math.isfinite(self.tolerance_m) and 0.0 < self.tolerance_m <= 0.5):
            raise ValueError(f"tolerance_m must be in (0, 0.5] m, got {self.tolerance_m!r}")
        object.__setattr__(self, "point_world", tuple(float(v) for v in point))

    @staticmethod
    def up_by(T_world_base: ArrayLike, distance_m: float, tolerance_m: float = 0.01) -> ClimbGoal:
        """The goal ``distance_m`` [m] straight up the slope from the base at ``T_world_base``.

        Up-slope is the steepest ascent in the base's x-y plane (the wall's up direction).
        """
        if not (math.isfinite(distance_m) and 0.0 < distance_m <= MAX_GOAL_DISTANCE_M):
            raise ValueError(
                f"distance_m must be in (0, {MAX_GOAL_DISTANCE_M:g}] m, got {distance_m!r}"
            )
        T = np.asarray(T_world_base, dtype=float)
        return ClimbGoal(tuple(T[:3, 3] + distance_m * up_slope(T)), tolerance_m)  # type: ignore[arg-type]

    def offset_m(self, T_world_base: ArrayLike) -> FloatArray:
        """(3,) from the base centre to the goal [m, W], in the wall's plane."""
        T = np.asarray(T_world_base, dtype=float)
        return _in_plane(np.asarray(self.point_world) - T[:3, 3], T[:3, 2])

    def remaining_m(self, T_world_base: ArrayLike) -> float:
        """How far [m] the base still is from the goal, along the wall."""
        return float(np.linalg.norm(self.offset_m(T_world_base)))

    def reached(self, T_world_base: ArrayLike) -> bool:
        """Whether the base is within the tolerance of the goal."""
        return self.remaining_m(T_world_base) <= self.tolerance_m

    def direction(self, T_world_base: ArrayLike) -> FloatArray:
        """(3,) unit direction along the wall towards the goal (up-slope once reached)."""
        offset = self.offset_m(T_world_base)
        length = float(np.linalg.norm(offset))
        if length < 1e-9:
            return up_slope(np.asarray(T_world_base, dtype=float))
        return offset / length


def up_slope(T_world_base: FloatArray) -> FloatArray:
    """(3,) unit steepest-ascent direction in the base's x-y plane (the base's x on a wall
    with the robot upright; on a level floor, where no way is up, the base's x)."""
    outward = T_world_base[:3, 2]
    up = _in_plane(np.array([0.0, 0.0, 1.0]), outward)
    length = float(np.linalg.norm(up))
    if length < 1e-6:
        return np.asarray(T_world_base[:3, 0], dtype=float).copy()
    return up / length
