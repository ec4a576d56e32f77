"""Torque off is deliberate (confirm) and cuts every servo; torque on brings them back; the
worm-geared grippers keep holding meanwhile."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from app import protocol as p
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer
Factory = Callable[..., ScriptClient]


def test_torque_off_needs_confirmation_then_cuts_every_servo(server: RunningServer,
                                                             client_factory: Factory) -> None:
    client = client_factory(server, token=server.token, name="operator")
    client.wait_for(lambda t: all(j.torque_enabled for j in t.joints), timeout_s=10)
    client.wait_for(lambda t: t.primitive is None and all(x.grip == "verified" for x in t.limbs),
                    timeout_s=60)  # the start-up pull tests: a torque off would cut them short
    refused = client.send_raw('{"type": "torque_off", "id": "t0", "confirm": false}',
                              message_id="t0")
    assert not refused.accepted and refused.code == "invalid_value"
    assert all(j.torque_enabled for j in client.latest().joints)

    hanging = client.send(p.TorqueOff(id="t1a", confirm=True))
    assert not hanging.accepted and hanging.code == "hanging", hanging
    assert "held_by_person" in hanging.message
    for i, flag in enumerate(("1", '"true"')):
        loose = client.send_raw(
            f'{{"type": "torque_off", "id": "t1b{i}", "confirm": true, "held_by_person": {flag}}}',
            message_id=f"t1b{i}")
        assert not loose.accepted and loose.code == "invalid_value"
    assert all(j.torque_enabled for j in client.latest().joints)
    assert client.send(p.TorqueOff(id="t1", confirm=True, held_by_person=True)).accepted
    off = client.wait_for(lambda t: not any(j.torque_enabled for j in t.joints), timeout_s=5)
    assert all(x.grip in ("verified", "unverified") for x in off.limbs)  # the worms hold
    moved = client.send(p.MoveBase(id="t2", displacement_world_m=(0.0, 0.01, 0.0)))
    assert not moved.accepted and moved.code

    assert client.send(p.TorqueOn(id="t3")).accepted
    client.wait_for(lambda t: all(j.torque_enabled for j in t.joints), timeout_s=5)
    # no person holds the simulated robot: with every joint limp the world lets it fall onto
    # its rope (tests/robot/sim), so what the grips are after this is not asserted here
