"""The server's hold on the robot: starts and stops the ``RobotSystem`` the settings ask for.

With ``sim`` it starts the emulated servo chain on a pty with the climbing model behind it and
drives it through the real bus, exactly as it would drive the real chain on ``serial_port``.
Everything the server asks of the robot goes through here, so the hub never touches the bus.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray

import graspability
from app import protocol
from app.server._settings import ServerSettings
from app.server._telemetry import preview_message
from robot import RobotDescription, load_robot_description
from robot.control import CommandResult, RobotState, RobotSystem
from robot.control import commands as robot_commands
from robot.sim import ClimbingModel, EmulatedChain

__all__ = ["RobotLink"]

logger = logging.getLogger(__name__)


class RobotLink:
    """Owns the robot system (and, in simulation, the emulated chain) for one server.

    ``start()`` blocks until the robot is up (run it off the event loop); after it,
    :meth:`submit`, :meth:`preview` and :meth:`state` return at once.
    """

    def __init__(self, settings: ServerSettings) -> None:
        self.settings = settings
        self.description: RobotDescription = load_robot_description()
        self.chain: EmulatedChain | None = None
        """The emulated chain in simulation (tests inject faults through it), else ``None``."""
        self.terrain_points_m: NDArray[np.float32] | None = None
        self.terrain: Any = None
        """The scored terrain of the simulated wall (``graspability.ScoredTerrain``)."""
        self._system: RobotSystem | None = None
        self._lock = threading.Lock()

    @property
    def running(self) -> bool:
        """Whether the robot system is started."""
        return self._system is not None

    def start(self) -> None:
        """Start the robot: the chain (simulated or real), the bus thread and the control loop."""
        with self._lock:
            if self._system is not None:
                return
            if self.settings.sim:
                port = self._start_simulation()
            else:
                assert self.settings.serial_port is not None  # settings guarantee it
                port = self.settings.serial_port
            system = RobotSystem(self.description, port, self.settings.baudrate,
                                 terrain=self.terrain)
            try:
                system.start()
            except Exception:
                if self.chain is not None:
                    self.chain.stop()
                raise
            self._system = system
            logger.info("robot system running on %s", port)

    def _start_simulation(self) -> str:
        if self.settings.terrain_path is not None:
            points = graspability.load_point_cloud(self.settings.terrain_path)
        else:
            points = graspability.synthetic_test_field(incline_deg=self.settings.incline_deg)
        gripper = graspability.load_gripper(self.settings.gripper)
        matching = graspability.load_matching_settings(self.settings.gripper)
        self.terrain_points_m = points
        self.terrain = graspability.assess(points, gripper, matching)
        world = ClimbingModel(self.description, terrain=self.terrain,
                              incline_deg=self.settings.incline_deg)
        self.chain = EmulatedChain(self.description.motor_specs(), world,
                                   baudrate=self.settings.baudrate)
        return self.chain.start()

    def stop(self) -> None:
        """Stop the control loop, the bus and (in simulation) the chain."""
        with self._lock:
            if self._system is not None:
                try:
                    self._system.stop()
                finally:
                    self._system = None
            if self.chain is not None:
                self.chain.stop()
                self.chain = None

    def _require(self) -> RobotSystem:
        if self._system is None:
            raise RuntimeError("the robot system is not running")
        return self._system

    def submit(self, command: robot_commands.Command) -> CommandResult:
        """Hand a command to the robot's synchronous checks (never waits on hardware)."""
        return self._require().submit(command)

    def preview(self, request: protocol.PreviewFoothold) -> protocol.FootholdPreview:
        """What the foothold would do, computed without moving."""
        preview = self._require().preview_foothold(request.limb, request.point_world_m,
                                                   request.normal_world)
        return preview_message(request.id, preview)

    def state(self) -> RobotState:
        """The latest snapshot."""
        return self._require().state()
