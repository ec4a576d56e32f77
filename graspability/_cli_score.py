"""``limbero score``: score a terrain scan for a gripper and print (or save) the result."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
from pydantic import ValidationError

logger = logging.getLogger(__name__)

LOG_LEVEL = "warning"
"""The default ``--log-level``."""

_PROG = "limbero score"
# Show the stage progress line on stderr when the run is long enough to wonder about.
_PROGRESS_AFTER_S = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command's options."""
    parser.add_argument(
        "file",
        nargs="?",
        help="terrain scan (.pcd, .ply, .xyz, .csv); default: the built-in synthetic test field",
    )
    parser.add_argument(
        "--gripper", default="limbero", help="preset name (limbero, scar-e, hubrobo) or TOML path"
    )
    parser.add_argument("--voxel", type=float, default=None, help="voxel size, m (preset: 0.002)")
    parser.add_argument(
        "--z-threshold",
        type=float,
        default=None,
        help="candidates at least this far above the regression plane, m (preset: 0.0)",
    )
    parser.add_argument(
        "--dense-fill",
        action="store_true",
        help="beyond the reference: fill grid at most one voxel apart (a closed surface)",
    )
    parser.add_argument(
        "--below-plane",
        action="store_true",
        help="beyond the reference: candidates below the regression plane too (concave holds)",
    )
    parser.add_argument("--out", default=None, help="write the result to FILE.npz or FILE.ply")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead")


class _Progress:
    """One self-overwriting stderr line per stage, shown on a terminal once a run gets long."""

    def __init__(self, enabled: bool, after_s: float = _PROGRESS_AFTER_S) -> None:
        self._enabled = enabled
        self._after_s = after_s
        self._start = time.perf_counter()
        self._shown = False

    def __call__(self, stage: str, index: int, total: int) -> None:
        if not self._enabled or time.perf_counter() - self._start < self._after_s:
            return
        self._shown = True
        sys.stderr.write(f"\r{_PROG}: [{index + 1}/{total}] {stage:<12}")
        sys.stderr.flush()

    def close(self) -> None:
        if self._shown:
            sys.stderr.write("\r" + " " * 40 + "\r")
            sys.stderr.flush()


def _is_pcd(path: str) -> bool:
    return path.lower().endswith(".pcd")


def _fail(source: str, reason: str) -> int:
    print(f"{_PROG}: {source}: {reason}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    """Load, assess, report; exit status 2 (one-line reason) for any bad input."""
    # Cheap imports first, so bad input is reported before numba and scipy load.
    from ._io import (  # noqa: PLC0415 - lazy: 2 s budget
        PointCloudError,
        load_point_cloud,
        read_pcd_viewpoint,
    )
    from ._settings import GripperConfigError, load_gripper, load_matching_settings  # noqa: PLC0415 - lazy: 2 s budget

    source = args.file if args.file else "synthetic test field"
    out = Path(args.out) if args.out else None
    if out is not None and out.suffix.lower() not in {".npz", ".ply"}:
        return _fail(str(out), "output must end in .npz or .ply")
    if out is not None and not out.parent.is_dir():
        return _fail(str(out), "output folder does not exist")
    try:
        gripper = load_gripper(args.gripper)
        preset = load_matching_settings(args.gripper)
        overrides: dict[str, float | bool] = {}
        if args.voxel is not None:
            overrides["voxel_size_m"] = args.voxel
        if args.z_threshold is not None:
            overrides["z_threshold_m"] = args.z_threshold
        if args.dense_fill:
            overrides["dense_fill"] = True
        if args.below_plane:
            overrides["candidates_below_plane"] = True
        settings = type(preset).model_validate({**preset.model_dump(), **overrides})
    except GripperConfigError as exc:
        return _fail(args.gripper, str(exc))
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(part) for part in first["loc"])
        return _fail(source, f"invalid setting {field}: {first['msg']}")

    try:
        if args.file:
            points = load_point_cloud(args.file)
            viewpoint = read_pcd_viewpoint(args.file) if _is_pcd(args.file) else None
        else:
            from ._synth import (  # noqa: PLC0415 - lazy: 2 s budget
                synthetic_scan_origin,
                synthetic_test_field,
            )

            points = synthetic_test_field()
            viewpoint = synthetic_scan_origin()
    except PointCloudError as exc:
        return _fail(exc.path, exc.reason)

    from ._assess import assess  # noqa: PLC0415 - lazy: 2 s budget
    from ._errors import TerrainError  # noqa: PLC0415 - lazy: 2 s budget
    from ._export import save_npz, save_ply  # noqa: PLC0415 - lazy: 2 s budget

    progress = _Progress(enabled=sys.stderr.isatty())
    try:
        scored = assess(points, gripper, settings, viewpoint=viewpoint, progress=progress)
    except TerrainError as exc:
        progress.close()
        return _fail(source, str(exc))
    progress.close()

    if out is not None:
        (save_npz if out.suffix.lower() == ".npz" else save_ply)(scored, out)
    for hint in scored.warnings:
        print(f"{_PROG}: {source}: warning: {hint}", file=sys.stderr)

    counts = {
        "points": scored.counts["input_points"],
        "candidates": scored.counts["candidates"],
        "graspable": scored.counts["graspable"],
        "clusters": scored.counts["clusters"],
    }
    if args.json:
        payload = {
            "file": source,
            "gripper": gripper.name,
            "voxel_size_m": settings.voxel_size_m,
            "z_threshold_m": settings.z_threshold_m,
            **counts,
            "max_score": int(scored.score.max()) if scored.score.size else None,
            "seconds": {k: round(v, 6) for k, v in scored.seconds.items()},
            "warnings": list(scored.warnings),
        }
        if out is not None:
            payload["out"] = str(out)
        print(json.dumps(payload))
        return 0
    stages = " ".join(
        f"{name} {secs:.3f}" for name, secs in scored.seconds.items() if name != "total"
    )
    best = int(np.max(scored.score)) if scored.score.size else 0
    print(
        f"{source}: {counts['points']} points, {counts['candidates']} candidates, "
        f"{counts['graspable']} graspable (max {best} %), {counts['clusters']} clusters; "
        f"{gripper.name} at {settings.voxel_size_m * 1000:g} mm; "
        f"seconds: {stages}, total {scored.seconds['total']:.3f}"
        + (f"; wrote {out}" if out is not None else "")
    )
    return 0
