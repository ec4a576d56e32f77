"""A robot system on the simulated wall: emulated chain + climbing model, through the real SDK.

This is the one module that puts the emulator (``robot.sim``) and the control (``robot.control``)
together. It lives outside ``robot.control`` so that the real control path never imports the
emulator: ``robot.control`` sees only what hardware could measure (docs/architecture.md).
"""

from __future__ import annotations

import logging
from typing import Any

from robot._description import RobotDescription, load_robot_description
from robot.control import ControlSettings, RobotSystem
from robot.sim import ClimbingModel, EmulatedChain, WeakHolds

logger = logging.getLogger(__name__)


class SimulatedRobotSystem(RobotSystem):
    """A :class:`RobotSystem` that also owns the emulated chain and the world behind it.

    ``chain`` is the :class:`~robot.sim.EmulatedChain` (fault injection) and ``world`` the
    :class:`~robot.sim.ClimbingModel` (the simulated truth). ``stop()`` stops the chain too.
    The Bus Watchdog defaults to 1 s: the emulator integrates a stall of its thread (up to
    0.5 s on a loaded machine) at once, which would trip a 100 ms watchdog on every servo. The
    latency timer defaults to 4 ms (reply timeout ~10 ms): the emulator shares the process (and
    its GIL, switched every 5 ms) with the control loop, so it answers later than a real chain.
    """

    def __init__(
        self,
        description: RobotDescription,
        chain: EmulatedChain,
        world: ClimbingModel,
        *,
        terrain: Any = None,
        rate_hz: float = 200.0,
        settings: ControlSettings | None = None,
        watchdog_s: float = 1.0,
        latency_timer_ms: float = 4.0,
    ) -> None:
        self.chain = chain
        self.world = world
        super().__init__(
            description,
            chain.device_path,
            chain.baudrate,
            terrain=terrain,
            rate_hz=rate_hz,
            settings=settings,
            initial_T_world_base=world.base_pose_world(),
            incline_deg=world.incline_deg,
            watchdog_s=watchdog_s,
            latency_timer_ms=latency_timer_ms,
        )

    def stop(self) -> None:
        """Stop the control loop, the bus thread and the emulated chain."""
        try:
            super().stop()
        finally:
            self.chain.stop()


def simulated_system(
    description: RobotDescription | None = None,
    terrain: Any = None,
    *,
    incline_deg: float = 60.0,
    settings: ControlSettings | None = None,
    rate_hz: float = 200.0,
    baudrate: int = 4_000_000,
    start_on_wall_m: tuple[float, float] = (0.0, 0.0),
    grasp_threshold: int = 90,
    weak_holds: WeakHolds | None = None,
) -> SimulatedRobotSystem:
    """Start an emulated chain with a climbing model behind it; return a started system on it.

    The robot starts hand-placed at ``start_on_wall_m`` (base centre, [m] along W's x and
    up-slope) in its nominal stance with all four grippers closed on the rock. ``terrain`` (a
    scored terrain in W) decides where grips hold; None is a flat wall that holds everywhere.
    ``weak_holds`` seeds hidden weak holds in the wall (``robot.sim.WeakHolds``).
    """
    description = description or load_robot_description()
    world = ClimbingModel(
        description, terrain=terrain, incline_deg=incline_deg,
        grasp_threshold=grasp_threshold, start_on_wall_m=start_on_wall_m,
        weak_holds=weak_holds,
    )
    chain = EmulatedChain(
        description.motor_specs(), world, baudrate=baudrate,
        initial_positions_tick=world.start_positions_tick(),
    )
    chain.start()
    system = SimulatedRobotSystem(
        description, chain, world, terrain=terrain, rate_hz=rate_hz, settings=settings
    )
    try:
        system.start()
    except BaseException:
        chain.stop()
        raise
    return system
