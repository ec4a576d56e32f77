"""Benchmark of the graspability engine: seconds per stage and peak memory (spec A3).

Each configuration runs in a fresh interpreter so that memory peaks do not mix: the child
imports the engine (timed), loads the scan, runs ``assess`` once cold (the first map in a new
process: numba starts and the compiled kernels load from numba's on-disk cache),
then ``--repeat`` warm runs (median per stage), and reports the peak traced by ``tracemalloc``
(numpy buffers) and the process's ``ru_maxrss`` before and after.

The cold start (issue 13's goals: the first map in a new process < 0.5 s, the whole
``limbero score`` process < 1.5 s, 2 mm test field) is printed side by side with the warm
figure, each twice: with numba's kernel cache warm (the usual case) and cold (a fresh
``NUMBA_CACHE_DIR``: the first run after an install or an upgrade compiles every kernel).
Beside them, the floors they stand on: an interpreter that only starts, one that imports
numpy, one that imports numpy and numba (what no change to the engine can remove), and the
host's own pauses measured by an empty loop in a process of its own (``_host.py``) over the
same interval. Every block starts with the host's load average (the machine is shared; a busy
neighbour inflates every wall time): the CPU seconds of the process are printed beside the
wall seconds for that reason. Nothing is asserted; timing goals live here, never in tests.

    .venv/bin/python bench/scoring.py [--repeat 3] [--quick]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

from _host import HostProbe, describe

REPO = Path(__file__).resolve().parents[1]
TERRAIN = REPO.parent / "shared" / "data" / "terrain"
REFERENCE_SUMMARY = REPO.parent / "shared" / "data" / "reference" / "testfield_L2" / "summary.json"

# (label, scan file name, voxel m)
CONFIGS: list[tuple[str, str, float]] = [
    ("testfield 2 mm", "limbero_testfield.pcd", 0.002),
    ("testfield 3 mm", "limbero_testfield.pcd", 0.003),
    ("testfield 4 mm", "limbero_testfield.pcd", 0.004),
    ("testfield 1 mm", "limbero_testfield.pcd", 0.001),
    ("artificial_rocks 2 mm", "artificial_rocks.pcd", 0.002),
]
STAGE_COLUMNS = ("downsample", "plane_frame", "fill", "voxelize", "score", "cluster", "total")


def _child(scan: str, voxel: float, repeat: int) -> dict[str, object]:
    """Measure one configuration in this (fresh) process."""
    # Imported here so the parent never loads the engine.
    import_start, import_cpu = time.perf_counter(), time.process_time()
    engine = importlib.import_module("graspability")
    assess = engine.assess
    import_s = time.perf_counter() - import_start
    import_cpu_s = time.process_time() - import_cpu
    load_point_cloud = engine.load_point_cloud
    load_gripper = engine.load_gripper
    MatchingSettings = engine.MatchingSettings  # noqa: N806

    points = load_point_cloud(TERRAIN / scan)
    gripper = load_gripper("limbero")
    settings = MatchingSettings(voxel_size_m=voxel)
    rss_before_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    start, cpu_start = time.perf_counter(), time.process_time()
    scored = assess(points, gripper, settings)  # cold: numba starts, the kernels load
    first_s = time.perf_counter() - start
    first_cpu_s = time.process_time() - cpu_start
    runs: list[dict[str, float]] = []
    cpu: list[float] = []
    tracemalloc.start()
    for _ in range(repeat):
        cpu_start = time.process_time()
        runs.append(assess(points, gripper, settings).seconds)
        cpu.append(time.process_time() - cpu_start)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss_after_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    median = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    return {
        "points": int(points.shape[0]),
        "candidates": scored.counts["candidates"],
        "graspable": scored.counts["graspable"],
        "terrain_shape": list(scored.terrain_shape),
        "import_s": import_s,
        "import_cpu_s": import_cpu_s,
        "first_run_s": first_s,
        "first_cpu_s": first_cpu_s,
        "first_stages_s": dict(scored.seconds),
        "median_s": median,
        "best_s": {k: min(r[k] for r in runs) for k in runs[0]},
        "best_cpu_s": min(cpu),
        "median_cpu_s": statistics.median(cpu),
        "traced_peak_mb": traced_peak / 2**20,
        "rss_before_mb": rss_before_mb,
        "rss_peak_mb": rss_after_mb,
    }


def _fill_comparison(repeat: int) -> dict[str, float]:
    """Qhull + LinearNDInterpolator against the compiled sweep + rasterizer on the reference's
    transformed 2 mm cloud (best CPU seconds of ``repeat``), and whether the outputs agree."""
    import numpy as np  # noqa: PLC0415
    from scipy.interpolate import LinearNDInterpolator  # noqa: PLC0415
    from scipy.spatial import Delaunay  # noqa: PLC0415

    fill = importlib.import_module("graspability._occlusion_fill")
    tri_fill = importlib.import_module("graspability._triangle_fill")
    sweep = importlib.import_module("graspability._delaunay")
    clouds = np.load(REFERENCE_SUMMARY.parent / "clouds.npz")
    cloud = clouds["transformed_plane_frame"]
    xy = cloud[:, :2].astype(np.float64)
    z = cloud[:, 2].astype(np.float64)
    lo, hi = cloud.min(axis=0), cloud.max(axis=0)
    g = fill.grid_spacing(cloud.shape[0], float(hi[0] - lo[0]), float(hi[1] - lo[1]))
    xs = fill.accumulated_axis(float(lo[0]), float(hi[0]), g)
    ys = fill.accumulated_axis(float(lo[1]), float(hi[1]), g)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")

    def best(fn: Callable[[], Any]) -> tuple[float, Any]:
        times, out = [], None
        for _ in range(repeat):
            start = time.process_time()
            out = fn()
            times.append(time.process_time() - start)
        return min(times), out

    sweep.delaunay_triangles(xy)  # load the compiled kernels
    qhull_s, tri = best(lambda: Delaunay(xy))
    lnd_s, ref = best(lambda: LinearNDInterpolator(tri, z, fill_value=0.0)(gx, gy))
    sweep_s, simplices = best(lambda: sweep.delaunay_triangles(xy))
    raster_s, ours = best(lambda: tri_fill.interpolate_on_grid(simplices, xy, z, xs, ys))
    same_triangles = {tuple(t) for t in np.sort(np.asarray(simplices), axis=1).tolist()} == {
        tuple(t) for t in np.sort(tri.simplices, axis=1).tolist()
    }
    same_values = bool(
        np.array_equal(np.asarray(ours).astype(np.float32), np.asarray(ref).astype(np.float32))
    )
    return {
        "qhull_s": qhull_s,
        "linear_nd_s": lnd_s,
        "sweep_s": sweep_s,
        "raster_s": raster_s,
        "same_triangles": float(same_triangles),
        "same_float32_values": float(same_values),
    }


def _env(cache_dir: str | None) -> dict[str, str]:
    """This process's environment; with ``cache_dir``, numba's kernel cache there."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    return env


def _run_child(scan: str, voxel: float, repeat: int,
               cache_dir: str | None = None) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, __file__, "--child", scan, str(voxel), "--repeat", str(repeat)],
        capture_output=True, text=True, check=True, timeout=1800, env=_env(cache_dir),
    )
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _process_s(command: list[str], runs: int, cache_dir: str | None = None
               ) -> tuple[float, float]:
    """Median wall and CPU seconds of ``command``, process start to exit (children included)."""
    times, cpu = [], []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(command, capture_output=True, check=True, timeout=1800,
                       env=_env(cache_dir))
        times.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return statistics.median(times), statistics.median(cpu)


def _score_command(scan: str) -> list[str]:
    return [str(Path(sys.executable).with_name("limbero")), "score", str(TERRAIN / scan), "--json"]


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"[load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cpus]"


def _reference_seconds() -> tuple[float, float]:
    """The reference's fastest figures: 16.0 s end to end (spec A3, best median) and the
    fastest of its three voxel-matching runs in the parity summary."""
    summary = json.loads(REFERENCE_SUMMARY.read_text())
    matching_ms = min(run["voxel_matching"] for run in summary["timing_ms_runs"])
    return 16.0, matching_ms / 1000.0


FLOORS: list[tuple[str, str]] = [
    ("python -c pass", "pass"),
    ("python -c 'import numpy'", "import numpy"),
    ("python -c 'import numpy, numba'", "import numpy, numba"),
]
"""Processes no change to the engine can make faster than: the interpreter and the imports."""

FIRST_MAP_GOAL_S = 0.5
WHOLE_PROCESS_GOAL_S = 1.5


def _row(label: str, wall: float, cpu: float, ref_total: float, goal: float | None = None) -> str:
    verdict = "" if goal is None else f"  goal < {goal} s: {'met' if wall < goal else 'NOT met'}"
    return f"  {label:<62} {wall:>8.3f} {cpu:>8.3f} {ref_total / wall:>9.0f}x{verdict}"


def _cold_start(repeat: int, ref_total: float) -> None:
    """The first map and the whole process, kernel cache cold and warm, beside the floors."""
    scan, voxel = "limbero_testfield.pcd", 0.002
    print(f"\ncold start, 2 mm test field, at start {_load()}")
    with HostProbe() as probe:
        with tempfile.TemporaryDirectory(prefix="limbero-numba-") as fresh:
            cold = _run_child(scan, voxel, repeat, cache_dir=fresh)
        warm = _run_child(scan, voxel, repeat)  # numba's default cache, filled by the runs above
        with tempfile.TemporaryDirectory(prefix="limbero-numba-") as fresh:
            whole_cold = _process_s(_score_command(scan), 1, cache_dir=fresh)
        whole_warm = _process_s(_score_command(scan), 3)
        floors = [(label, _process_s([sys.executable, "-c", code], 3)) for label, code in FLOORS]
    print(f"  {'':<62} {'wall s':>8} {'CPU s':>8} {'vs ref':>10}")
    for label, r in (("kernel cache warm", warm), ("kernel cache cold (compiles)", cold)):
        first, first_cpu = r["first_run_s"], r["first_cpu_s"]
        imported, imported_cpu = r["import_s"], r["import_cpu_s"]
        assert isinstance(first, float) and isinstance(first_cpu, float)
        assert isinstance(imported, float) and isinstance(imported_cpu, float)
        print(_row(f"first map in a new process, {label}", first, first_cpu, ref_total,
                   FIRST_MAP_GOAL_S))
        print(_row("  before it: import graspability + assess", imported, imported_cpu,
                   ref_total))
        stages = r["first_stages_s"]
        assert isinstance(stages, dict)
        print("    stages: " + " ".join(f"{k} {v:.3f}" for k, v in stages.items()))
    median, median_cpu = warm["median_s"], warm["median_cpu_s"]
    assert isinstance(median, dict) and isinstance(median_cpu, float)
    print(_row(f"warm map (median of {repeat}, same process)", median["total"], median_cpu,
               ref_total))
    print(_row("whole `limbero score FILE --json`, cache warm (median of 3)", *whole_warm,
               ref_total, WHOLE_PROCESS_GOAL_S))
    print(_row("whole `limbero score FILE --json`, cache cold (1 run)", *whole_cold, ref_total,
               WHOLE_PROCESS_GOAL_S))
    for label, (wall, cpu) in floors:
        print(_row(f"floor: {label} (median of 3)", wall, cpu, ref_total))
    print(f"  {describe(probe.figures)}")
    print("  (wall figures over the floors and the host's pauses are what the engine costs;")
    print("  at a load average above the cpu count, compare CPU seconds)")


def main(argv: list[str] | None = None) -> int:
    """Run every configuration and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per configuration")
    parser.add_argument("--quick", action="store_true", help="2 mm test field only")
    parser.add_argument("--child", nargs=2, metavar=("SCAN", "VOXEL"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        if args.child[0] == "fill-comparison":
            print(json.dumps(_fill_comparison(args.repeat)))
        else:
            print(json.dumps(_child(args.child[0], float(args.child[1]), args.repeat)))
        return 0
    if not TERRAIN.is_dir():
        print(f"shared terrain scans not found at {TERRAIN}", file=sys.stderr)
        return 2
    configs = CONFIGS[:1] if args.quick else CONFIGS
    ref_total, ref_matching = _reference_seconds()
    header = (
        f"{'configuration':<22} {'points':>7} {'cand':>6} "
        + " ".join(f"{c:>10}" for c in STAGE_COLUMNS)
        + f" {'cpu':>6} {'traced MB':>9} {'rss0 MB':>8} {'maxrss MB':>9}"
    )
    print(f"machine: {os.cpu_count()} cpus; at start {_load()}")
    print("seconds are medians of", args.repeat, "in-process runs after one warm-up run;")
    print("traced MB = tracemalloc peak (numpy), rss0 = ru_maxrss after imports and loading,")
    print("maxrss = ru_maxrss peak of the whole child process; cpu = process CPU s per run")
    print(header)
    results: dict[str, dict[str, object]] = {}
    for label, scan, voxel in configs:
        r = _run_child(scan, voxel, args.repeat)
        results[label] = r
        med = r["median_s"]
        assert isinstance(med, dict)
        cells = " ".join(f"{med.get(c, float('nan')):>10.3f}" for c in STAGE_COLUMNS)
        print(
            f"{label:<22} {r['points']:>7} {r['candidates']:>6} {cells} {r['median_cpu_s']:>6.3f} "
            f"{r['traced_peak_mb']:>9.1f} {r['rss_before_mb']:>8.1f} {r['rss_peak_mb']:>9.1f}"
        )
    two_mm = results["testfield 2 mm"]["median_s"]
    best = results["testfield 2 mm"]["best_s"]
    best_cpu = results["testfield 2 mm"]["best_cpu_s"]
    assert isinstance(two_mm, dict) and isinstance(best, dict) and isinstance(best_cpu, float)
    print(
        f"\nreference, fastest figures: total {ref_total:.2f} s (spec A3), "
        f"voxel matching {ref_matching:.2f} s (fastest run in summary.json)"
    )
    print(
        f"speed-up at 2 mm (median wall): end to end {ref_total / two_mm['total']:.0f}x, "
        f"voxel matching {ref_matching / two_mm['score']:.0f}x"
    )
    print(
        f"speed-up at 2 mm (best wall of {args.repeat}): "
        f"end to end {ref_total / best['total']:.0f}x "
        f"({best['total']:.3f} s), voxel matching {ref_matching / best['score']:.0f}x "
        f"({best['score']:.3f} s); best CPU time per run {best_cpu:.3f} s "
        f"({ref_total / best_cpu:.0f}x)"
    )
    cmp = _run_child("fill-comparison", 0.0, args.repeat)
    print(
        f"occlusion fill, CPU s (best of {args.repeat}): Qhull Delaunay {cmp['qhull_s']:.3f} + "
        f"LinearNDInterpolator {cmp['linear_nd_s']:.3f}  vs  sweep {cmp['sweep_s']:.3f} + "
        f"rasterizer {cmp['raster_s']:.3f}; same triangles: {bool(cmp['same_triangles'])}, "
        f"same float32 values: {bool(cmp['same_float32_values'])}"
    )
    _cold_start(args.repeat, ref_total)
    print(f"load average at end {_load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
