"""What the planner reads of the robot: the estimated state, and which grips it counts on.

The planner plans from the estimate only (never the simulator's truth): the base pose, the
joint angles and each limb's grip state, as a :class:`robot.control.RobotState` or the
controller's own view carries them. :func:`counted_grips` is the one place that says which
grips a plan may stand on: the grips a pull test ``verified``, exactly the ones the
controller's release interlock and stability margin count (``COUNTED_STATES`` of
``robot.control._grip_belief``); an ``unverified`` or ``slipped`` grip is not stood on.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control import RobotState
from robot.control._grip_belief import COUNTED_STATES
from robot.control.commands import LIMB_NAMES

FloatArray = NDArray[np.float64]

COUNTED_GRIP_STATES: frozenset[str] = COUNTED_STATES
"""Grip states a plan stands on: the controller's counted ones (``verified``)."""


def counted_grips(grip: Mapping[str, str]) -> tuple[str, ...]:
    """The limbs whose grips a plan may count on, in limb order."""
    return tuple(limb for limb in LIMB_NAMES if grip.get(limb) in COUNTED_GRIP_STATES)


@dataclass(frozen=True)
class PlannerState:
    """The estimated robot a plan starts from (or predicts).

    Attributes
    ----------
    T_world_base : (4, 4) estimated base pose in W.
    positions_rad : every servo's position [rad] by name (joints and grippers).
    grip : each limb's grip state (``open|closing|unverified|verified|slipped|opening``).
    faults : servos with latched hardware errors and their flags.
    torque_enabled : whether the servos hold.
    goals_rad : every servo's goal [rad] by name (what the robot last commanded; a joint's
        goal minus its position is the load its compliant servo carries). Empty: the goals
        are taken to be the positions (a stance without preload).
    """

    T_world_base: FloatArray
    positions_rad: Mapping[str, float]
    grip: Mapping[str, str]
    faults: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    torque_enabled: bool = True
    goals_rad: Mapping[str, float] = field(default_factory=dict)

    @property
    def holding(self) -> tuple[str, ...]:
        """The grips a plan counts on (:func:`counted_grips`)."""
        return counted_grips(self.grip)

    def limb_q(self, description: RobotDescription, limb: str) -> FloatArray:
        """(4,) joint angles [rad] of one limb."""
        return np.array([self.positions_rad[j] for j in description.limb(limb).joint_names])

    def q_by_limb(self, description: RobotDescription) -> dict[str, FloatArray]:
        """(4,) joint angles [rad] of every limb."""
        return {limb: self.limb_q(description, limb) for limb in LIMB_NAMES}

    def limb_goal(self, description: RobotDescription, limb: str) -> FloatArray:
        """(4,) joint goals [rad] of one limb (its angles where no goal is known)."""
        names = description.limb(limb).joint_names
        return np.array([self.goals_rad.get(j, self.positions_rad[j]) for j in names])

    def goals_by_limb(self, description: RobotDescription) -> dict[str, FloatArray]:
        """(4,) joint goals [rad] of every limb."""
        return {limb: self.limb_goal(description, limb) for limb in LIMB_NAMES}

    def with_limb(
        self, description: RobotDescription, limb: str, q: FloatArray, grip: str,
        goal: FloatArray | None = None,
    ) -> PlannerState:
        """The state with ``limb`` at joint angles ``q`` (4,) [rad] and grip state ``grip``;
        ``goal`` (4,) [rad] its new goals (None: unchanged, or its angles if none is known)."""
        names = description.limb(limb).joint_names
        positions = dict(self.positions_rad)
        positions.update(zip(names, np.asarray(q).tolist(), strict=True))
        goals = dict(self.goals_rad)
        if goal is not None:
            goals.update(zip(names, np.asarray(goal).tolist(), strict=True))
        grips = dict(self.grip)
        grips[limb] = grip
        return replace(self, positions_rad=positions, grip=grips, goals_rad=goals)

    def with_base(
        self, description: RobotDescription, T_world_base: FloatArray,
        q_by_limb: Mapping[str, FloatArray],
        goals_by_limb: Mapping[str, FloatArray] | None = None,
    ) -> PlannerState:
        """The state after a base move: the new pose and every limb's new joint angles
        (and goals, when given)."""
        positions = dict(self.positions_rad)
        goals = dict(self.goals_rad)
        for limb, q in q_by_limb.items():
            positions.update(zip(description.limb(limb).joint_names, np.asarray(q).tolist(),
                                 strict=True))
        for limb, goal in (goals_by_limb or {}).items():
            goals.update(zip(description.limb(limb).joint_names, np.asarray(goal).tolist(),
                             strict=True))
        return replace(self, T_world_base=np.asarray(T_world_base, float).copy(),
                       positions_rad=positions, goals_rad=goals)


def state_from_robot(robot_state: RobotState) -> PlannerState:
    """A :class:`PlannerState` from a published :class:`robot.control.RobotState`."""
    limbs = robot_state.limbs
    return PlannerState(
        T_world_base=np.asarray(robot_state.T_world_base, dtype=float).copy(),
        positions_rad=robot_state.joint_positions(),
        grip={limb: limbs[limb].grip for limb in LIMB_NAMES if limb in limbs},
        faults=dict(robot_state.faults),
        torque_enabled=bool(robot_state.torque_enabled),
        goals_rad={name: joint.goal_rad for name, joint in robot_state.joints.items()},
    )
