"""The low-level controller: base and limb motion in task space, turned into joint paths.

It keeps the frames (world W ↔ base B ↔ each limb) and asks the four limb controllers for IK
along every foot path, so a motion is checked for reach and joint limits over its whole length
before anything moves. Moving the base is moving every stance foot in B by the opposite
displacement, all limbs on one shared time scaling so the feet stay on the rock.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control import safety
from robot.control._limb_controller import LimbController, joint_velocity_limits
from robot.control._settings import ControlSettings
from robot.control._task_space import (
    point_world_to_base,
    samples_for,
    swing_foot_path,
    translated,
    unit,
    vector_world_to_base,
)
from robot.control._trajectory import JointPath, plan_joint_path, straight_line
from robot.control.commands import CommandResult
from robot.errors import UnreachableError
from robot.kinematics import limb_inverse

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
OK = CommandResult.ok()

MIN_NORMAL_FACING = float(np.cos(np.radians(80.0)))
"""Smallest base-z component of a foothold normal a palm can be put flat on."""


@dataclass(frozen=True)
class BaseMovePlan:
    """A timed base move: one path over ``joints`` (all 16), the end angles and base pose."""

    joints: tuple[str, ...]
    path: JointPath
    q_final: dict[str, FloatArray]
    T_world_base_final: FloatArray


@dataclass(frozen=True)
class JogStart:
    """Where a jog starts: the foot and palm normal in B, and the velocity in B [m/s]."""

    foot_base: FloatArray
    normal_base: FloatArray
    velocity_base: FloatArray


class LowLevelController:
    """Task-space motions of the base and the limbs (see the module docstring)."""

    def __init__(self, description: RobotDescription, settings: ControlSettings) -> None:
        self.description = description
        self.settings = settings
        self.limbs: dict[str, LimbController] = {
            limb.name: LimbController(
                limb,
                joint_velocity_limits(description, limb, settings.joint_speed_fraction),
                settings.joint_acceleration_rad_s2,
            )
            for limb in description.limbs
        }
        self.joint_limits = description.joint_limits()

    def solve_path(
        self, limb: str, feet: FloatArray, normals: FloatArray, q_start: FloatArray, what: str
    ) -> tuple[CommandResult, FloatArray | None]:
        """IK (M, 4) along a foot path in B, or the refusal: unreachable or which joint limit."""
        controller = self.limbs[limb]
        result, waypoints = safety.check_reach(
            limb, lambda: controller.solve_path(feet, normals, q_start), UnreachableError, what
        )
        if waypoints is None:
            # reachable with the joints past their limits? then say which joint
            try:
                q_free = limb_inverse(controller.limb, feet[-1], normals[-1], check_limits=False)
            except UnreachableError:
                return result, None
            named = dict(zip(controller.joint_names, np.asarray(q_free).tolist(), strict=True))
            limits = safety.check_joint_limits(named, self.joint_limits)
            return (limits if not limits.accepted else result), None
        for row in waypoints:
            named = dict(zip(controller.joint_names, row.tolist(), strict=True))
            limits = safety.check_joint_limits(named, self.joint_limits)
            if not limits.accepted:
                return limits, None
        return OK, waypoints

    def swing(
        self,
        limb: str,
        q_now: FloatArray,
        T_world_base: FloatArray,
        point_world: FloatArray,
        normal_world: FloatArray,
    ) -> tuple[CommandResult, tuple[tuple[str, JointPath], ...]]:
        """The timed phases (lift, transfer, descend) of a swing to a foothold [m, W].

        The foothold's outward normal must face the robot (within 80° of the base's z):
        a palm cannot grip a surface that faces away from it.
        """
        controller = self.limbs[limb]
        fk = controller.forward(q_now)
        normal_base = unit(vector_world_to_base(T_world_base, normal_world))
        if normal_base[2] < MIN_NORMAL_FACING:
            return CommandResult.refuse(
                "unreachable",
                f"{limb} cannot grip there: the surface normal is "
                f"{np.degrees(np.arccos(np.clip(normal_base[2], -1, 1))):.0f}° from the "
                "base's z and faces away from the robot",
            ), ()
        phases = swing_foot_path(
            fk.foot_in_base,
            fk.palm_normal_in_base,
            point_world_to_base(T_world_base, point_world),
            normal_base,
            clearance_m=self.settings.swing_clearance_m,
            spacing_m=self.settings.path_spacing_m,
        )
        segments: list[tuple[str, JointPath]] = []
        q_start = q_now
        for phase, feet, normals in phases:
            result, waypoints = self.solve_path(
                limb, feet, normals, q_start, f"the foothold ({phase})"
            )
            if waypoints is None:
                return result, ()
            segments.append((phase, controller.plan(waypoints)))
            q_start = waypoints[-1]
        return OK, tuple(segments)

    def base_move(
        self,
        q_by_limb: dict[str, FloatArray],
        T_world_base: FloatArray,
        displacement_world: FloatArray,
        min_duration_s: float = 0.0,
    ) -> tuple[CommandResult, BaseMovePlan | None]:
        """All four feet fixed on the rock while the base moves by ``displacement_world`` [m]."""
        distance = float(np.linalg.norm(displacement_world))
        displacement_base = vector_world_to_base(T_world_base, displacement_world)
        samples = samples_for(distance, self.settings.path_spacing_m)
        columns: list[FloatArray] = []
        joints: list[str] = []
        velocity_limits: list[FloatArray] = []
        q_final: dict[str, FloatArray] = {}
        for limb, controller in self.limbs.items():
            fk = controller.forward(q_by_limb[limb])
            feet = straight_line(fk.foot_in_base, fk.foot_in_base - displacement_base, samples)
            normals = np.repeat(fk.palm_normal_in_base[None], samples, 0)
            reach, waypoints = self.solve_path(limb, feet, normals, q_by_limb[limb],
                                               "its foothold")
            if waypoints is None:
                return CommandResult.refuse(
                    reach.code, f"moving the base by {100 * distance:.1f} cm: {reach.message}"
                ), None
            columns.append(waypoints)
            joints.extend(controller.joint_names)
            velocity_limits.append(controller.velocity_limit_rad_s)
            q_final[limb] = waypoints[-1]
        path = plan_joint_path(
            np.hstack(columns),
            np.concatenate(velocity_limits),
            self.settings.joint_acceleration_rad_s2,
            min_duration_s=min_duration_s,
        )
        plan = BaseMovePlan(
            tuple(joints), path, q_final, translated(T_world_base, displacement_world)
        )
        return OK, plan

    def jog(
        self, limb: str, q_now: FloatArray, T_world_base: FloatArray, velocity_world: FloatArray
    ) -> tuple[CommandResult, JogStart | None]:
        """Start a jog: refused if the foot cannot move 0.1 s further in that direction."""
        controller = self.limbs[limb]
        fk = controller.forward(q_now)
        velocity_base = vector_world_to_base(T_world_base, velocity_world)
        lookahead = fk.foot_in_base + velocity_base * 0.1
        reach, _ = safety.check_reach(
            limb,
            lambda: controller.solve(lookahead, fk.palm_normal_in_base),
            UnreachableError,
            "further in that direction",
        )
        if not reach.accepted:
            return reach, None
        return OK, JogStart(fk.foot_in_base, fk.palm_normal_in_base, velocity_base)
