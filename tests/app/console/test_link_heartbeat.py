"""The console's heartbeat against the real server: the UI's work cannot starve it.

A listener that takes 2.5 s over one telemetry frame (a UI that draws on a busy machine) used
to block the link's loop, so no heartbeat went out and the server, with its 1.5 s timeout in
these tests, stopped the robot and freed the lease. The loop now only does socket I/O.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest

from app import protocol
from app.console._robot_link import RobotLink

pytestmark = [pytest.mark.slow]


def test_a_slow_ui_listener_does_not_cost_the_lease(start_sim: Any, helpers: Any) -> None:
    sim = start_sim(LIMBERO_FLAT_WALL="true")
    wait_until = helpers[0]
    link = RobotLink(sim.ws_url, sim.token)
    leases: list[protocol.LeaseState] = []
    frames: list[int] = []
    blocked = threading.Event()

    def slow_ui(telemetry: protocol.Telemetry) -> None:
        frames.append(telemetry.seq)
        if not blocked.is_set() and link.role == "controller":
            blocked.set()
            time.sleep(2.5)  # the UI stalls for longer than the server's heartbeat timeout

    link.listeners.telemetry.append(slow_ui)
    link.listeners.lease.append(leases.append)
    link.start()
    try:
        wait_until(blocked.is_set, 60, "a telemetry frame while controlling", leases)
        seen = len(frames)
        wait_until(lambda: len(frames) > seen + 5, 30, "telemetry after the stall", leases)
        time.sleep(0.5)  # any lease message from the stall would have arrived by now
        assert link.role == "controller", leases
        assert not [lease for lease in leases if lease.role != "controller"], leases
        assert link.dropped_telemetry > 0  # the frames of the stall were skipped, not queued
    finally:
        link.stop()
