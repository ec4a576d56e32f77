"""``limbero inspect [FILE]``: score a scan offline in the console (no robot)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import graspability

from ._inspect_app import InspectApp
from ._scoring import GRIPPER_PRESETS, ScoringKnobs
from ._serve import start_viser, url_of, wait_until_interrupted

logger = logging.getLogger(__name__)

LOG_LEVEL = "info"
"""The default ``--log-level``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """FILE (optional: the built-in synthetic test field), port and the starting knobs."""
    parser.add_argument("file", nargs="?", type=Path,
                        help="scan (.pcd/.ply/.xyz/.csv); default: the synthetic test field")
    parser.add_argument("--port", type=int, default=8080,
                        help="HTTP port of the console (default 8080)")
    parser.add_argument("--gripper", default="limbero", choices=GRIPPER_PRESETS)
    parser.add_argument("--voxel", type=float, default=0.002, help="voxel size [m]")
    parser.add_argument("--z-threshold", type=float, default=0.0, help="z-threshold [m]")
    parser.add_argument("--threshold", type=float, default=90.0,
                        help="graspability threshold [%%]")


def run(args: argparse.Namespace) -> int:
    """Load, start the console, score, and serve until Ctrl+C; 2 on a bad file or knob."""
    try:
        knobs = ScoringKnobs(gripper=args.gripper, voxel_size_m=args.voxel,
                             z_threshold_m=args.z_threshold,
                             graspability_threshold_percent=args.threshold)
        viewpoint = None
        if args.file is None:
            points, label = graspability.synthetic_test_field(), "synthetic test field"
            viewpoint = graspability.synthetic_scan_origin()
        else:
            points, label = graspability.load_point_cloud(args.file), args.file.name
            if args.file.suffix.lower() == ".pcd":
                viewpoint = graspability.read_pcd_viewpoint(args.file)
    except ValueError as exc:
        print(f"limbero inspect: {exc}", file=sys.stderr)
        return 2
    server = start_viser(args.port)
    app = InspectApp(server, points, label=label, knobs=knobs, viewpoint_m=viewpoint,
                     export_stem=Path.cwd() / f"{Path(label).stem.replace(' ', '_')}_map")
    app.rescore(knobs)
    print(f"inspect: {url_of(server)}", flush=True)
    try:
        wait_until_interrupted()
    finally:
        app.close()
        server.stop()
    return 0
