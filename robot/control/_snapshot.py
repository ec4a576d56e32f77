"""Building the immutable :class:`RobotState` from one tick's readings and estimate."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace

from robot._description import RobotDescription
from robot.bus import JointStates
from robot.control._primitives import Primitive
from robot.control._state import (
    JointTelemetry,
    LimbTelemetry,
    PrimitiveStatus,
    RobotState,
    frozen_array,
)
from robot.control._state_estimator import Estimate
from robot.control.commands import LIMB_NAMES

NOMINAL_VOLTAGE_V = 12.0
"""Supply voltage assumed for the power figure when a servo reports none [V]."""


def servo_torque_limits_nm(description: RobotDescription) -> dict[str, float]:
    """Stall torque at the joint side of every servo [N·m] (grippers: at the worm wheel)."""
    limits = {name: description.stall_torque_joint_nm(name) for name in description.joint_names}
    gripper = description.gripper
    stall = description.servo_model(gripper.model).stall_torque_nm
    for limb in description.limbs:
        limits[limb.gripper_name] = stall * gripper.worm_reduction * gripper.worm_efficiency
    return limits


def build_state(
    *,
    description: RobotDescription,
    sequence: int,
    states: JointStates,
    estimate: Estimate,
    faults: Mapping[str, tuple[str, ...]],
    goals: Mapping[str, float],
    torque_limits_nm: Mapping[str, float],
    torque_enabled: bool,
    swing_limb: str | None,
    primitive: Primitive | None,
    now_s: float,
    last_event: str,
) -> RobotState:
    """One snapshot: per-servo telemetry (power = voltage x |current|), limbs, pose, status."""
    joints: dict[str, JointTelemetry] = {}
    total_power = 0.0
    for name, position in states.positions_rad.items():
        current = states.currents_a[name]
        power = abs(states.voltages_v.get(name, NOMINAL_VOLTAGE_V) * current)
        total_power += power
        torque = states.torques_nm[name]
        limit = torque_limits_nm[name]
        joints[name] = JointTelemetry(
            name=name,
            position_rad=position,
            velocity_rad_s=states.velocities_rad_s[name],
            current_a=current,
            torque_nm=torque,
            torque_limit_nm=limit,
            torque_margin_nm=limit - abs(torque),
            temperature_c=states.temperatures_c[name],
            power_w=power,
            goal_rad=goals.get(name, position),
            torque_enabled=torque_enabled and name not in faults,
            fault=tuple(faults.get(name, ())),
        )
    gripper = description.gripper
    limbs = {}
    for limb in LIMB_NAMES:
        horn = states.positions_rad[f"{limb}_gripper"] * gripper.worm_reduction * gripper.sign
        foot = estimate.feet_world[limb]
        limbs[limb] = LimbTelemetry(
            limb=limb,
            contact=estimate.contact[limb],
            grip=estimate.grip[limb],
            foot_world=(float(foot[0]), float(foot[1]), float(foot[2])),
            gripper_closure=gripper.closure_fraction(horn),
            drift_m=estimate.drift_m.get(limb, 0.0),
        )
    status = None
    if primitive is not None:
        status = PrimitiveStatus(
            primitive.name, primitive.limb, primitive.phase, primitive.progress(now_s)
        )
    return RobotState(
        sequence=sequence,
        timestamp_s=time.time(),
        joints=joints,
        total_power_w=total_power,
        faults=dict(faults),
        T_world_base=frozen_array(estimate.T_world_base),
        limbs=limbs,
        stability_margin_m=estimate.stability_margin_m,
        swing_limb=swing_limb,
        primitive=status,
        torque_enabled=torque_enabled,
        running=True,
        bus_age_s=time.monotonic() - states.timestamp_s,
        last_event=last_event,
        gripping=estimate.gripping,
    )


def stopped(state: RobotState, sequence: int) -> RobotState:
    """The last snapshot, marked as no longer running (nothing moves any more)."""
    return replace(state, sequence=sequence, timestamp_s=time.time(), primitive=None,
                   running=False)
