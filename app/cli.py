"""The ``limbero`` command: one entry point, one sub-command per job.

Each sub-command lives in its own module, which exposes ``add_arguments(parser)`` and
``run(args) -> int``. Only the chosen module is imported, so ``limbero score`` does not pay for
viser or uvicorn at start-up (the whole process has a 2 s budget).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "score": ("graspability._cli_score", "score a terrain point cloud for a gripper"),
    "terrain": ("graspability._cli_terrain", "generate terrain (synthetic test field)"),
    "sim-bus": ("robot.sim._cli", "start the emulated Dynamixel chain on a pseudo-terminal"),
    "server": ("app.server._cli", "run the robot server (hardware or --sim)"),
    "console": ("app.console._cli_console", "open the teleoperation console on a robot server"),
    "inspect": ("app.console._cli_inspect", "inspect a terrain scan offline in the console"),
    "play": ("app.console._cli_play", "replay a recorded session in the console"),
    "demo": ("app.console._cli_demo", "simulated robot + console on the synthetic test field"),
    "climb": ("app.climb._cli", "climb a simulated wall headless with the planner (JSON)"),
}


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="limbero", description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=sorted(COMMANDS), help="sub-command")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch to a sub-command; return its exit status (2 for usage and input errors)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in {"-h", "--help"}:
        parser = _top_parser()
        parser.print_help()
        lines = [f"  {name:<9} {help_}" for name, (_, help_) in sorted(COMMANDS.items())]
        print("\ncommands:\n" + "\n".join(lines))
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        _top_parser().parse_args([name])  # prints the choices and exits with status 2
    module_name, help_ = COMMANDS[name]
    module = importlib.import_module(module_name)
    sub = argparse.ArgumentParser(prog=f"limbero {name}", description=help_)
    module.add_arguments(sub)
    parsed = sub.parse_args(rest)
    try:
        return int(module.run(parsed))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
