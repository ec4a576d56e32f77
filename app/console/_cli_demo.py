"""``limbero demo [--port P]``: the simulated robot and the console on the synthetic field."""

from __future__ import annotations

import argparse
import logging
import sys

from ._demo import Demo
from ._serve import wait_until_interrupted

logger = logging.getLogger(__name__)

SERVER_START_TIMEOUT_S = 600.0
"""How long the demo waits for its robot server. Usually a few seconds; the first run of a new
install also compiles the engine's kernels (numba, cached afterwards): about 20 s on an idle
machine, over a minute on a busy one."""

LOG_LEVEL = "warning"
"""The default ``--log-level``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Console port."""
    parser.add_argument("--port", type=int, default=8080,
                        help="HTTP port of the console (default 8080)")


def run(args: argparse.Namespace) -> int:
    """Start both, print the one URL and the token, serve until Ctrl+C."""
    try:
        demo = Demo(args.port)
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"limbero demo: {exc}", file=sys.stderr)
        return 1
    # The URL first: the page loads while the robot server boots (the console shows
    # "connecting…" until it answers).
    print(f"LIMBERO demo: open {demo.url}  (control token {demo.sim.token}; Ctrl+C ends)",
          flush=True)
    try:
        try:
            demo.wait_ready(timeout_s=SERVER_START_TIMEOUT_S)
        except RuntimeError as exc:
            print(f"limbero demo: {exc}", file=sys.stderr)
            return 1
        wait_until_interrupted()
    finally:
        demo.close()
    return 0
