"""Climb benchmark: ``limbero climb --fast`` over many seeds, and the planner's speed.

For each seed a synthetic wall (``--height`` m along the slope, 60°) is generated and scored,
and the robot climbs ``--up`` m from 0.4 m above its foot with the planner, in virtual time
(the same checks, the emulated servos and the climbing model, no bus). Prints, per seed, the
JSON report's figures, then the success rate, metres per hour of simulated time, operator
actions per metre, the smallest margins seen and why the failures stopped; and the time to
plan ten steps from the start stance, and the planner's time per step of the climbs (each
``next_step`` call, process CPU and wall clock) beside the host's load average (other work on
the machine stretches the wall clock, not the CPU time). Goals (issue 12): >= 95 % of seeds
reach 2 m on 3 m walls with no falls and no overload faults; a ten-step plan in under a
second.

    .venv/bin/python bench/climb.py [--seeds 0-9] [--height 3] [--up 2]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import time
from typing import Any

import graspability
from app.climb import climb_fast, placeable_start
from app.climb._fast_climb import start_state
from app.server._terrain import assess_from_viewpoint
from robot import load_robot_description
from robot.planner import ClimbGoal, ClimbPlanner
from robot.sim import ClimbingModel


def _seeds(text: str) -> list[int]:
    if "-" in text:
        low, high = text.split("-")
        return list(range(int(low), int(high) + 1))
    return [int(s) for s in text.split(",")]


class _TimedPlanner:
    """The planner with each ``next_step`` timed (wall and this process's CPU) [s]."""

    def __init__(self, planner: ClimbPlanner) -> None:
        self.planner = planner
        self.description = planner.description
        self.wall_s: list[float] = []
        self.cpu_s: list[float] = []

    def next_step(self, *args: Any, **kwargs: Any) -> Any:
        wall, cpu = time.perf_counter(), time.process_time()
        decision = self.planner.next_step(*args, **kwargs)
        self.wall_s.append(time.perf_counter() - wall)
        self.cpu_s.append(time.process_time() - cpu)
        return decision


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--height", type=float, default=3.0)
    parser.add_argument("--up", type=float, default=2.0)
    parser.add_argument("--max-steps", type=int, default=4000)
    args = parser.parse_args()
    description = load_robot_description()
    reports = []
    plan_times: list[float] = []
    plan_cpu: list[float] = []
    step_wall: list[float] = []
    step_cpu: list[float] = []
    loads: list[float] = []
    for seed in _seeds(args.seeds):
        started = time.perf_counter()
        points = graspability.synthetic_test_field(seed=seed, width_m=1.5, height_m=args.height)
        viewpoint = graspability.synthetic_scan_origin(width_m=1.5, height_m=args.height)
        terrain = assess_from_viewpoint(points, "limbero", viewpoint)
        scored_s = time.perf_counter() - started
        planner = ClimbPlanner(description, terrain)
        start = placeable_start(description, terrain, (0.0, -0.5 * args.height + 0.4),
                                planner=planner, up_m=args.up)
        world = ClimbingModel(description, terrain=terrain, start_on_wall_m=start)
        state = start_state(world)
        # a fresh planner: nothing of the start search is remembered
        fresh = ClimbPlanner(description, terrain)
        t0, c0 = time.perf_counter(), time.process_time()
        plan = fresh.plan(state, ClimbGoal.up_by(state.T_world_base, args.up), max_steps=10)
        plan_times.append(time.perf_counter() - t0)
        plan_cpu.append(time.process_time() - c0)
        timed = _TimedPlanner(planner)
        report = climb_fast(description, terrain, up_m=args.up, start_on_wall_m=start,
                            max_steps=args.max_steps,
                            planner=timed).as_json()  # type: ignore[arg-type]
        report["seed"] = seed
        loads.append(os.getloadavg()[0])
        step_wall.extend(timed.wall_s)
        step_cpu.extend(timed.cpu_s)
        reports.append(report)
        print(f"seed {seed}: wall {scored_s:.1f} s, 10-step plan {plan_times[-1]:.2f} s wall "
              f"{plan_cpu[-1]:.2f} s CPU ({len(plan.steps)} steps), per step median "
              f"{statistics.median(timed.wall_s):.2f} s max {max(timed.wall_s):.2f} s "
              f"(load {loads[-1]:.1f}), climb "
              f"{json.dumps(report)}", flush=True)
    reached = [r for r in reports if r["reached"]]
    sim_h = sum(r["sim_seconds"] for r in reports) / 3600.0
    climbed = sum(r["climbed_m"] for r in reports)
    actions = sum(r["operator_actions"] for r in reports)
    print(f"\n{len(reached)}/{len(reports)} seeds reached {args.up:g} m on "
          f"{args.height:g} m walls ({100 * len(reached) / len(reports):.0f} %)")
    print(f"climbed {climbed:.2f} m in {sim_h:.2f} h simulated: {climbed / sim_h:.2f} m/h; "
          f"{actions / max(climbed, 1e-9):.2f} operator actions per metre")
    print(f"falls {sum(r['falls'] for r in reports)}, faults {sum(r['faults'] for r in reports)}"
          f", slips {sum(r['slips'] for r in reports)}, "
          f"refusals {sum(r['refusals'] for r in reports)}")
    stability = [r["min_stability_margin_m"] for r in reports
                 if r["min_stability_margin_m"] is not None]
    torque = [r["min_torque_margin_nm"] for r in reports if r["min_torque_margin_nm"] is not None]
    if stability and torque:
        print(f"smallest margins: stability {min(stability):.3f} m, torque {min(torque):.2f} N·m")
    print(f"wall time per seed: median {statistics.median(r['wall_seconds'] for r in reports):.0f}"
          f" s; 10-step plan: wall median {statistics.median(plan_times):.2f} s, "
          f"max {max(plan_times):.2f} s; CPU median {statistics.median(plan_cpu):.2f} s, max "
          f"{max(plan_cpu):.2f} s")
    p90 = sorted(step_wall)[int(0.9 * len(step_wall))]
    print(f"planner per step ({len(step_wall)} decisions): wall median "
          f"{statistics.median(step_wall):.2f} s, p90 {p90:.2f} s, max {max(step_wall):.2f} s; "
          f"CPU median {statistics.median(step_cpu):.2f} s, max "
          f"{max(step_cpu):.2f} s; host load average (1 min) {min(loads):.1f}-{max(loads):.1f} "
          f"on {os.cpu_count()} CPUs")
    why = collections.Counter(r["stopped_because"] for r in reports if not r["reached"])
    for reason, count in why.most_common():
        print(f"  stopped short x{count}: {reason}")


if __name__ == "__main__":
    main()
