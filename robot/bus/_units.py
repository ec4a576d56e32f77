"""Raw register values <-> SI at the bus boundary, with the reducer, sign and homing offset applied.

Position-like registers become joint angles [rad] through the ``MotorSpec``; with ``sign = -1``
the horn's Max_Position_Limit is the joint's lower bound (``DynamixelBus.set_joint_limits``
handles the swap). Velocities are joint rad/s, currents A with the joint's sign (positive current
pushes the joint positive), voltages V, temperatures °C, times s.
"""

from __future__ import annotations

import math

from robot.bus._motor import MotorSpec
from robot.bus._tables import (
    CENTER_TICK,
    CURRENT_UNIT_A,
    PWM_UNIT,
    RAD_PER_TICK,
    RAD_S2_PER_ACCELERATION_UNIT,
    RAD_S_PER_VELOCITY_UNIT,
    RETURN_DELAY_UNIT_S,
    VOLTAGE_UNIT_V,
    WATCHDOG_UNIT_S,
    Register,
)


def decode_bytes(register: Register, data: bytes | list[int]) -> int:
    """Integer value of ``register`` from its little-endian bytes."""
    return int.from_bytes(bytes(data[: register.size]), "little", signed=register.signed)


def encode_bytes(register: Register, raw: int) -> list[int]:
    """Little-endian bytes of ``raw`` for ``register`` (two's complement when signed)."""
    return list(int(raw).to_bytes(register.size, "little", signed=register.signed))


def raw_to_si(register: Register, raw: int, motor: MotorSpec) -> float:
    """SI value of a raw register value (see the module docstring for the units)."""
    unit = register.unit
    if unit == "position":
        return motor.horn_to_joint((raw - CENTER_TICK) * RAD_PER_TICK)
    if unit == "angle":
        return raw * RAD_PER_TICK
    if unit == "velocity":
        return motor.horn_velocity_to_joint(raw * RAD_S_PER_VELOCITY_UNIT)
    if unit == "speed":
        return raw * RAD_S_PER_VELOCITY_UNIT / motor.reduction
    if unit == "acceleration":
        return raw * RAD_S2_PER_ACCELERATION_UNIT / motor.reduction
    if unit == "current":
        return motor.sign * raw * CURRENT_UNIT_A
    if unit == "current_limit":
        return raw * CURRENT_UNIT_A
    if unit == "voltage":
        return raw * VOLTAGE_UNIT_V
    if unit == "pwm":
        return raw * PWM_UNIT
    if unit == "time_2us":
        return raw * RETURN_DELAY_UNIT_S
    if unit == "time_20ms":
        return -1.0 if raw < 0 else raw * WATCHDOG_UNIT_S
    return float(raw)  # "raw" and "temperature" (1 °C per unit)


def si_to_raw(register: Register, value: float, motor: MotorSpec) -> int:
    """Raw value for an SI value; ValueError naming the register if it falls outside its range."""
    unit = register.unit
    if unit == "position":
        x = motor.joint_to_horn(value) / RAD_PER_TICK + CENTER_TICK
    elif unit == "angle":
        x = value / RAD_PER_TICK
    elif unit == "velocity":
        x = motor.joint_velocity_to_horn(value) / RAD_S_PER_VELOCITY_UNIT
    elif unit == "speed":
        x = value * motor.reduction / RAD_S_PER_VELOCITY_UNIT
    elif unit == "acceleration":
        x = value * motor.reduction / RAD_S2_PER_ACCELERATION_UNIT
    elif unit == "current":
        x = motor.sign * value / CURRENT_UNIT_A
    elif unit == "current_limit":
        x = value / CURRENT_UNIT_A
    elif unit == "voltage":
        x = value / VOLTAGE_UNIT_V
    elif unit == "pwm":
        x = value / PWM_UNIT
    elif unit == "time_2us":
        x = value / RETURN_DELAY_UNIT_S
    elif unit == "time_20ms":
        x = value / WATCHDOG_UNIT_S
    else:
        x = value
    if math.isnan(x):
        raise ValueError(f"{register.name}: value is NaN")
    raw = int(round(x))
    if not register.minimum <= raw <= register.maximum:
        raise ValueError(
            f"{register.name}: {value!r} is raw {raw}, "
            f"outside {register.minimum}..{register.maximum}"
        )
    return raw
