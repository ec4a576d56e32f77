"""``limbero sim-bus``: the emulated 20-servo chain on a pty, for any SDK client to talk to.

The first line of stdout is the device path (flushed at once, so a parent process can read it and
open the port); the process then serves until Ctrl-C or SIGTERM. With the robot description the
chain has the robot's servos and a ``ClimbingModel`` behind it; ``--plain`` gives the bare chain
of the 20 contract IDs without a load model.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from robot.bus._motor import MotorSpec
from robot.sim._emulator import EmulatedChain

logger = logging.getLogger(__name__)

LOG_LEVEL = "warning"
"""The default ``--log-level``."""


def plain_chain_servos() -> dict[int, str]:
    """The 20 IDs of docs/architecture.md: limb i joints 10(i+1)+1..+4, gripper 10(i+1)+5."""
    servos: dict[int, str] = {}
    for limb in range(4):
        base = 10 * (limb + 1)
        for k in range(1, 6):
            servos[base + k] = "XM540-W270" if k <= 3 else "XM430-W350"
    return servos


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``limbero sim-bus``."""
    parser.add_argument("--robot", type=Path, default=None,
                        help="robot description TOML (default: LIMBERO's, shipped in the package)")
    parser.add_argument("--terrain", type=Path, default=None,
                        help="terrain point cloud; grips hold only where it is graspable "
                             "(default: a flat wall that holds everywhere)")
    parser.add_argument("--incline", type=float, default=60.0, help="wall incline [deg]")
    parser.add_argument("--baudrate", type=int, default=4_000_000,
                        help="wire speed the recorded wire times assume [bit/s]")
    parser.add_argument("--plain", action="store_true",
                        help="no robot description and no load model: 20 unloaded servos")


def _climbing_chain(args: argparse.Namespace) -> EmulatedChain:
    # Imported here, not at the top: ``--plain`` must not pay for numpy/open3d at start-up.
    from robot import load_robot_description  # noqa: PLC0415
    from robot.sim._climbing import ClimbingModel  # noqa: PLC0415

    description = load_robot_description(args.robot)
    terrain: Any = None
    if args.terrain is not None:
        import graspability  # noqa: PLC0415

        points = graspability.load_point_cloud(args.terrain)
        viewpoint = (
            graspability.read_pcd_viewpoint(args.terrain)
            if str(args.terrain).lower().endswith(".pcd")
            else None
        )
        terrain = graspability.assess(
            points, graspability.load_gripper("limbero"),
            graspability.load_matching_settings("limbero"), viewpoint=viewpoint,
        )
    world = ClimbingModel(description, terrain=terrain, incline_deg=args.incline)
    specs: dict[str, MotorSpec] = description.motor_specs()
    return EmulatedChain(
        specs, world, baudrate=args.baudrate, initial_positions_tick=world.start_positions_tick()
    )


def run(args: argparse.Namespace) -> int:
    """Start the chain, print its device path, serve until interrupted. 2 on bad input."""
    try:
        if args.plain:
            if args.robot is not None or args.terrain is not None:
                print("limbero sim-bus: --plain takes no --robot or --terrain", file=sys.stderr)
                return 2
            chain = EmulatedChain(plain_chain_servos(), baudrate=args.baudrate)
        else:
            chain = _climbing_chain(args)
    except (OSError, ValueError, KeyError) as exc:
        print(f"limbero sim-bus: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = signal.signal(signal.SIGTERM, on_signal)
    path = chain.start()
    try:
        print(path, flush=True)
        print(f"emulating {len(chain.servos)} servos at {chain.baudrate} bit/s; Ctrl-C to stop",
              file=sys.stderr, flush=True)
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        chain.stop()
        signal.signal(signal.SIGTERM, previous)
    return 0
