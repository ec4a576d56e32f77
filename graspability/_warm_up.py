"""Compile the engine's kernels for this CPU into numba's on-disk cache, before the first map.

A new install (or another CPU, numba or Python version) has no usable cached kernels, so its
first map compiles every one of them: ~11 s of CPU on this project's 2-core host, against
~0.5 s for a first map whose kernels load from the cache. ``make setup`` runs this module once
after installing, so the first ``limbero score`` or ``limbero demo`` does not pay for that; a
wheel installed by hand compiles on its first map instead (or run this module). It scores a
small built-in ridge field (6,400 points at 4 mm), which reaches every kernel with the types
every map uses; where the cache lives is numba's choice (``graspability/_jit.py``).

    python -m graspability._warm_up [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

_KERNEL_MODULES = ("_cluster", "_delaunay", "_triangle_fill", "_window_counts")


def ridge_field() -> np.ndarray:
    """(6400, 3) float64: a 0.4 m square of ridges a gripper can close on, metres."""
    x = np.arange(0.0, 0.4, 0.005)
    gx, gy = np.meshgrid(x, x)
    gz = 0.015 * np.sin(40 * gx) * np.cos(35 * gy)
    return np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])


def kernel_cache_stats() -> dict[str, object]:
    """Kernels loaded from numba's cache and compiled in this process, and the cache dirs."""
    from numba.core.registry import CPUDispatcher  # noqa: PLC0415 - only after a map

    loaded = compiled = 0
    dirs: set[str] = set()
    for name in _KERNEL_MODULES:
        module = sys.modules.get(f"{__package__}.{name}")
        for value in (vars(module) if module is not None else {}).values():
            if isinstance(value, CPUDispatcher):
                stats = value.stats
                loaded += sum(stats.cache_hits.values())
                compiled += sum(stats.cache_misses.values())
                if stats.cache_hits or stats.cache_misses:
                    dirs.add(str(stats.cache_path))
    return {"loaded": loaded, "compiled": compiled, "cache_dirs": sorted(dirs)}


def warm_up() -> dict[str, object]:
    """Score the ridge field once; what was compiled, what loaded, and the wall seconds."""
    from . import _assess, _settings  # noqa: PLC0415 - numba loads here, not at import

    start = time.perf_counter()
    scored = _assess.assess(ridge_field(), _settings.load_gripper("limbero"),
                            _settings.MatchingSettings(voxel_size_m=0.004))
    seconds = time.perf_counter() - start
    if scored.counts["graspable"] == 0:  # the clustering kernel would not have run
        raise RuntimeError("the warm-up field gave no graspable point: not every kernel ran")
    return {**kernel_cache_stats(), "seconds": round(seconds, 3)}


def main(argv: list[str] | None = None) -> int:
    """Warm the cache and print what happened."""
    parser = argparse.ArgumentParser(prog="python -m graspability._warm_up",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    result = warm_up()
    if args.json:
        print(json.dumps(result))
    else:
        dirs = ", ".join(result["cache_dirs"]) or "(none)"  # type: ignore[arg-type]
        print(f"graspability kernels: {result['compiled']} compiled, {result['loaded']} loaded "
              f"from the cache in {result['seconds']} s; cache: {dirs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
