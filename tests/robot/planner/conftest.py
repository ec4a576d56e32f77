"""A wall with known holds for the planner: a flat 60° wall scored by hand (no open3d)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from robot import RobotDescription, load_robot_description
from robot.control import wall_base_pose
from robot.kinematics import limb_inverse
from robot.planner import PlannerState

INCLINE_DEG = 60.0


def wall_axes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = math.radians(INCLINE_DEG)
    return (np.array([1.0, 0.0, 0.0]), np.array([0.0, math.cos(a), math.sin(a)]),
            np.array([0.0, -math.sin(a), math.cos(a)]))


def flat_terrain(spacing_m: float = 0.01, score: float = 95.0, *,
                 holes: list[tuple[float, float, float]] | None = None,
                 extent_m: tuple[float, float] = (1.2, 2.0)) -> SimpleNamespace:
    """A scored flat wall in W: a grid of points, graspable (``score`` >= 90) except inside
    ``holes`` (s, t, radius) [m], where they score 20."""
    x, u, n = wall_axes()
    s, t = np.meshgrid(np.arange(-extent_m[0] / 2, extent_m[0] / 2, spacing_m),
                       np.arange(-0.6, extent_m[1] - 0.6, spacing_m), indexing="ij")
    s, t = s.ravel(), t.ravel()
    scores = np.full(s.shape, score)
    for hs, ht, radius in holes or []:
        scores[np.hypot(s - hs, t - ht) < radius] = 20.0
    points = s[:, None] * x + t[:, None] * u
    return SimpleNamespace(
        points_input=points.astype(np.float32),
        points_plane=np.column_stack([s, t, np.zeros_like(s)]),
        score=scores.astype(int), score_float=scores, graspable=scores >= 90.0,
        rotation=np.column_stack([x, np.cross(n, x), n]),
    )


@pytest.fixture(scope="session")
def description() -> RobotDescription:
    return load_robot_description()


def standing_state(description: RobotDescription, grip: dict[str, str] | None = None
                   ) -> PlannerState:
    """The robot in its nominal stance on the flat wall at W's origin, feet on the wall."""
    T = wall_base_pose(description, INCLINE_DEG)
    positions: dict[str, float] = {}
    for limb in description.limbs:
        q = limb.nominal_stance.as_array()
        positions.update(zip(limb.joint_names, q.tolist(), strict=True))
        positions[limb.gripper_name] = description.gripper.closed_joint_rad
    grips = {limb.name: "verified" for limb in description.limbs}
    grips.update(grip or {})
    return PlannerState(T, positions, grips)


def foot_on_wall(description: RobotDescription, state: PlannerState, limb: str,
                 point_world: np.ndarray) -> PlannerState:
    """``state`` with ``limb``'s foot put at ``point_world`` by IK (the palm flat on the wall)."""
    T = state.T_world_base
    q = limb_inverse(description.limb(limb), T[:3, :3].T @ (point_world - T[:3, 3]),
                     np.array([0.0, 0.0, 1.0]))
    return state.with_limb(description, limb, q, state.grip[limb])
