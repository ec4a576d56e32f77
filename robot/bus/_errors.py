"""What can go wrong on the bus, as exceptions that say which joint and why.

No status packet (timeout, CRC, garbage) after the retries is a ``CommunicationError``; a status
packet whose alert bit is set is a ``ServoFault`` that decodes Hardware Error Status; a status
packet with a result code (access, limit, range...) is an ``InstructionError``.
"""

from __future__ import annotations

from robot.bus._tables import HARDWARE_ERROR_BITS, STATUS_ERRORS
from robot.errors import RobotError


class BusError(RobotError, RuntimeError):
    """Root of every bus error (a ``RobotError``; still a RuntimeError for older callers)."""


class CommunicationError(BusError):
    """No valid status packet after every retry: timeout, corrupt packet, CRC mismatch."""

    def __init__(self, what: str, names: list[str], reason: str, tries: int) -> None:
        self.what = what
        self.names = list(names)
        self.reason = reason
        self.tries = tries
        super().__init__(f"{what} for {', '.join(names)} failed after {tries} tries: {reason}")


class InstructionError(BusError):
    """The servo answered but refused the instruction (its status error byte is a result code)."""

    def __init__(self, joint: str, what: str, error_byte: int) -> None:
        self.joint = joint
        self.what = what
        self.error_byte = error_byte
        code = error_byte & 0x7F
        meaning = STATUS_ERRORS.get(code, f"unknown error {code}")
        alert = "; its hardware alert is set (see ServoFault)" if error_byte & 0x80 else ""
        super().__init__(f"{joint}: {what} refused by the servo: {meaning} (0x{code:02X}){alert}")


class ModelMismatchError(BusError):
    """At connect, some IDs did not answer or answered with another model number."""

    def __init__(self, missing: dict[str, int], mismatched: dict[str, tuple[int, int]]) -> None:
        self.missing = dict(missing)
        self.mismatched = dict(mismatched)
        parts = []
        if missing:
            listed = ", ".join(f"{n} (ID {i})" for n, i in missing.items())
            parts.append(f"no answer from {listed}")
        if mismatched:
            listed = ", ".join(
                f"{n} (expected model {exp}, found {got})" for n, (exp, got) in mismatched.items()
            )
            parts.append(f"wrong model: {listed}")
        super().__init__("; ".join(parts) or "model check failed")


ALERT_STATUS_UNREAD = 0x80
"""What :class:`~robot.bus.BusThread` reports for a servo whose status packet carries the
hardware alert while its Hardware Error Status register could not be read yet (bit 7 is no
register bit; the thread reads the register again until it answers, then reports its bits)."""


def decode_hardware_error(status: int) -> list[str]:
    """Names of the Hardware Error Status bits set in ``status`` (e.g. ``["overload"]``).

    :data:`ALERT_STATUS_UNREAD` is named as what it is: an alert whose register is not read yet.
    """
    flags = [name for bit, name in HARDWARE_ERROR_BITS.items() if status & (1 << bit)]
    if status & ALERT_STATUS_UNREAD:
        flags.append("hardware alert (status not read yet)")
    unknown = status & ~sum(1 << b for b in HARDWARE_ERROR_BITS) & ~ALERT_STATUS_UNREAD & 0xFF
    if unknown:
        flags.append(f"unknown bits 0x{unknown:02X}")
    return flags


class ServoFault(BusError):
    """A servo raised its hardware alert; it has cut its own torque until it is rebooted."""

    def __init__(self, joint: str, hardware_error_status: int) -> None:
        self.joint = joint
        self.hardware_error_status = hardware_error_status
        self.flags = decode_hardware_error(hardware_error_status)
        text = ", ".join(self.flags) or "alert bit set, no hardware error bits"
        super().__init__(
            f"{joint}: servo fault ({text}; Hardware Error Status 0x{hardware_error_status:02X}); "
            "torque is off until reboot"
        )
