"""The rock as the robot knows it (wall plane + scored map), and the checks made against it:
footholds inside the rock or off the scan, base moves that bring the body into the rock."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import robot
from robot.control import ControlSettings, safety
from robot.control._high_level import ControlView, HighLevelController
from robot.control._system import wall_base_pose
from robot.control._terrain import KnownSurface, WallFrame
from robot.control.commands import REFUSAL_CODES
from robot.kinematics import limb_forward

WALL = WallFrame(60.0)
X, UP, N = WALL.x_axis, WALL.up_slope, WALL.normal
BLOCK_HEIGHT_M = 0.05


def wall_points(spacing_m: float = 0.005, extent_m: float = 0.45) -> np.ndarray:
    """A flat scanned patch of the wall plane (W), ``extent_m`` each way from the origin."""
    xs = np.arange(-extent_m, extent_m, spacing_m)
    grid_x, grid_u = np.meshgrid(xs, xs, indexing="ij")
    return grid_x.reshape(-1, 1) * X + grid_u.reshape(-1, 1) * UP


def scored(points: np.ndarray) -> SimpleNamespace:
    score = np.full(len(points), 95, dtype=np.int32)
    return SimpleNamespace(points_input=points.astype(np.float32), score=score,
                           score_float=score.astype(float), graspable=score >= 90)


def block_terrain(centre_x_u: tuple[float, float], half_m: float,
                  height_m: float = BLOCK_HEIGHT_M) -> SimpleNamespace:
    """The flat patch with a rock block (its top ``height_m`` above the wall) at a place."""
    points = wall_points()
    x, u = points @ X, points @ UP
    on = (np.abs(x - centre_x_u[0]) <= half_m) & (np.abs(u - centre_x_u[1]) <= half_m)
    points[on] += height_m * N
    return scored(points)


def test_the_surface_under_a_point_is_the_map_or_the_wall_and_unknown_off_the_scan():
    bare = KnownSurface(60.0, palm_radius_m=0.015)
    assert bare.height_under(0.3 * UP) == 0.0 and not bare.scanned
    assert bare.depth_below_surface(0.3 * UP - 0.10 * N) == pytest.approx(0.10)
    mapped = KnownSurface(60.0, block_terrain((0.0, 0.3), 0.03), palm_radius_m=0.015)
    assert mapped.height_under(0.3 * UP) == pytest.approx(BLOCK_HEIGHT_M, abs=1e-6)
    assert mapped.depth_below_surface(0.3 * UP) == pytest.approx(BLOCK_HEIGHT_M, abs=1e-6)
    assert mapped.depth_below_surface(0.1 * UP) == pytest.approx(0.0, abs=1e-6)
    assert mapped.height_under(0.55 * UP) == 0.0  # bare wall next to the scan: the wall plane
    assert mapped.height_under(1.0 * UP) is None  # far from every scanned point


def test_box_clearance_counts_the_rock_under_the_footprint_only():
    description = robot.load_robot_description()
    T = wall_base_pose(description)
    size = description.base.size_m
    bare = KnownSurface(60.0, palm_radius_m=0.015)
    standoff = float(T[:3, 3] @ N)
    assert bare.box_clearance_m(T, size) == pytest.approx(standoff - size[2] / 2)
    under = KnownSurface(60.0, block_terrain((0.0, 0.0), 0.05), palm_radius_m=0.015)
    assert under.box_clearance_m(T, size) == pytest.approx(
        standoff - size[2] / 2 - BLOCK_HEIGHT_M, abs=1e-6)
    beside = KnownSurface(60.0, block_terrain((0.0, 0.2), 0.05), palm_radius_m=0.015)
    assert beside.box_clearance_m(T, size) == pytest.approx(standoff - size[2] / 2)


def test_foothold_refusals_say_how_deep_and_why():
    inside = safety.check_foothold_surface("limb_0", 0.10, 0.02, scanned=False)
    assert inside.code == "inside_terrain" and "10.0 cm inside the rock" in inside.message
    off = safety.check_foothold_surface("limb_0", None, 0.02, scanned=True)
    assert off.code == "off_scan" and "off the scanned terrain" in off.message
    assert safety.check_foothold_surface("limb_0", 0.015, 0.02, scanned=True).accepted
    assert safety.check_foothold_surface("limb_0", -0.05, 0.02, scanned=True).accepted
    assert {"inside_terrain", "off_scan", "terrain_clearance"} <= REFUSAL_CODES


def test_base_clearance_keeps_the_required_gap_or_at_least_the_present_one():
    refused = safety.check_base_clearance(-0.01, 0.085, 0.02, 0.095)
    assert refused.code == "terrain_clearance" and "into the rock" in refused.message
    assert safety.check_base_clearance(0.035, 0.085, 0.02, 0.05).accepted
    close = safety.check_base_clearance(0.012, 0.015, 0.02, 0.01)
    assert close.code == "terrain_clearance" and "within 1.2 cm" in close.message
    assert safety.check_base_clearance(0.016, 0.015, 0.02, 0.01).accepted  # backing away


def test_a_base_path_is_checked_along_its_whole_length_not_only_at_its_ends():
    """A slanting move toward the wall over a rock that the body covers only part of the way:
    both ends keep 2 cm, the middle does not."""
    description = robot.load_robot_description()
    T = wall_base_pose(description)
    bottom = float(T[:3, 3] @ N) - description.base.size_m[2] / 2  # 8.5 cm over the wall
    # a ridge under the body's lower edge at the start; the move slides the body up-slope
    # off it while lowering it 5.5 cm toward the wall
    half = description.base.size_m[0] / 2
    ridge = block_terrain((0.0, -half + 0.01), 0.01, height_m=bottom - 0.03)
    controller = HighLevelController(
        description, ControlSettings(),
        surface=KnownSurface(60.0, ridge, palm_radius_m=0.015),
    )
    move = 0.05 * UP - 0.055 * N
    surface = controller.surface
    size = description.base.size_m
    ends = [surface.box_clearance_m(T, size),
            surface.box_clearance_m(T @ _shift(move), size)]
    assert min(ends) >= 0.02
    result = controller.check_base_path(T, move)
    assert result.code == "terrain_clearance", result.message
    assert controller.check_base_path(T, 0.05 * UP).accepted


def _shift(displacement_world: np.ndarray) -> np.ndarray:
    """A pure translation as a 4x4 (world frame: applied on the left of a pose)."""
    T = np.eye(4)
    T[:3, 3] = displacement_world
    return T


def test_a_foothold_picked_in_a_dip_is_sent_to_where_the_palm_rests():
    """A point on the wall plane 1 cm beside a 12 mm block, within the palm's radius of it:
    the palm rests on the block, so the swing ends there, not 12 mm into the rock."""
    description = robot.load_robot_description()
    T = wall_base_pose(description)
    limb = description.limb("limb_0")
    positions = {}
    for each in description.limbs:
        positions.update(zip(each.joint_names, each.nominal_stance.as_array().tolist(),
                             strict=True))
        positions[each.gripper_name] = -1.2566
    foot = T[:3, :3] @ limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base + T[:3, 3]
    target = foot + 0.03 * UP - float((foot + 0.03 * UP) @ N) * N  # on the wall plane
    x, u = float(target @ X), float(target @ UP)
    block = block_terrain((x + 0.02, u), 0.01, height_m=0.012)  # its edge 1 cm from the point
    controller = HighLevelController(description, ControlSettings(),
                                     surface=KnownSurface(60.0, block, palm_radius_m=0.015))
    grip = {name: "verified" for name in ("limb_1", "limb_2", "limb_3")} | {"limb_0": "open"}
    view = ControlView(0.0, positions, T, grip)
    plan = controller.plan_swing("limb_0", target, N, view)
    assert plan.result.accepted, plan.result.message
    landed = T[:3, :3] @ limb_forward(limb, plan.q_goal).foot_in_base + T[:3, 3]
    assert float(landed @ N) == pytest.approx(0.012, abs=1e-3)  # on the block's top
    assert np.linalg.norm((landed - target) - float((landed - target) @ N) * N) < 1e-3
