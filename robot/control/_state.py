"""Immutable snapshots the robot system publishes: the robot's state and a foothold's preview."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robot.control._grip_belief import Bite, GripState


def frozen_array(values: object) -> NDArray[np.float64]:
    """A read-only float copy, so a snapshot cannot be changed through its arrays."""
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class JointTelemetry:
    """One servo in joint units (after the reducer); grippers are worm-wheel angles.

    ``torque_nm`` is the load torque from the present current; ``torque_margin_nm`` is
    ``torque_limit_nm - |torque_nm|`` (the limit is the joint's stall torque).
    ``power_w`` is the supply power the servo draws: I²R in its winding + the work its motor
    delivers when it drives the joint + its standby.
    ``fault`` names the latched hardware errors, or is empty.
    """

    name: str
    position_rad: float
    velocity_rad_s: float
    current_a: float
    torque_nm: float
    torque_limit_nm: float
    torque_margin_nm: float
    temperature_c: float
    power_w: float
    goal_rad: float
    torque_enabled: bool
    fault: tuple[str, ...] = ()


@dataclass(frozen=True)
class LimbTelemetry:
    """One limb's foot: where it is (W), whether it holds, and its grip state.

    ``contact`` is true while the gripper is closed on something (``unverified`` or
    ``verified``; only ``verified`` is counted on); ``drift_m`` is how far a closed foot's
    estimate has moved from where it closed, relative to the anchored feet [m]. ``bite`` is what
    the gripper felt closing (none / weak / firm), ``pull_test`` the last pull test's result,
    ``grip_reason`` the grip state's reason in words, ``load_nm`` the limb's measured joint
    load (torques less its own weight's, norm) [N·m].
    """

    limb: str
    contact: bool
    grip: GripState
    foot_world: tuple[float, float, float]
    gripper_closure: float
    drift_m: float = 0.0
    bite: Bite | None = None
    pull_test: str | None = None
    grip_reason: str = ""
    load_nm: float = 0.0


@dataclass(frozen=True)
class PrimitiveStatus:
    """The primitive being executed, its current phase and progress (0..1); ``detail`` says
    what a pull test measures at this step."""

    name: str
    limb: str | None
    phase: str
    progress: float
    detail: str = ""


@dataclass(frozen=True)
class RobotState:
    """One snapshot of the whole robot, immutable.

    ``sequence`` grows by one per published snapshot; ``timestamp_s`` is ``time.time()`` at
    publication and ``bus_age_s`` how old the servo readings were then [s]. ``T_world_base``
    (4, 4) is the estimated base pose (read-only). ``stability_margin_m`` is the gripping
    tumble stability margin of the firm grips now [m] (NaN with fewer than three; see
    ``robot/control/_grip_stability.py``). ``faults`` maps servo names (and ``"bus"`` when the
    chain has gone silent) to their flags.
    ``last_event`` says in words what the controller last did or refused on its own (a fault
    stop, a failed grip); empty if nothing happened. ``gripping`` are the verified grips (the
    only ones counted on); ``alerts`` maps a limb whose grip slipped (or ``"base"`` after a
    fall) to what happened and what to do, until it is re-gripped. ``total_power_w`` is the
    supply power the servos draw, from their measured currents and velocities (I²R + the work
    of a driving motor + standby at 12 V).
    """

    sequence: int
    timestamp_s: float
    joints: dict[str, JointTelemetry]
    total_power_w: float
    faults: dict[str, tuple[str, ...]]
    T_world_base: NDArray[np.float64]
    limbs: dict[str, LimbTelemetry]
    stability_margin_m: float
    swing_limb: str | None
    primitive: PrimitiveStatus | None
    torque_enabled: bool
    running: bool
    bus_age_s: float = 0.0
    last_event: str = ""
    gripping: tuple[str, ...] = field(default=())
    alerts: dict[str, str] = field(default_factory=dict)

    def joint_positions(self) -> dict[str, float]:
        """Present position [rad] of every servo, by name."""
        return {name: joint.position_rad for name, joint in self.joints.items()}


@dataclass(frozen=True)
class FootholdPreview:
    """What a :class:`~robot.control.commands.SetFoothold` would do, computed without moving.

    ``feasible`` means the swing would be accepted now; ``reachable`` only that the limb can
    put its palm there. ``code``/``reason`` say why not (``"ok"`` when feasible).
    ``torque_margins_nm`` are ``limit - |predicted torque|`` per joint of the stance carrying the
    robot during the swing; ``stability_margin_m`` that stance's tumble stability margin [m];
    ``graspability`` the terrain's score at the point (None without a terrain).
    """

    limb: str
    point_world: tuple[float, float, float]
    normal_world: tuple[float, float, float]
    reachable: bool
    feasible: bool
    code: str
    reason: str
    joint_positions_rad: dict[str, float] | None
    torque_margins_nm: dict[str, float]
    stability_margin_m: float | None
    graspability: float | None
    graspable: bool | None

    @property
    def min_torque_margin_nm(self) -> float | None:
        """The smallest joint torque margin [N·m], or None when none was predicted."""
        return min(self.torque_margins_nm.values()) if self.torque_margins_nm else None
