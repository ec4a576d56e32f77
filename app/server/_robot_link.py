"""The server's hold on the robot: starts and stops the ``RobotSystem`` the settings ask for.

With ``sim`` it starts ``robot.simulated.simulated_system``: the emulated servo chain on a pty
with the climbing model behind it, driven through the real bus exactly as the real chain on
``serial_port`` would be. The simulated wall is the scored synthetic test field, a scan
(``terrain_path``), or with ``flat_wall`` a flat wall that holds everywhere (no terrain).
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
from app.server._terrain import assess_from_viewpoint, load_scan
from robot import RobotDescription, RobotError, load_robot_description
from robot.control import CommandResult, ControlSettings, RobotState, RobotSystem
from robot.control import commands as robot_commands
from robot.sim import ClimbingModel, EmulatedChain, WeakHolds
from robot.simulated import SimulatedRobotSystem, simulated_system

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
    def world(self) -> Any:
        """The simulated world (``robot.sim.ClimbingModel``) in simulation, else ``None``; read
        only by the truth channel (``app/server/_truth.py``), never by the robot's control."""
        return getattr(self._system, "world", None)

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
                self._system = self._start_simulation()
                self.chain = self._system.chain
            else:
                assert self.settings.serial_port is not None  # settings guarantee it
                system = RobotSystem(self.description, self.settings.serial_port,
                                     self.settings.baudrate)
                system.start()
                self._system = system
            logger.info("robot system running on %s", self._system.port)

    def _start_simulation(self) -> SimulatedRobotSystem:
        if not self.settings.flat_wall and self.terrain is None:  # a retried start keeps it
            path = self.settings.terrain_path
            if path is not None:
                points, viewpoint = load_scan(path)
            else:
                points = graspability.synthetic_test_field(incline_deg=self.settings.incline_deg)
                viewpoint = graspability.synthetic_scan_origin(self.settings.incline_deg)
            self.terrain_points_m = points
            self.terrain = assess_from_viewpoint(points, self.settings.gripper, viewpoint)
        start = self.settings.start_on_wall_m
        if start is None:
            start = self._standable_start() if self.terrain is not None else (0.0, 0.0)
        weak = WeakHolds(self.settings.sim_weak_hold_seed, self.settings.sim_weak_hold_fraction)
        control = ControlSettings(release_closure=self.settings.sim_release_closure)
        return simulated_system(self.description, self.terrain,
                                incline_deg=self.settings.incline_deg,
                                baudrate=self.settings.baudrate, start_on_wall_m=start,
                                weak_holds=weak, settings=control)

    def _standable_start(self) -> tuple[float, float]:
        """The place nearest the wall's origin where all four feet stand on scanned terrain
        (a robot is put on the rock by hand where it can hold; bare, unscanned wall between
        rocks has no scored points to stand on)."""
        offsets = [(0.02 * i, 0.02 * j) for i in range(-15, 16) for j in range(-10, 11)]
        offsets.sort(key=lambda xy: xy[0] ** 2 + xy[1] ** 2)
        for start in offsets:
            try:
                ClimbingModel(self.description, terrain=self.terrain,
                              incline_deg=self.settings.incline_deg, start_on_wall_m=start)
            except RobotError:
                continue
            logger.info("simulated robot placed at %s m on the wall", start)
            return start
        raise RobotError("no place within 0.3 m of the wall's origin where all four feet stand "
                         "on the terrain; give start_on_wall_m")

    def climb_planner(self) -> Any:
        """A :class:`robot.planner.ClimbPlanner` on the scored wall (planner, #12), or None
        without a terrain (a flat wall or a real robot without a map)."""
        if self.terrain is None:
            return None
        from robot.planner import ClimbPlanner  # noqa: PLC0415

        return ClimbPlanner(self.description, self.terrain)

    def stop(self) -> None:
        """Stop the control loop, the bus and (in simulation) the chain."""
        with self._lock:
            if self._system is not None:
                try:
                    self._system.stop()
                finally:
                    self._system = None
                    self.chain = None

    @property
    def control_rate_hz(self) -> float:
        """The control loop's nominal rate [Hz]."""
        return self._require().rate_hz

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
