"""The wall frame: the one owner of the inclined wall's axes and the base-on-wall rotation.

The simulated wall and the synthetic field live in the world frame W (``docs/architecture.md``):
z up, the wall through W's origin containing W's x axis and rising at ``incline_deg``. Its axes:
x along W's x, up-slope ``u = (0, cos a, sin a)`` and outward normal ``n = (0, -sin a, cos a)``.
Wall coordinates ``(s, t, h)`` are along (x, u, n) [m]. A robot sitting on the wall has its base
x up-slope and its base z out of the wall (base y = n x u, to its left).

Everything that needs these axes (the simulated world, the synthetic field, the robot's start
pose, the console through the protocol) takes them from :class:`WallFrame`, so no module keeps
a copy of the trigonometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class WallFrame:
    """The inclined wall through W's origin.

    Parameters
    ----------
    incline_deg
        Incline from horizontal [deg], 0 (floor) to 90 (vertical wall).
    """

    incline_deg: float = 60.0

    def __post_init__(self) -> None:
        value = self.incline_deg
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"incline_deg must be a number of degrees, got {value!r}")
        if not (math.isfinite(value) and 0.0 <= value <= 90.0):
            raise ValueError(f"incline_deg must be within 0..90 degrees, got {value}")
        object.__setattr__(self, "incline_deg", float(value))

    @property
    def x_axis(self) -> FloatArray:
        """(3,) W's x axis, which the wall contains."""
        return np.array([1.0, 0.0, 0.0])

    @property
    def up_slope(self) -> FloatArray:
        """(3,) ``u = (0, cos a, sin a)``: up the wall, the climbing direction."""
        a = math.radians(self.incline_deg)
        return np.array([0.0, math.cos(a), math.sin(a)])

    @property
    def normal(self) -> FloatArray:
        """(3,) ``n = (0, -sin a, cos a)``: the wall's outward normal."""
        a = math.radians(self.incline_deg)
        return np.array([0.0, -math.sin(a), math.cos(a)])

    @property
    def rotation(self) -> FloatArray:
        """(3, 3) rotation whose columns are x, u, n in W: ``p_world = R @ (s, t, h)``."""
        return np.column_stack([self.x_axis, self.up_slope, self.normal])

    @property
    def base_rotation(self) -> FloatArray:
        """(3, 3) ``R_world_base`` of a robot on the wall: base x up-slope, z out of the wall."""
        u, n = self.up_slope, self.normal
        return np.column_stack([u, np.cross(n, u), n])

    def to_wall(self, points_world: ArrayLike) -> FloatArray:
        """``(..., 3)`` points [m, W] -> wall coordinates ``(s, t, h)`` [m]."""
        return np.asarray(points_world, dtype=float) @ self.rotation

    def from_wall(self, points_wall: ArrayLike) -> FloatArray:
        """``(..., 3)`` wall coordinates ``(s, t, h)`` [m] -> points [m, W]."""
        return np.asarray(points_wall, dtype=float) @ self.rotation.T

    def height(self, points_world: ArrayLike) -> FloatArray | float:
        """Height [m] of points [m, W] above the wall plane, along ``n`` (``(...)``)."""
        out = np.asarray(points_world, dtype=float) @ self.normal
        return float(out) if np.ndim(out) == 0 else out

    def base_pose(self, s_m: float, t_m: float, height_m: float) -> FloatArray:
        """4x4 ``T_world_base`` with the base centre at wall coordinates (s, t, height)."""
        T = np.eye(4)
        T[:3, :3] = self.base_rotation
        T[:3, 3] = self.from_wall([s_m, t_m, height_m])
        return T
