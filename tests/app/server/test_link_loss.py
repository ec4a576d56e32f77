"""A dropped heartbeat stops the robot within 0.6 s, grippers closed, and frees the lease."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app import protocol as p
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer
Factory = Callable[..., ScriptClient]

UP_SLOPE = (0.0, math.cos(math.radians(60.0)), math.sin(math.radians(60.0)))


def _moving(t: p.Telemetry) -> bool:
    return t.primitive is not None and t.primitive.progress < 1.0


def test_lost_heartbeat_stops_motion_and_keeps_grips(server: RunningServer,
                                                     client_factory: Factory,
                                                     host_pauses: Any) -> None:
    operator = client_factory(server, token=server.token, name="operator", heartbeat_s=0.1)
    watcher = client_factory(server, name="watcher")
    operator.wait_for(lambda t: all(x.grip == "verified" for x in t.limbs), timeout_s=60)
    ack = operator.send(p.MoveBase(id=operator.next_id(),
                                   displacement_world_m=tuple(0.03 * np.asarray(UP_SLOPE)),
                                   duration_s=4.0))
    assert ack.accepted, ack
    before = watcher.wait_for(lambda t: _moving(t) and t.primitive.progress > 0.3,  # type: ignore[union-attr]
                              timeout_s=5)
    time.sleep(0.1)
    during = watcher.wait_for(_moving, timeout_s=2)
    assert _largest_step(before, during) > 1e-3, "the base move does not move the joints"

    with host_pauses() as pauses:
        last_sent = operator.stop_heartbeat()
        seen: list[tuple[float, p.Telemetry]] = []
        while time.monotonic() - last_sent < 1.6:
            frame = watcher.latest()
            seen.append((time.monotonic(), frame))
    # the deadman stops the motion within 0.6 s (+ a frame and loopback) of the machine's
    # running time: a pause of the whole VM (seen by a separate process) is not time the
    # server could have acted in
    stopped_at = next((received for received, frame in seen if not _moving(frame)), None)
    assert stopped_at is not None, "the motion never stopped after the heartbeat stopped"
    took = stopped_at - last_sent - pauses.within(last_sent, stopped_at)
    assert took < 0.6 + 0.05, (stopped_at - last_sent, took)
    # then the compliant chain comes to rest on the goals the stop left: from the first frame
    # after which no joint moves by more than two encoder ticks (1.53 mrad each; the last
    # settling dithers a tick), while a base move that went on would move them by many
    still_at = None
    for i, (received, frame) in enumerate(seen):
        if received >= stopped_at and all(_largest_step(frame, later) < 3.1e-3
                                          for _, later in seen[i:]):
            still_at = received
            break
    assert still_at is not None, "the robot kept moving after the heartbeat stopped"
    assert still_at - stopped_at - pauses.within(stopped_at, still_at) < 0.5
    assert seen[-1][0] - still_at > 0.5  # and it stayed still for at least half a second
    after = seen[-1][1]
    assert all(x.grip == "verified" for x in after.limbs), after.limbs
    assert all(j.torque_enabled for j in after.joints)
    assert after.controlled is False
    assert server.hub.lease.holder is None
    ack = operator.send(p.Grip(id=operator.next_id(), limb="limb_0"))
    assert not ack.accepted and ack.code == "no_lease"


def _largest_step(earlier: p.Telemetry, later: p.Telemetry) -> float:
    """Largest joint position change between two frames [rad]."""
    old = {j.name: j.position_rad for j in earlier.joints}
    return max(abs(j.position_rad - old[j.name]) for j in later.joints)
