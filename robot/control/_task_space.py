"""Frames for task-space control: world W ↔ base B, and the foot paths of each primitive.

Every function is pure numpy. Points and directions carry their frame in their names; a pose
``T_world_base`` (4, 4) maps base coordinates to world coordinates.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot.control._trajectory import straight_line

FloatArray = NDArray[np.float64]


def point_world_to_base(T_world_base: FloatArray, point_world: ArrayLike) -> FloatArray:
    """A point [m] given in W, expressed in B."""
    rotation, origin = T_world_base[:3, :3], T_world_base[:3, 3]
    return np.asarray(rotation.T @ (np.asarray(point_world, dtype=float) - origin))


def point_base_to_world(T_world_base: FloatArray, point_base: ArrayLike) -> FloatArray:
    """A point [m] given in B, expressed in W."""
    rotation, origin = T_world_base[:3, :3], T_world_base[:3, 3]
    return np.asarray(rotation @ np.asarray(point_base, dtype=float) + origin)


def vector_world_to_base(T_world_base: FloatArray, vector_world: ArrayLike) -> FloatArray:
    """A direction or velocity given in W, expressed in B (rotation only)."""
    return np.asarray(T_world_base[:3, :3].T @ np.asarray(vector_world, dtype=float))


def vector_base_to_world(T_world_base: FloatArray, vector_base: ArrayLike) -> FloatArray:
    """A direction or velocity given in B, expressed in W (rotation only)."""
    return np.asarray(T_world_base[:3, :3] @ np.asarray(vector_base, dtype=float))


def translated(T_world_base: FloatArray, displacement_world: ArrayLike) -> FloatArray:
    """The base pose moved by ``displacement_world`` [m, W], orientation unchanged."""
    moved = np.array(T_world_base, dtype=float)
    moved[:3, 3] += np.asarray(displacement_world, dtype=float)
    return moved


def stance_feet_after_base_move(
    feet_in_base: dict[str, FloatArray], displacement_base: ArrayLike
) -> dict[str, FloatArray]:
    """Where fixed feet appear in B after the base moves by ``displacement_base`` [m, B].

    Moving the base by ``d`` over feet that stay on the rock is moving every foot by ``-d``
    in the base frame.
    """
    shift = np.asarray(displacement_base, dtype=float)
    return {limb: np.asarray(p, dtype=float) - shift for limb, p in feet_in_base.items()}


def unit(vector: ArrayLike) -> FloatArray:
    """``vector`` normalised; ``ValueError`` for a zero vector."""
    v = np.asarray(vector, dtype=float)
    length = float(np.linalg.norm(v))
    if length < 1e-12:
        raise ValueError("a direction must not be the zero vector")
    return v / length


def slerp_directions(start: ArrayLike, end: ArrayLike, samples: int) -> FloatArray:
    """``samples`` unit directions (samples, 3) turning evenly from ``start`` to ``end``."""
    a, b = unit(start), unit(end)
    angle = math.acos(min(1.0, max(-1.0, float(a @ b))))
    weights = np.linspace(0.0, 1.0, samples)
    if angle < 1e-9:
        return np.repeat(a[None, :], samples, axis=0)
    if math.pi - angle < 1e-6:  # opposite: turn about any perpendicular axis
        axis = unit(np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]))
        b_perp = np.cross(axis, a)
        return np.array([math.cos(angle * w) * a + math.sin(angle * w) * b_perp for w in weights])
    sin_angle = math.sin(angle)
    return np.array(
        [
            (math.sin((1 - w) * angle) * a + math.sin(w * angle) * b) / sin_angle
            for w in weights
        ]
    )


def samples_for(length_m: float, spacing_m: float, minimum: int = 3) -> int:
    """How many evenly spaced samples a straight path of ``length_m`` needs at ``spacing_m``."""
    return max(minimum, int(math.ceil(length_m / spacing_m)) + 1)


def swing_foot_path(
    foot_start_base: ArrayLike,
    normal_start_base: ArrayLike,
    foot_goal_base: ArrayLike,
    normal_goal_base: ArrayLike,
    *,
    clearance_m: float,
    spacing_m: float = 0.005,
) -> list[tuple[str, FloatArray, FloatArray]]:
    """The three phases of a swing, each ``(name, feet (M, 3) [m, B], palm normals (M, 3))``.

    ``lift``: straight out along the start surface's normal by ``clearance_m``. ``transfer``:
    straight to ``clearance_m`` above the foothold along its normal, the palm turning from the
    old surface's normal to the new one on the way. ``descend``: along the foothold normal onto
    the foothold, palm aligned.
    """
    p0 = np.asarray(foot_start_base, dtype=float)
    n0 = unit(normal_start_base)
    pg = np.asarray(foot_goal_base, dtype=float)
    ng = unit(normal_goal_base)
    lifted = p0 + clearance_m * n0
    above = pg + clearance_m * ng
    phases: list[tuple[str, FloatArray, FloatArray]] = []
    count = samples_for(clearance_m, spacing_m)
    phases.append(("lift", straight_line(p0, lifted, count), np.repeat(n0[None], count, 0)))
    count = samples_for(float(np.linalg.norm(above - lifted)), spacing_m)
    transfer = straight_line(lifted, above, count)
    phases.append(("transfer", transfer, slerp_directions(n0, ng, count)))
    count = samples_for(clearance_m, spacing_m)
    phases.append(("descend", straight_line(above, pg, count), np.repeat(ng[None], count, 0)))
    return phases
