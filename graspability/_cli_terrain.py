"""``limbero terrain``: make terrain files, for now the synthetic rocky test field.

``limbero terrain synth [--seed N] [--incline 60] [--width 1.5] [--height 1.0] --out F.pcd``
writes the field that the demo
and ``limbero score`` use by default as a binary PCD (x y z float32, world frame W), so other
tools (open3d, CloudCompare, PCL) can open it; its VIEWPOINT is the virtual scanner's position
in W (see ``synthetic_scan_origin``). Bad arguments get one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

logger = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``synth`` action and its options to ``parser``."""
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    synth = actions.add_parser(
        "synth", help="write the synthetic rocky test field (world frame W, z up) to a .pcd"
    )
    synth.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    synth.add_argument(
        "--incline",
        type=float,
        default=60.0,
        metavar="DEG",
        help="wall incline from horizontal in degrees, 0..90 (default 60)",
    )
    synth.add_argument(
        "--width", type=float, default=1.5, metavar="M",
        help="field width along the wall's horizontal in metres, 0.2..20 (default 1.5)",
    )
    synth.add_argument(
        "--height", type=float, default=1.0, metavar="M",
        help="field height along the slope in metres, 0.2..20 (default 1.0; 3 for a 2 m climb)",
    )
    synth.add_argument("--out", type=Path, required=True, metavar="F.pcd", help="output file")


def run(args: argparse.Namespace) -> int:
    """Generate and write the field; return 0, or 2 after one line on stderr."""
    out: Path = args.out
    if out.suffix.lower() != ".pcd":
        return _fail(f"--out must end in .pcd, got '{out}'")
    if not out.parent.is_dir():
        return _fail(f"{out}: folder '{out.parent}' does not exist")
    from graspability._io import write_pcd  # noqa: PLC0415 (keep `limbero --help` fast)
    from graspability._synth import (  # noqa: PLC0415
        synthetic_scan_origin,
        synthetic_test_field,
    )

    started = time.perf_counter()
    try:
        points = synthetic_test_field(
            seed=args.seed, incline_deg=args.incline, width_m=args.width, height_m=args.height
        )
    except ValueError as exc:
        message = str(exc).replace("incline_deg", "--incline")
        return _fail(message.replace("width_m", "--width").replace("height_m", "--height"))
    viewpoint = synthetic_scan_origin(args.incline, width_m=args.width, height_m=args.height)
    try:
        write_pcd(points, out, viewpoint_m=viewpoint)
    except OSError as exc:
        return _fail(f"{out}: cannot write: {exc.strerror or exc}")
    seconds = time.perf_counter() - started
    print(
        f"wrote {len(points)} points to {out} (seed {args.seed}, incline {args.incline:g} deg, "
        f"{args.width:g} m x {args.height:g} m, {seconds:.2f} s)"
    )
    return 0


def _fail(message: str) -> int:
    print(f"limbero terrain: {message}", file=sys.stderr)
    return 2
