"""Bus benchmark: control-cycle rate and jitter through the real SDK, and the simulated wire time.

Runs a ``BusThread`` at 200 Hz for ``--seconds`` on 20 emulated servos (one sync write of goals +
one sync read of the present state per cycle, a controller thread changing every goal each
cycle), first with the chain in a separate process (``limbero sim-bus --plain``, as real servos
are) and then in-process. Prints the measured rate, period jitter p50/p99/max, stale cycles, the
bus thread's CPU time per cycle, and the wire time one cycle would take at 1, 2 and 4 Mbit/s
(bytes x 10 bits / baud + return delays). Beside each run an empty loop of the same period runs
in a process of its own (``bench/_host.py``): the host's floor, which a VM's pauses set.

    .venv/bin/python bench/bus.py [--seconds 10] [--rate 200]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from _host import HostProbe, describe
from _stats import percentile

from robot.bus import BusThread, DynamixelBus, MotorSpec
from robot.sim import EmulatedChain, Exchange
from robot.sim._cli import plain_chain_servos


def motors() -> dict[str, MotorSpec]:
    """The 20 servos by contract name, with the pitch reducers."""
    out: dict[str, MotorSpec] = {}
    suffix = {1: "yaw", 2: "pitch1", 3: "pitch2", 4: "wrist", 5: "gripper"}
    for sid, model in plain_chain_servos().items():
        limb, k = sid // 10 - 1, sid % 10
        reduction = 3.5 if k in (2, 3, 4) else 1.0
        out[f"limb_{limb}_{suffix[k]}"] = MotorSpec(sid, model, reduction=reduction)
    return out


def thread_cpu_s(native_id: int) -> float:
    """CPU seconds (user + system) a thread of this process has used, from /proc."""
    with open(f"/proc/self/task/{native_id}/stat", encoding="ascii") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_cycles(port: str, seconds: float, rate_hz: float) -> dict[str, float]:
    """Drive a BusThread on ``port`` for ``seconds``; return rate and jitter figures."""
    bus = DynamixelBus(port, 4_000_000, motors(), latency_timer_ms=1.0)
    bus.connect(retries=5)
    thread = BusThread(bus, rate_hz, watchdog_s=0.5)
    thread.start()
    thread.torque_enable().result(timeout=5)
    stop = threading.Event()

    def controller() -> None:
        t0 = time.monotonic()
        names = list(bus.motors)
        while not stop.wait(1.0 / rate_hz):
            t = time.monotonic() - t0
            thread.set_goals({n: 0.2 * math.sin(t + i) for i, n in enumerate(names)})

    ctl = threading.Thread(target=controller, daemon=True)
    ctl.start()
    time.sleep(0.5)  # settle
    assert thread._thread is not None and thread._thread.native_id is not None
    tid = thread._thread.native_id
    first, cpu0 = thread.state().stats, thread_cpu_s(tid)
    start = time.monotonic()
    with HostProbe(rate_hz) as probe:
        time.sleep(seconds)
    last, cpu1 = thread.state().stats, thread_cpu_s(tid)
    stop.set()
    ctl.join()
    starts = [t for t in thread.cycle_starts() if t >= start]
    thread.stop()
    bus.disconnect()
    periods = [b - a for a, b in zip(starts, starts[1:], strict=False)]
    nominal = 1.0 / rate_hz
    jitter = [abs(p - nominal) for p in periods]
    return {
        "rate_hz": (len(starts) - 1) / (starts[-1] - starts[0]),
        "period_mean_ms": statistics.fmean(periods) * 1e3,
        "jitter_p50_ms": percentile(jitter, 50) * 1e3,
        "jitter_p99_ms": percentile(jitter, 99) * 1e3,
        "jitter_max_ms": max(jitter) * 1e3,
        "cycles": float(last.cycles - first.cycles),
        "comm_errors": float(last.comm_errors - first.comm_errors),
        "overruns": float(last.overruns - first.overruns),
        "cpu_ms_per_cycle": (cpu1 - cpu0) / max(1, last.cycles - first.cycles) * 1e3,
        **{f"host_{k}": v for k, v in probe.figures.items()},
    }


def wire_time_per_cycle(exchanges: list[Exchange], baudrate: int) -> float:
    """Mean wire time [s] of one cycle (one sync write + one sync read) at ``baudrate``."""
    writes = [e for e in exchanges if e.instruction == 0x83]
    reads = [e for e in exchanges if e.instruction == 0x82]
    if not writes or not reads:
        raise RuntimeError("no cycle recorded")
    w = statistics.fmean(e.wire_time_s(baudrate) for e in writes)
    r = statistics.fmean(e.wire_time_s(baudrate) for e in reads if e.bytes_in)
    return w + r


def print_figures(title: str, f: dict[str, float]) -> None:
    print(f"{title}:")
    print(f"  rate            {f['rate_hz']:.1f} Hz (period mean {f['period_mean_ms']:.3f} ms)")
    print(f"  period jitter   p50 {f['jitter_p50_ms']:.3f} ms, p99 {f['jitter_p99_ms']:.3f} ms, "
          f"max {f['jitter_max_ms']:.3f} ms")
    print(f"  cycles {f['cycles']:.0f}, failed reads/writes {f['comm_errors']:.0f}, "
          f"overruns {f['overruns']:.0f}")
    print(f"  bus thread CPU  {f['cpu_ms_per_cycle']:.3f} ms per cycle")
    print("  " + describe({k[5:]: v for k, v in f.items() if k.startswith("host_")}))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=200.0)
    args = parser.parse_args()
    print(f"host: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")

    limbero = Path(sys.executable).with_name("limbero")
    proc = subprocess.Popen([str(limbero), "sim-bus", "--plain"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        port = proc.stdout.readline().strip()
        figures = run_cycles(port, args.seconds, args.rate)
        print_figures(f"chain in its own process ({port}), 20 servos, {args.rate:.0f} Hz", figures)
    finally:
        proc.terminate()
        proc.wait(timeout=10)

    chain = EmulatedChain(plain_chain_servos())
    port = chain.start()
    try:
        figures = run_cycles(port, args.seconds, args.rate)
        print_figures("chain in-process (shares the GIL with the bus thread)", figures)
        exchanges = chain.exchanges()
    finally:
        chain.stop()
    print("simulated wire time of one cycle (sync write goal+profile or goal, sync read 126..146,"
          " return delay 0):")
    for baud in (1_000_000, 2_000_000, 4_000_000):
        print(f"  {baud / 1e6:.0f} Mbit/s: {wire_time_per_cycle(exchanges, baud) * 1e3:.3f} ms")
    print(f"load average {os.getloadavg()[0]:.2f} at end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
