"""``limbero climb``: climb a simulated wall headless and print one JSON object at the end.

``limbero climb --fast [--seed N | --terrain F.pcd] [--up M] [--json]`` runs the planner and
the robot's checks against the simulated world in virtual time (no bus), as fast as the CPU
allows; ``--sim`` runs the same loop on the real-time stack (control loop, bus thread, the
real SDK on the emulated chain). Without ``--terrain`` the wall is the synthetic test field,
``--up`` + 1 m tall, and the robot starts 0.4 m above its foot (or up to 0.2 m aside or 0.1 m
higher, the first place where all four feet are on holds and the planner has a first step).
Exit status: 0 when the goal
was reached, 1 when the climb stopped short, 2 on bad arguments (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

MAX_UP_M = 10.0
MAX_STEPS = 20_000
START_ABOVE_FOOT_M = 0.4
"""Where the robot starts on a synthetic wall: its base this far above the wall's foot [m]."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``climb`` options."""
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--fast", action="store_true",
                      help="virtual time against the simulated world, no bus (fast)")
    mode.add_argument("--sim", action="store_true",
                      help="real time: control loop, bus and the emulated servo chain")
    wall = parser.add_mutually_exclusive_group()
    wall.add_argument("--terrain", type=Path, metavar="F.pcd",
                      help="a scan in the world frame (a .pcd's VIEWPOINT is its scanner)")
    wall.add_argument("--seed", type=int, default=0, help="synthetic wall seed (default 0)")
    parser.add_argument("--up", type=float, default=0.3, metavar="M",
                        help="how far to climb up the slope [m] (default 0.3)")
    parser.add_argument("--incline", type=float, default=60.0, metavar="DEG",
                        help="wall incline [deg] (default 60)")
    parser.add_argument("--start", type=str, default=None, metavar="X,T",
                        help="base start on the wall [m] along x and up-slope (default: "
                        f"{START_ABOVE_FOOT_M} m above a synthetic wall's foot; 0,0 for a scan)")
    parser.add_argument("--max-steps", type=int, default=2000, metavar="N",
                        help=f"stop after this many steps, 1..{MAX_STEPS} (default 2000)")
    parser.add_argument("--json", action="store_true",
                        help="print only the JSON object (no progress on stderr)")


def _fail(message: str) -> int:
    print(f"limbero climb: {message}", file=sys.stderr)
    return 2


def _parse_start(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise ValueError(f"--start must be two numbers X,T in metres, got {text!r}")
    x, t = (float(p) for p in parts)
    if not all(math.isfinite(v) and abs(v) <= 20.0 for v in (x, t)):
        raise ValueError(f"--start must be finite and within 20 m, got {text!r}")
    return x, t


def _check(args: argparse.Namespace) -> str:
    if not (math.isfinite(args.up) and 0.0 < args.up <= MAX_UP_M):
        return f"--up must be within (0, {MAX_UP_M:g}] m, got {args.up}"
    if not (math.isfinite(args.incline) and 0.0 < args.incline <= 90.0):
        return f"--incline must be within (0, 90] degrees, got {args.incline}"
    if not 1 <= args.max_steps <= MAX_STEPS:
        return f"--max-steps must be within 1..{MAX_STEPS}, got {args.max_steps}"
    if args.seed < 0:
        return f"--seed must be a non-negative integer, got {args.seed}"
    if args.terrain is not None and not args.terrain.is_file():
        return f"--terrain {args.terrain}: no such file"
    return ""


def _wall(args: argparse.Namespace) -> tuple[Any, tuple[float, float]]:
    """The scored wall and the start; ValueError for a bad scan or start."""
    import graspability  # noqa: PLC0415 (keep `limbero --help` fast)
    from app.server._terrain import assess_from_viewpoint, load_scan  # noqa: PLC0415

    if args.terrain is not None:
        points, viewpoint = load_scan(args.terrain)
        start = (0.0, 0.0)
    else:
        height = args.up + 1.0
        points = graspability.synthetic_test_field(
            seed=args.seed, incline_deg=args.incline, width_m=1.5, height_m=height)
        viewpoint = graspability.synthetic_scan_origin(
            args.incline, width_m=1.5, height_m=height)
        start = (0.0, -0.5 * height + START_ABOVE_FOOT_M)
    terrain = assess_from_viewpoint(points, "limbero", viewpoint)
    if args.start is not None:
        start = _parse_start(args.start)
    return terrain, start


def run(args: argparse.Namespace) -> int:
    """Climb; print the JSON report; 0 reached, 1 stopped short, 2 bad arguments."""
    problem = _check(args)
    if problem:
        return _fail(problem)
    if not args.json:
        logging.basicConfig(level=logging.WARNING, format="%(message)s")
    else:
        logging.disable(logging.WARNING)
    started = time.perf_counter()
    from robot import RobotError, load_robot_description  # noqa: PLC0415
    from robot.planner import ClimbPlanner  # noqa: PLC0415

    try:
        terrain, start = _wall(args)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    description = load_robot_description()
    planner = ClimbPlanner(description, terrain)
    if args.terrain is None and args.start is None:  # put down where the start stance holds
        from app.climb._fast_climb import placeable_start  # noqa: PLC0415

        try:
            start = placeable_start(description, terrain, start, incline_deg=args.incline,
                                    planner=planner, up_m=args.up)
        except RobotError as exc:
            return _fail(f"cannot place the robot: {exc}")
    try:
        if args.fast:
            from app.climb._fast_climb import climb_fast  # noqa: PLC0415

            report = climb_fast(description, terrain, up_m=args.up, start_on_wall_m=start,
                                incline_deg=args.incline, max_steps=args.max_steps,
                                planner=planner)
        else:
            report = _climb_sim(args, description, terrain, start, planner)
    except RobotError as exc:
        return _fail(f"cannot place the robot: {exc}")
    report.wall_seconds = time.perf_counter() - started
    if not args.json:
        print(f"limbero climb: {report.stopped_because}; climbed {100 * report.climbed_m:.1f} "
              f"of {100 * report.goal_m:.0f} cm in {report.steps} steps and "
              f"{report.base_moves} base moves", file=sys.stderr)
    print(json.dumps(report.as_json()))
    return 0 if report.reached else 1


def _climb_sim(args: argparse.Namespace, description: Any, terrain: Any,
               start: tuple[float, float], planner: Any) -> Any:
    from app.climb._fast_climb import _settle, climb  # noqa: PLC0415
    from app.climb._planner_process import PlannerProcess  # noqa: PLC0415
    from app.climb._realtime import RealTimeRobot  # noqa: PLC0415
    from robot.simulated import simulated_system  # noqa: PLC0415

    worker = PlannerProcess(planner)  # planning must not take the GIL from the bus
    try:
        worker.warm()  # the worker starts before the robot does
        system = simulated_system(description, terrain, incline_deg=args.incline,
                                  start_on_wall_m=start)
        try:
            robot = RealTimeRobot(system)
            robot.advance(0.3)
            _settle(robot)  # type: ignore[arg-type]  # the start-up pull tests verify the grips
            return climb(robot, system.world, worker, up_m=args.up,  # type: ignore[arg-type]
                         max_steps=args.max_steps)
        finally:
            system.stop()
    finally:
        worker.close()
