"""World benchmark: the simulated robot's supply power per phase, the physics' cost, the lag.

Starts the simulated robot (``robot.simulated.simulated_system``: emulated chain + climbing world
on the flat 60 deg wall, through the real SDK) and samples the world's truth at 50 Hz through
phases: standing on four grips, a base move of 2 cm up-slope on four grips, releasing limb_0
(three grips), a base move on three grips, and gripping again. For each phase it prints the
supply power (``EmulatedChain.supply_power_w``: I^2 R + mechanical + standby at 12 V) mean /
p95 / peak, and the peak joint torque. Then the physics' cost (closed-chain solves: count, mean
CPU time; emulator wake-ups: mean / max CPU time) and, with two CPU-bound neighbour processes
per core (ended by PID), the simulated time's lag behind the wall clock and any dropped time.

    .venv/bin/python bench/world.py [--load-seconds 5]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable

from robot.control import commands as cmd
from robot.simulated import SimulatedRobotSystem, simulated_system

_BURN = "while True:\n    sum(i * i for i in range(10_000))\n"


def _sample(sim: SimulatedRobotSystem, seconds: float,
            until: Callable[[], bool] | None = None) -> tuple[list[float], float]:
    powers: list[float] = []
    peak_torque = 0.0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        powers.append(sim.chain.supply_power_w())
        peak_torque = max([peak_torque, *map(abs, sim.world.joint_torques().values())])
        if until is not None and until():
            break
        time.sleep(0.02)
    return powers, peak_torque


def _print_phase(name: str, powers: list[float], peak_torque: float) -> None:
    ordered = sorted(powers)
    p95 = ordered[int(0.95 * (len(ordered) - 1))]
    print(f"  {name:28s} power mean {statistics.fmean(powers):5.1f} W  p95 {p95:5.1f} W  "
          f"peak {max(powers):5.1f} W   peak joint torque {peak_torque:5.2f} N·m")


def _idle(sim: SimulatedRobotSystem, after_s: float = 1.0) -> Callable[[], bool]:
    """True once no primitive runs, checked from ``after_s`` on (it takes a tick to start)."""
    start = time.monotonic()
    return lambda: time.monotonic() - start > after_s and sim.state().primitive is None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--load-seconds", type=float, default=5.0)
    args = parser.parse_args()
    sim = simulated_system()
    try:
        up = sim.world.base_pose_world()[:3, 0]
        print("supply power per phase (flat 60 deg wall):")
        _print_phase("start-up (pull tests)", *_sample(sim, 30.0, lambda: all(
            limb.grip == "verified" for limb in sim.state().limbs.values())))
        _print_phase("standing, four grips", *_sample(sim, 2.0))
        result = sim.submit(cmd.MoveBase(tuple(0.02 * up), duration_s=2.0))
        print(f"  (base move on four grips: {result.code} {result.message})")
        _print_phase("base move, four grips", *_sample(sim, 6.0, _idle(sim)))
        sim.submit(cmd.SelectSwingLimb("limb_0"))
        result = sim.submit(cmd.Release("limb_0"))
        print(f"  (release limb_0: {result.code} {result.message})")
        _print_phase("release limb_0", *_sample(sim, 6.0, _idle(sim)))
        _print_phase("standing, three grips", *_sample(sim, 2.0))
        result = sim.submit(cmd.MoveBase(tuple(0.01 * up), duration_s=2.0))
        print(f"  (base move on three grips: {result.code} {result.message})")
        _print_phase("base move, three grips", *_sample(sim, 6.0, _idle(sim)))
        result = sim.submit(cmd.Grip("limb_0"))
        _print_phase("grip limb_0", *_sample(sim, 6.0, _idle(sim)))
        print(f"  world grips: {sim.world.grip_states()}")
        world, physics = sim.world, sim.chain.physics_stats()
        print("physics cost:")
        print(f"  closed-chain solves {world.solves}, mean "
              f"{1e3 * world.solve_seconds / max(1, world.solves):.2f} ms CPU each")
        print(f"  emulator wake-ups {physics['wakes']:.0f}, mean {1e3 * physics['mean_wake_s']:.2f}"
              f" ms, max {1e3 * physics['max_wake_s']:.1f} ms; sim time {physics['sim_time_s']:.1f}"
              f" s, lag {physics['lag_s']:.3f} s, dropped {physics['dropped_s']:.3f} s")
        count = 2 * (os.cpu_count() or 2)
        burners = [subprocess.Popen([sys.executable, "-c", _BURN]) for _ in range(count)]
        try:
            start = sim.chain.physics_stats()
            lags = []
            deadline = time.monotonic() + args.load_seconds
            while time.monotonic() < deadline:
                lags.append(sim.chain.sim_lag_s())
                time.sleep(0.02)
            end = sim.chain.physics_stats()
        finally:
            for proc in burners:
                os.kill(proc.pid, signal.SIGTERM)
            for proc in burners:
                proc.wait(timeout=10)
        print(f"under load ({count} CPU-bound neighbours, {args.load_seconds:.0f} s):")
        print(f"  sim time advanced {end['sim_time_s'] - start['sim_time_s']:.2f} s, lag mean "
              f"{statistics.fmean(lags):.3f} s max {max(lags):.3f} s, dropped "
              f"{end['dropped_s'] - start['dropped_s']:.3f} s, max wake-up "
              f"{1e3 * end['max_wake_s']:.1f} ms; faults {dict(sim.state().faults)}")
    finally:
        sim.stop()


if __name__ == "__main__":
    main()
