"""A jog over /ws is a reference velocity that expires 0.5 s after its last renewal."""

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

UP = np.array([0.0, math.cos(math.radians(60.0)), math.sin(math.radians(60.0))])


def _foot(t: p.Telemetry) -> np.ndarray:
    return np.asarray(next(x for x in t.limbs if x.limb == "limb_0").foot_world_m)


def test_jog_moves_the_foot_and_expires(server: RunningServer, client_factory: Factory) -> None:
    client = client_factory(server, token=server.token, name="jogger")
    # the hand-placed grips count once the start-up pull tests verified them
    client.wait_for(lambda t: all(x.grip == "verified" for x in t.limbs), timeout_s=120)
    assert client.send(p.SelectSwingLimb(id=client.next_id(), limb="limb_0")).accepted
    assert client.send(p.Release(id=client.next_id(), limb="limb_0")).accepted
    start = client.wait_for(lambda t: next(x for x in t.limbs if x.limb == "limb_0").grip
                            == "open" and t.primitive is None, timeout_s=60)
    velocity = tuple(0.03 * UP)
    ack = client.send(p.JogLimb(id=client.next_id(), limb="limb_0", velocity_world_m_s=velocity))
    assert ack.accepted, ack
    renewals_until = time.monotonic() + 1.0  # renewed for 1 s, then left to expire
    while time.monotonic() < renewals_until:
        time.sleep(0.2)
        assert client.send(p.JogLimb(id=client.next_id(), limb="limb_0",
                                     velocity_world_m_s=velocity)).accepted
    time.sleep(1.0)  # 0.5 s expiry + margin
    stopped = client.latest()
    time.sleep(0.5)
    later = client.latest()
    travelled = (_foot(stopped) - _foot(start)) @ UP
    # ~1.5 s of 3 cm/s (1 s renewed + 0.5 s expiry); slack for the start-up and a loaded host
    assert 0.02 < travelled < 0.06, travelled
    assert np.linalg.norm(_foot(later) - _foot(stopped)) < 1e-3, "the jog did not expire"
    assert later.time_s - stopped.time_s > 0.4
