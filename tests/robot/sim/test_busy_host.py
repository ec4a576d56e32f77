"""On a busy host the simulated world falls behind honestly; it never invents faults.

A CPU-bound neighbour process (started and ended here, by its PID) competes with the simulated
robot for the cores. The robot must see no false "no fresh servo readings", no grip "closed on
nothing" and no "slipping" while it stands still on four grips, and the world keeps all four.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from robot.simulated import simulated_system

_BURN = "import time\nwhile True:\n    sum(i * i for i in range(10_000))\n"


@pytest.fixture
def busy_neighbours() -> Iterator[list[int]]:
    """Two CPU-bound processes per core, ended by PID afterwards."""
    count = 2 * (os.cpu_count() or 2)
    procs = [subprocess.Popen([sys.executable, "-c", _BURN]) for _ in range(count)]
    try:
        yield [p.pid for p in procs]
    finally:
        for proc in procs:
            os.kill(proc.pid, signal.SIGTERM)
        for proc in procs:
            proc.wait(timeout=10)


def test_a_busy_neighbour_does_not_produce_false_faults(busy_neighbours: list[int]) -> None:
    system = simulated_system()
    try:
        events: set[str] = set()
        faults: set[str] = set()
        grips: set[str] = set()
        deadline = time.monotonic() + 6.0
        while time.monotonic() < deadline:
            state = system.state()
            events.add(state.last_event)
            for name, reasons in state.faults.items():
                faults.update(f"{name}: {r}" for r in reasons)
            grips.update(limb.grip for limb in state.limbs.values())
            time.sleep(0.05)
        world = system.world
        chain = system.chain
        assert not any("no fresh servo readings" in f for f in faults), faults
        assert not any("closed on nothing" in e or "slipping" in e for e in events), events
        assert grips <= {"gripped", "unverified", "verified"}, grips  # none slipped or open
        assert set(world.grip_states().values()) == {"gripped"}
        # the simulation kept going; what it could not keep up with is reported as lag
        physics = chain.physics_stats()
        assert physics["sim_time_s"] > 0.5
        assert 0.0 <= chain.sim_lag_s() <= chain.max_lag_s
    finally:
        system.stop()
