"""An injected overload shows as a fault in telemetry; a reboot command recovers it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from app import protocol as p
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer
Factory = Callable[..., ScriptClient]


def test_overload_fault_then_reboot(server: RunningServer, client_factory: Factory) -> None:
    client = client_factory(server, token=server.token, name="operator")
    client.wait_for(lambda t: all(x.grip == "verified" for x in t.limbs), timeout_s=60)
    joint_id = server.robot.description.motor_specs()["limb_1_pitch1"].id
    assert server.robot.chain is not None
    server.robot.chain.inject_overload(joint_id)

    faulted = client.wait_for(lambda t: any(f.source == "limb_1_pitch1" for f in t.faults),
                              timeout_s=5)
    fault = next(f for f in faulted.faults if f.source == "limb_1_pitch1")
    assert "overload" in fault.code.lower()
    joint = next(j for j in faulted.joints if j.name == "limb_1_pitch1")
    assert joint.fault is not None and "overload" in joint.fault.lower()

    ack = client.send(p.RebootJoint(id=client.next_id(), joint="limb_1_pitch1"))
    assert ack.accepted, ack
    recovered = client.wait_for(lambda t: not t.faults, timeout_s=10)
    joint = next(j for j in recovered.joints if j.name == "limb_1_pitch1")
    assert joint.fault is None
    assert joint.torque_enabled
    assert all(x.grip == "verified" for x in recovered.limbs)
