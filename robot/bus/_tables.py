"""Dynamixel X-series control tables as data: the only file in the project that holds an address.

Each model maps register names to address, size, access, memory area, default and raw range,
and the unit kind that tells the bus how to convert the raw value to SI. Sources: the ROBOTIS
e-Manual control tables of the XM540-W270 and XM430-W350 (Protocol 2.0) and the datasheet figures
at 12 V quoted in ``specs/system.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

#: How a raw register value converts to SI at the bus boundary (see ``robot.bus._units``).
UnitKind = Literal[
    "raw",  # dimensionless integer (IDs, modes, flags)
    "position",  # ticks, centre 2048 -> joint angle [rad] through the MotorSpec
    "angle",  # ticks without centre (homing offset) -> horn angle [rad]
    "velocity",  # 0.229 rpm, signed -> joint velocity [rad/s] through the MotorSpec
    "speed",  # 0.229 rpm, magnitude (limits, profile) -> joint speed [rad/s]
    "acceleration",  # 214.577 rev/min^2, magnitude -> joint acceleration [rad/s^2]
    "current",  # 2.69 mA, signed -> A, positive = positive joint torque
    "current_limit",  # 2.69 mA, magnitude -> A
    "voltage",  # 0.1 V -> V
    "temperature",  # 1 degC -> degC
    "pwm",  # 0.113 % -> fraction of full duty
    "time_2us",  # 2 us -> s (return delay time)
    "time_20ms",  # 20 ms -> s (bus watchdog; raw -1 means tripped and reads as -1.0)
]

Access = Literal["R", "RW"]
Area = Literal["EEPROM", "RAM"]

TICKS_PER_REV = 4096
CENTER_TICK = 2048
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV
VELOCITY_UNIT_RPM = 0.229
RAD_S_PER_VELOCITY_UNIT = VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0
ACCELERATION_UNIT_REV_MIN2 = 214.577
RAD_S2_PER_ACCELERATION_UNIT = ACCELERATION_UNIT_REV_MIN2 * 2.0 * math.pi / 3600.0
CURRENT_UNIT_A = 0.00269
VOLTAGE_UNIT_V = 0.1
PWM_UNIT = 0.00113
RETURN_DELAY_UNIT_S = 2e-6
WATCHDOG_UNIT_S = 0.020

#: Hardware Error Status (70) bits and what they mean.
HARDWARE_ERROR_BITS: dict[int, str] = {
    0: "input voltage",
    2: "overheating",
    3: "motor encoder",
    4: "electrical shock",
    5: "overload",
}

#: Status packet error byte: bit 7 is the hardware alert, the low 7 bits a result code.
ALERT_BIT = 0x80
STATUS_ERRORS: dict[int, str] = {
    0x01: "result fail",
    0x02: "instruction error",
    0x03: "CRC error",
    0x04: "data range error",
    0x05: "data length error",
    0x06: "data limit error",
    0x07: "access error",
}

OPERATING_MODES: dict[str, int] = {
    "current": 0,
    "velocity": 1,
    "position": 3,
    "extended_position": 4,
    "current_based_position": 5,
    "pwm": 16,
}


@dataclass(frozen=True)
class Register:
    """One control-table entry.

    ``minimum``/``maximum`` bound the raw value a write may carry (the servo answers a data
    limit error outside them); ``signed`` says how the little-endian bytes decode.
    """

    name: str
    address: int
    size: Literal[1, 2, 4]
    access: Access
    area: Area
    unit: UnitKind = "raw"
    default: int = 0
    minimum: int = 0
    maximum: int = 0
    signed: bool = False

    @property
    def end(self) -> int:
        """First address after this register."""
        return self.address + self.size

    @property
    def writable(self) -> bool:
        """Whether a WRITE may change it."""
        return self.access == "RW"


@dataclass(frozen=True)
class RegisterBlock:
    """A run of contiguous registers read or written in ONE sync packet (e.g. present state)."""

    name: str
    registers: tuple[str, ...]


@dataclass(frozen=True)
class ModelTable:
    """A servo model: its number, firmware, registers and the motor figures at 12 V."""

    name: str
    model_number: int
    firmware_version: int
    stall_torque_nm: float
    stall_current_a: float
    no_load_speed_rpm: float
    registers: MappingProxyType[str, Register] = field(repr=False)

    @property
    def torque_constant_nm_per_a(self) -> float:
        """Horn torque per amp [N·m/A]: stall torque over stall current at 12 V."""
        return self.stall_torque_nm / self.stall_current_a

    @property
    def no_load_speed_rad_s(self) -> float:
        """Horn speed without load at 12 V [rad/s]."""
        return self.no_load_speed_rpm * 2.0 * math.pi / 60.0

    @property
    def table_size(self) -> int:
        """Bytes of control table the emulator keeps (up to the last defined register)."""
        return max(r.end for r in self.registers.values())

    def register(self, name: str) -> Register:
        """The register called ``name``; a KeyError that lists the valid names otherwise."""
        try:
            return self.registers[name]
        except KeyError:
            valid = ", ".join(sorted(self.registers))
            raise KeyError(f"{self.name} has no register {name!r}; valid: {valid}") from None

    def register_at(self, address: int) -> Register | None:
        """The register starting at ``address``, if any."""
        for reg in self.registers.values():
            if reg.address == address:
                return reg
        return None


def _x_series_registers(
    current_limit_default: int, velocity_limit_default: int
) -> MappingProxyType[str, Register]:
    """The X-series Protocol 2.0 control table; the two models differ only in a few defaults."""
    regs = [
        Register("Model_Number", 0, 2, "R", "EEPROM"),
        Register("Model_Information", 2, 4, "R", "EEPROM"),
        Register("Firmware_Version", 6, 1, "R", "EEPROM"),
        Register("ID", 7, 1, "RW", "EEPROM", default=1, minimum=0, maximum=252),
        Register("Baud_Rate", 8, 1, "RW", "EEPROM", default=1, minimum=0, maximum=7),
        Register("Return_Delay_Time", 9, 1, "RW", "EEPROM", "time_2us", 250, 0, 254),
        Register("Drive_Mode", 10, 1, "RW", "EEPROM", default=0, minimum=0, maximum=13),
        Register("Operating_Mode", 11, 1, "RW", "EEPROM", default=3, minimum=0, maximum=16),
        Register("Secondary_ID", 12, 1, "RW", "EEPROM", default=255, minimum=0, maximum=255),
        Register("Protocol_Type", 13, 1, "RW", "EEPROM", default=2, minimum=1, maximum=2),
        Register(
            "Homing_Offset", 20, 4, "RW", "EEPROM", "angle", 0, -1_044_479, 1_044_479, True
        ),
        Register("Moving_Threshold", 24, 4, "RW", "EEPROM", "speed", 10, 0, 1023),
        Register("Temperature_Limit", 31, 1, "RW", "EEPROM", "temperature", 80, 0, 100),
        Register("Max_Voltage_Limit", 32, 2, "RW", "EEPROM", "voltage", 160, 95, 160),
        Register("Min_Voltage_Limit", 34, 2, "RW", "EEPROM", "voltage", 95, 95, 160),
        Register("PWM_Limit", 36, 2, "RW", "EEPROM", "pwm", 885, 0, 885),
        Register(
            "Current_Limit", 38, 2, "RW", "EEPROM", "current_limit", current_limit_default, 0,
            current_limit_default,
        ),
        Register(
            "Velocity_Limit", 44, 4, "RW", "EEPROM", "speed", velocity_limit_default, 0, 1023
        ),
        Register("Max_Position_Limit", 48, 4, "RW", "EEPROM", "position", 4095, 0, 4095),
        Register("Min_Position_Limit", 52, 4, "RW", "EEPROM", "position", 0, 0, 4095),
        Register("Startup_Configuration", 60, 1, "RW", "EEPROM", default=0, maximum=3),
        Register("Shutdown", 63, 1, "RW", "EEPROM", default=52, maximum=255),
        Register("Torque_Enable", 64, 1, "RW", "RAM", default=0, maximum=1),
        Register("LED", 65, 1, "RW", "RAM", default=0, maximum=1),
        Register("Status_Return_Level", 68, 1, "RW", "RAM", default=2, maximum=2),
        Register("Registered_Instruction", 69, 1, "R", "RAM"),
        Register("Hardware_Error_Status", 70, 1, "R", "RAM"),
        Register("Velocity_I_Gain", 76, 2, "RW", "RAM", default=1920, maximum=16383),
        Register("Velocity_P_Gain", 78, 2, "RW", "RAM", default=100, maximum=16383),
        Register("Position_D_Gain", 80, 2, "RW", "RAM", default=0, maximum=16383),
        Register("Position_I_Gain", 82, 2, "RW", "RAM", default=0, maximum=16383),
        Register("Position_P_Gain", 84, 2, "RW", "RAM", default=800, maximum=16383),
        Register("Feedforward_2nd_Gain", 88, 2, "RW", "RAM", default=0, maximum=16383),
        Register("Feedforward_1st_Gain", 90, 2, "RW", "RAM", default=0, maximum=16383),
        Register("Bus_Watchdog", 98, 1, "RW", "RAM", "time_20ms", 0, -1, 127, True),
        Register("Goal_PWM", 100, 2, "RW", "RAM", "pwm", 0, -885, 885, True),
        Register(
            "Goal_Current", 102, 2, "RW", "RAM", "current", 0, -current_limit_default,
            current_limit_default, True,
        ),
        Register(
            "Goal_Velocity", 104, 4, "RW", "RAM", "velocity", 0, -velocity_limit_default,
            velocity_limit_default, True,
        ),
        Register("Profile_Acceleration", 108, 4, "RW", "RAM", "acceleration", 0, 0, 32767),
        Register("Profile_Velocity", 112, 4, "RW", "RAM", "speed", 0, 0, 32767),
        Register(
            "Goal_Position", 116, 4, "RW", "RAM", "position", 0, -1_048_575, 1_048_575, True
        ),
        Register("Realtime_Tick", 120, 2, "R", "RAM"),
        Register("Moving", 122, 1, "R", "RAM"),
        Register("Moving_Status", 123, 1, "R", "RAM"),
        Register("Present_PWM", 124, 2, "R", "RAM", "pwm", signed=True),
        Register("Present_Current", 126, 2, "R", "RAM", "current", signed=True),
        Register("Present_Velocity", 128, 4, "R", "RAM", "velocity", signed=True),
        Register("Present_Position", 132, 4, "R", "RAM", "position", signed=True),
        Register("Velocity_Trajectory", 136, 4, "R", "RAM", "velocity", signed=True),
        Register("Position_Trajectory", 140, 4, "R", "RAM", "position", signed=True),
        Register("Present_Input_Voltage", 144, 2, "R", "RAM", "voltage"),
        Register("Present_Temperature", 146, 1, "R", "RAM", "temperature"),
        Register("Backup_Ready", 147, 1, "R", "RAM"),
    ]
    return MappingProxyType({r.name: r for r in regs})


MODELS: MappingProxyType[str, ModelTable] = MappingProxyType(
    {
        "XM540-W270": ModelTable(
            name="XM540-W270",
            model_number=1120,
            firmware_version=48,
            stall_torque_nm=10.6,
            stall_current_a=4.4,
            no_load_speed_rpm=30.0,
            registers=_x_series_registers(current_limit_default=2047, velocity_limit_default=167),
        ),
        "XM430-W350": ModelTable(
            name="XM430-W350",
            model_number=1020,
            firmware_version=48,
            stall_torque_nm=4.1,
            stall_current_a=2.3,
            no_load_speed_rpm=46.0,
            registers=_x_series_registers(current_limit_default=1193, velocity_limit_default=200),
        ),
    }
)

#: One GroupSyncRead per control cycle: current, velocity, position, trajectories, voltage,
#: temperature (addresses 126..146, 21 bytes).
PRESENT_STATE = RegisterBlock(
    "present_state",
    (
        "Present_Current",
        "Present_Velocity",
        "Present_Position",
        "Velocity_Trajectory",
        "Position_Trajectory",
        "Present_Input_Voltage",
        "Present_Temperature",
    ),
)
#: Current, velocity and position only (126..135, 10 bytes).
PRESENT_MOTION = RegisterBlock(
    "present_motion", ("Present_Current", "Present_Velocity", "Present_Position")
)
#: One GroupSyncWrite per control cycle: profile velocity then goal position (112..119).
GOAL_MOTION = RegisterBlock("goal_motion", ("Profile_Velocity", "Goal_Position"))


def model_table(model: str) -> ModelTable:
    """The table of ``model``; a KeyError that lists the known models otherwise."""
    try:
        return MODELS[model]
    except KeyError:
        raise KeyError(f"unknown servo model {model!r}; known: {', '.join(MODELS)}") from None


def model_by_number(model_number: int) -> ModelTable | None:
    """The model whose Model_Number is ``model_number``, if we know it."""
    for table in MODELS.values():
        if table.model_number == model_number:
            return table
    return None


def block_span(table: ModelTable, block: RegisterBlock) -> tuple[int, int]:
    """(start address, length [bytes]) of a block; ValueError if it is not contiguous."""
    regs = [table.register(n) for n in block.registers]
    for prev, nxt in zip(regs, regs[1:], strict=False):
        if prev.end != nxt.address:
            raise ValueError(
                f"block {block.name!r} is not contiguous: {prev.name} ends at {prev.end}, "
                f"{nxt.name} starts at {nxt.address}"
            )
    return regs[0].address, regs[-1].end - regs[0].address
