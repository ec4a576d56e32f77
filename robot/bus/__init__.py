"""The Dynamixel bus: the only code that talks to the servos (Protocol 2.0, dynamixel-sdk)."""

from robot.bus._bus import SUPPORTED_BAUDRATES, DynamixelBus, SyncReadResult
from robot.bus._errors import (
    ALERT_STATUS_UNREAD,
    BusError,
    CommunicationError,
    InstructionError,
    ModelMismatchError,
    ServoFault,
    decode_hardware_error,
)
from robot.bus._motor import MotorSpec
from robot.bus._tables import (
    GOAL_MOTION,
    MODELS,
    OPERATING_MODES,
    PRESENT_MOTION,
    PRESENT_STATE,
    ModelTable,
    Register,
    RegisterBlock,
    model_table,
)
from robot.bus._thread import BusThread, CycleStats, JointStates

__all__ = [
    "ALERT_STATUS_UNREAD",
    "GOAL_MOTION",
    "MODELS",
    "OPERATING_MODES",
    "PRESENT_MOTION",
    "PRESENT_STATE",
    "SUPPORTED_BAUDRATES",
    "BusError",
    "BusThread",
    "CommunicationError",
    "CycleStats",
    "DynamixelBus",
    "InstructionError",
    "JointStates",
    "ModelMismatchError",
    "ModelTable",
    "MotorSpec",
    "Register",
    "RegisterBlock",
    "ServoFault",
    "SyncReadResult",
    "decode_hardware_error",
    "model_table",
]
