"""Headless climbing: ``limbero climb`` (the planner, run supervised-but-unattended).

``--fast`` climbs in virtual time against the simulated world without the bus
(:class:`FastRobot`: the robot's control stack and checks, the emulated servos' physics and the
climbing model, stepped directly); every step goes through :class:`StepRunner`, the same
commands in the same order an operator would give. Start at ``_fast_climb.py``.
"""

from app.climb._fast import FastRobot
from app.climb._fast_climb import climb_fast, placeable_start
from app.climb._report import REPORT_KEYS, ClimbReport
from app.climb._runner import RunnerStatus, StepRunner, min_joint_torque_margin_nm

__all__ = [
    "REPORT_KEYS",
    "ClimbReport",
    "FastRobot",
    "RunnerStatus",
    "StepRunner",
    "climb_fast",
    "min_joint_torque_margin_nm",
    "placeable_start",
]
