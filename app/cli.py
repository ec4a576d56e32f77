"""The limbero command: one entry point, one sub-command per job.

Each sub-command lives in its own module, which exposes ``add_arguments(parser)`` and
``run(args) -> int``, and may set ``LOG_LEVEL`` (its default ``--log-level``). Only the chosen
module is imported, so ``limbero score`` does not pay for viser or uvicorn at start-up.

Conventions every sub-command keeps: ``--log-level`` (logs go to stderr); ``--port`` is always
the HTTP port a command serves on; errors are one line on stderr with exit status 2 for bad
input; help texts are plain text (what ``--help`` prints is read in a terminal, not rendered).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from types import ModuleType

PROG = "limbero"
DESCRIPTION = "teleoperation console, robot server and graspability engine for LIMBERO"

# name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "score": ("graspability._cli_score", "score a terrain point cloud for a gripper"),
    "terrain": ("graspability._cli_terrain", "generate terrain (synthetic test field)"),
    "sim-bus": ("robot.sim._cli", "start the emulated Dynamixel chain on a pseudo-terminal"),
    "server": ("app.server._cli", "run the robot server (--sim or --device /dev/ttyUSB0)"),
    "console": ("app.console._cli_console", "open the teleoperation console on a robot server"),
    "inspect": ("app.console._cli_inspect", "inspect a terrain scan offline in the console"),
    "play": ("app.console._cli_play", "replay a recorded session in the console"),
    "demo": ("app.console._cli_demo", "simulated robot + console on the synthetic test field"),
    "climb": ("app.climb._cli", "climb a simulated wall headless with the planner (JSON)"),
}

OPTIONAL_MODULES: dict[str, str] = {
    "open3d": "this needs open3d (the synthetic test field, unusual PLY layouts): "
              "pip install 'limbero-console[synth]'",
}
"""Modules of an extra, and what to install when one is missing."""

LOG_LEVELS: tuple[str, ...] = ("debug", "info", "warning", "error")
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def version() -> str:
    """The installed distribution's version (``0+unknown`` in a source tree never installed)."""
    from importlib.metadata import PackageNotFoundError  # noqa: PLC0415 - only for --version
    from importlib.metadata import version as dist_version  # noqa: PLC0415

    try:
        return dist_version("limbero-console")
    except PackageNotFoundError:
        return "0+unknown"


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"{PROG} {version()}")
    parser.add_argument("command", choices=sorted(COMMANDS), help="sub-command")
    return parser


def _print_overview() -> None:
    _top_parser().print_help()
    lines = [f"  {name:<9} {help_}" for name, (_, help_) in sorted(COMMANDS.items())]
    print("\ncommands:\n" + "\n".join(lines)
          + f"\n\n'{PROG} COMMAND --help' lists a command's options.")


def sub_parser(name: str, module: ModuleType) -> argparse.ArgumentParser:
    """The parser of one sub-command: its own options plus the shared ``--log-level``."""
    _, help_ = COMMANDS[name]
    sub = argparse.ArgumentParser(prog=f"{PROG} {name}", description=help_)
    module.add_arguments(sub)
    default = getattr(module, "LOG_LEVEL", "warning")
    sub.add_argument("--log-level", choices=LOG_LEVELS, default=default,
                     help=f"what the logs on stderr show (default {default})")
    for action in sub._actions:  # a command with actions of its own (terrain synth) takes it too
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                child.add_argument("--log-level", choices=LOG_LEVELS, default=argparse.SUPPRESS,
                                   help=f"what the logs on stderr show (default {default})")
    return sub


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch to a sub-command; return its exit status (2 for usage and input errors)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in {"-h", "--help"}:
        _print_overview()
        return 0 if args else 2
    if args[0] == "--version":
        print(f"{PROG} {version()}")
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        _top_parser().parse_args([name])  # prints the choices and exits with status 2
    module = importlib.import_module(COMMANDS[name][0])
    parsed = sub_parser(name, module).parse_args(rest)
    logging.basicConfig(level=parsed.log_level.upper(), format=LOG_FORMAT, stream=sys.stderr)
    try:
        return int(module.run(parsed))
    except KeyboardInterrupt:
        return 130
    except ModuleNotFoundError as exc:
        if exc.name not in OPTIONAL_MODULES:
            raise
        print(f"{PROG} {name}: {OPTIONAL_MODULES[exc.name]}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
