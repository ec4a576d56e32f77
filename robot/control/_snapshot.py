"""Building the immutable :class:`RobotState` from one tick's readings and estimate."""

from __future__ import annotations

import math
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
"""Supply voltage of the standby draw [V] (the servos' rated 12 V)."""


def servo_power_figures(
    description: RobotDescription,
) -> tuple[dict[str, float], dict[str, float]]:
    """Per servo, its standby current [A] and winding resistance [Ω] (from the stall line).

    A servo holding still drives its motor by PWM: the supply delivers ``I² R`` to the winding
    (no mechanical work) plus the electronics' standby, so the supply power is
    ``I² R + V * I_standby``, not ``V * |I|`` (that counts the PWM's idle share as drawn).
    """
    standby: dict[str, float] = {}
    resistance: dict[str, float] = {}
    for limb in description.limbs:
        for joint in limb.joints:
            model = description.servo_model(joint.model)
            standby[joint.name] = model.standby_current_a
            resistance[joint.name] = model.winding_resistance_ohm
        model = description.servo_model(description.gripper.model)
        standby[limb.gripper_name] = model.standby_current_a
        resistance[limb.gripper_name] = model.winding_resistance_ohm
    return standby, resistance


def servo_efficiencies(description: RobotDescription) -> dict[str, float]:
    """Per servo, the efficiency of the reducer between its horn and its joint (1 without)."""
    return {name: spec.efficiency for name, spec in description.motor_specs().items()}


def servo_supply_power_w(
    current_a: float,
    standby_current_a: float,
    winding_ohm: float,
    *,
    torque_nm: float = 0.0,
    velocity_rad_s: float = 0.0,
    efficiency: float = 1.0,
) -> float:
    """Supply power [W] of one servo: ``I² R`` + the mechanical power its motor delivers +
    standby at 12 V (see ``servo_power_figures``).

    The present current is the motor's (what the servo reports); the horn's torque needs it.
    A servo that drives its joint (torque and velocity [joint side] of one sign) delivers
    ``τ ω`` to it, and its horn ``τ ω / η`` through the reducer: the supply pays for that work
    (a base pushed up the wall); one driven back recovers nothing, the motor brakes it.
    """
    if not math.isfinite(current_a):
        return NOMINAL_VOLTAGE_V * standby_current_a
    motor = current_a * current_a * winding_ohm
    work = torque_nm * velocity_rad_s
    mechanical = work / efficiency if math.isfinite(work) and work > 0 and efficiency > 0 else 0.0
    return motor + mechanical + NOMINAL_VOLTAGE_V * standby_current_a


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
    standby_current_a: Mapping[str, float] | None = None,
    winding_ohm: Mapping[str, float] | None = None,
    efficiency: Mapping[str, float] | None = None,
) -> RobotState:
    """One snapshot: per-servo telemetry (power = I²R + mechanical + standby), limbs, pose,
    status."""
    joints: dict[str, JointTelemetry] = {}
    total_power = 0.0
    if standby_current_a is None or winding_ohm is None:
        standby_current_a, winding_ohm = servo_power_figures(description)
    if efficiency is None:
        efficiency = servo_efficiencies(description)
    for name, position in states.positions_rad.items():
        current = states.currents_a[name]
        torque = states.torques_nm[name]
        power = servo_supply_power_w(
            current, standby_current_a[name], winding_ohm[name], torque_nm=torque,
            velocity_rad_s=states.velocities_rad_s[name], efficiency=efficiency.get(name, 1.0),
        )
        total_power += power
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
            bite=estimate.bite.get(limb),
            pull_test=estimate.pull_test.get(limb),
            grip_reason=estimate.reason.get(limb, ""),
            load_nm=estimate.loads_nm.get(limb, 0.0),
        )
    status = None
    if primitive is not None:
        status = PrimitiveStatus(
            primitive.name, primitive.limb, primitive.phase, primitive.progress(now_s),
            str(getattr(primitive, "detail", "")),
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
        alerts=dict(estimate.alerts),
    )


def stopped(state: RobotState, sequence: int) -> RobotState:
    """The last snapshot, marked as no longer running (nothing moves any more)."""
    return replace(state, sequence=sequence, timestamp_s=time.time(), primitive=None,
                   running=False)
