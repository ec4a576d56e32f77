"""The host's own timing floor: a control loop that does nothing, run beside a benchmark.

On a virtual machine the whole guest can be paused by the hypervisor for tens of milliseconds
(seen here: 15–150 ms pauses about every 0.5 s, on both vCPUs at once, even under SCHED_FIFO).
No code in the guest can keep a deadline through that, so a loop's jitter figures mean little
without the floor measured at the same time. ``HostProbe`` runs this file as a separate process
with the same period and the same deadline policy as ``robot.bus.BusThread`` (catch up a late
cycle, give up the phase after a whole period late) and no work at all, for as long as the
benchmark's ``with`` block lasts (it ends the probe by SIGTERM); what it measures is what the host
alone costs.

    .venv/bin/python bench/_host.py [--seconds 10] [--rate 200] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from types import FrameType, TracebackType

from _stats import percentile

_stop = False


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    global _stop  # noqa: PLW0603 (the signal handler's only way to end the loop)
    _stop = True


def null_loop(seconds: float, rate_hz: float) -> dict[str, float]:
    """Run an empty ``rate_hz`` loop for ``seconds`` (or until SIGTERM): rate, jitter, and the
    time lost to pauses."""
    period = 1.0 / rate_hz
    starts: list[float] = []
    begin = deadline = time.monotonic()
    while True:
        now = time.monotonic()
        starts.append(now)
        if _stop or now - begin >= seconds:
            break
        deadline += period
        now = time.monotonic()
        if now > deadline:
            if now - deadline > period:
                deadline = now
            continue
        time.sleep(deadline - now)
    periods = [b - a for a, b in zip(starts, starts[1:], strict=False)]
    jitter = [abs(p - period) for p in periods]
    pauses = [p for p in periods if p > 2 * period]
    return {
        "rate_hz": (len(starts) - 1) / (starts[-1] - starts[0]),
        "jitter_p50_ms": percentile(jitter, 50) * 1e3,
        "jitter_p99_ms": percentile(jitter, 99) * 1e3,
        "jitter_max_ms": max(jitter) * 1e3,
        "pauses": float(len(pauses)),
        "paused_fraction": sum(p - period for p in pauses) / (starts[-1] - starts[0]),
    }


def describe(figures: dict[str, float]) -> str:
    """One line: the floor any loop on this host stands on."""
    return (f"host floor (empty loop, same period, own process): {figures['rate_hz']:.1f} Hz, "
            f"jitter p50 {figures['jitter_p50_ms']:.3f} / p99 {figures['jitter_p99_ms']:.2f} / "
            f"max {figures['jitter_max_ms']:.1f} ms, {figures['pauses']:.0f} pauses over two "
            f"periods, {100 * figures['paused_fraction']:.1f} % of the time paused")


class HostProbe:
    """``with HostProbe() as probe: ...`` then ``probe.figures``, measured over the block."""

    def __init__(self, rate_hz: float = 200.0, *, max_seconds: float = 3600.0) -> None:
        self.seconds = max_seconds
        self.rate_hz = rate_hz
        self.figures: dict[str, float] = {}
        self._proc: subprocess.Popen[str] | None = None

    def __enter__(self) -> HostProbe:
        self._proc = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--seconds", str(self.seconds),
             "--rate", str(self.rate_hz), "--json"],
            stdout=subprocess.PIPE, text=True)
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        assert self._proc is not None
        self._proc.send_signal(signal.SIGTERM)
        out, _ = self._proc.communicate(timeout=30)
        if kind is None:
            self.figures = json.loads(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=200.0)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    signal.signal(signal.SIGTERM, _on_sigterm)
    figures = null_loop(args.seconds, args.rate)
    print(json.dumps(figures) if args.json else describe(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
