"""Reboot with restore: how a faulted joint comes back without surprises.

A reboot clears a latched fault (overload, overheating) but resets the RAM (profile, watchdog,
goal) and, in extended position mode, the multi-turn count. Torque must not return before the
servo is configured as it was and its goal is where the joint now is; otherwise it would jump
back toward an old goal with a whole limb attached.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from robot.bus._bus import DynamixelBus

logger = logging.getLogger(__name__)

#: What a reboot must find as before when torque returns (EEPROM first, then RAM).
RESTORED_AFTER_REBOOT = (
    "Operating_Mode",
    "Min_Position_Limit",
    "Max_Position_Limit",
    "Current_Limit",
    "Velocity_Limit",
    "Profile_Acceleration",
    "Profile_Velocity",
)


def reboot_and_restore(
    bus: DynamixelBus, name: str, *, torque_on: bool = True, retries: int = 2,
    timeout_s: float = 2.0,
) -> None:
    """Reboot ``name``; restore mode, limits, profile and watchdog; goal := present; torque on.

    The settings are read before the reboot (they are readable on a faulted servo) and written
    back only where they changed, with torque still off (EEPROM needs it). ``torque_on=False``
    leaves the joint limp, for an operator who wants to inspect first.
    """
    saved = {
        r: bus.read_raw(r, name, retries=retries, raise_on_fault=False)
        for r in RESTORED_AFTER_REBOOT
    }
    watchdog = bus.read_raw("Bus_Watchdog", name, retries=retries, raise_on_fault=False)
    bus.send_reboot(name, retries=retries, timeout_s=timeout_s)
    for register, raw in saved.items():
        if bus.read_raw(register, name, retries=retries, raise_on_fault=False) != raw:
            bus.write_raw(register, name, raw, retries=retries)
    if watchdog > 0:
        bus.write_raw("Bus_Watchdog", name, watchdog, retries=retries)
    present = bus.read_raw("Present_Position", name, retries=retries)
    bus.write_raw("Goal_Position", name, present, retries=retries)
    if torque_on:
        bus.write_raw("Torque_Enable", name, 1, retries=retries)
    logger.info("%s rebooted and restored (torque %s)", name, "on" if torque_on else "off")
