"""``limbero climb --sim``: the same climb loop on the real-time stack.

The robot is :func:`robot.simulated.simulated_system`: the real ``RobotSystem`` (control loop
thread at 200 Hz, bus thread, the real dynamixel-sdk) on the emulated chain's pty with the
climbing model behind it, in real time. Only the loop's clock differs from ``--fast``.
"""

from __future__ import annotations

import time
from typing import Any

from robot.control import CommandResult, RobotState
from robot.simulated import SimulatedRobotSystem


class RealTimeRobot:
    """A started :class:`~robot.simulated.SimulatedRobotSystem` seen by the climb loop."""

    def __init__(self, system: SimulatedRobotSystem) -> None:
        self.system = system
        self._t0 = time.monotonic()

    @property
    def now_s(self) -> float:
        """Seconds since this adapter was made (real time)."""
        return time.monotonic() - self._t0

    @property
    def world(self) -> Any:
        """The simulated world behind the chain (truth, for the report only)."""
        return self.system.world

    def submit(self, command: object) -> CommandResult:
        """``RobotSystem.submit``."""
        return self.system.submit(command)

    def state(self) -> RobotState:
        """``RobotSystem.state``."""
        return self.system.state()

    def advance(self, seconds: float) -> None:
        """Sleep: the robot's own threads move it meanwhile."""
        time.sleep(seconds)
