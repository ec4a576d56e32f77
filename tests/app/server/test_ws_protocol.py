"""/ws: hello and version, typed refusals that change nothing, the control lease, no replays."""

from __future__ import annotations

import json
import statistics
from collections.abc import Callable
from typing import Any

import pytest
from websockets.sync.client import connect

from app import protocol as p
from app.server import HelloRefusedError, ScriptClient

RunningServer = Any  # conftest.RunningServer (conftest modules cannot be imported)
Factory = Callable[..., ScriptClient]


def _goals(server: RunningServer) -> dict[str, float]:
    return {name: j.goal_rad for name, j in server.robot.state().joints.items()}


def test_welcome_then_telemetry(shared_server: RunningServer, client_factory: Factory) -> None:
    client = client_factory(shared_server)
    assert client.welcome is not None
    assert client.welcome.version == p.PROTOCOL_VERSION
    assert client.welcome.role == "observer"
    assert client.welcome.telemetry_rate_hz == 50.0
    frames = [client.latest() for _ in range(10)]
    assert [f.seq for f in frames] == sorted(f.seq for f in frames)
    last = frames[-1]
    assert {j.name for j in last.joints} == set(p.JOINT_NAMES)
    assert {limb.limb for limb in last.limbs} == set(p.LIMB_NAMES)
    assert last.T_world_base is not None and len(last.T_world_base) == 4
    assert last.power_total_w is not None and last.power_total_w > 0
    assert all(j.torque_margin_nm is not None for j in last.joints)


def test_telemetry_rate_is_the_configured_one(server_factory: Callable[..., RunningServer],
                                              client_factory: Factory) -> None:
    """20 Hz instead of the default 50: the median spacing of the frames' server clock (robust
    to the occasional late frame on a loaded host) is the configured period or, on a busy
    host, somewhat longer."""
    server = server_factory(telemetry_rate_hz=20.0)
    client = client_factory(server)
    assert client.welcome is not None and client.welcome.telemetry_rate_hz == 20.0
    frames = [client.latest() for _ in range(30)]
    spacing = [b.time_s - a.time_s for a, b in zip(frames, frames[1:], strict=False)]
    # never faster than configured (the default 50 Hz would space them 0.02 s); a busy host
    # may stretch the period (0.068 s seen at load 8), which is bench/latency.py's to measure
    assert 0.045 <= statistics.median(spacing) <= 0.15


@pytest.mark.parametrize(
    ("hello", "code"),
    [
        ({"type": "hello", "version": p.PROTOCOL_VERSION + 1}, "wrong_version"),
        ({"type": "hello", "version": p.PROTOCOL_VERSION, "token": "not-the-token"}, "bad_token"),
        ({"type": "stop", "id": "s1"}, "hello_required"),
        ({"type": "hello"}, "invalid_value"),
        ("definitely not json", "malformed"),
    ],
)
def test_bad_hello_gets_a_typed_refusal_and_close(shared_server: RunningServer,
                                                  hello: object, code: str) -> None:
    before = sum(shared_server.hub.submitted.values())
    with connect(shared_server.ws_url) as ws:
        ws.send(hello if isinstance(hello, str) else json.dumps(hello))
        refusal = p.parse_server_message(ws.recv(timeout=5))
        assert isinstance(refusal, p.HelloRefused)
        assert refusal.code == code
        assert refusal.server_version == p.PROTOCOL_VERSION
        with pytest.raises(Exception):  # the server closes right after
            ws.recv(timeout=5)
        assert ws.close_code == p.CLOSE_REFUSED
    assert sum(shared_server.hub.submitted.values()) == before


def test_script_client_raises_on_wrong_version(shared_server: RunningServer,
                                               client_factory: Factory) -> None:
    client = client_factory(shared_server, connect=False)
    with pytest.raises(HelloRefusedError) as caught:
        client.connect(version=99)
    assert caught.value.refusal.code == "wrong_version"


@pytest.mark.parametrize(
    ("frame", "message_id", "code"),
    [
        ("{not json", None, "malformed"),
        ('["a", "list"]', None, "malformed"),
        ('{"type": "teleport", "id": "u1"}', "u1", "unknown_type"),
        ('{"type": "grip", "id": "g1", "limb": "limb_7"}', "g1", "invalid_value"),
        ('{"type": "jog_limb", "id": "j1", "limb": "limb_0", "velocity_world_m_s": [5, 0, 0]}',
         "j1", "invalid_value"),
        ('{"type": "set_foothold", "id": "f1", "limb": "limb_0", "point_world_m": [0, 0, 0],'
         ' "normal_world": [0, 0, 2]}', "f1", "invalid_value"),
        ('{"type": "move_base", "id": "m1", "displacement_world_m": [0, 1e309, 0]}', "m1",
         "invalid_value"),
        ('{"type": "torque_off", "id": "t1", "confirm": false}', "t1", "invalid_value"),
        ('{"type": "reboot_joint", "id": "r1", "joint": "limb_0_knee"}', "r1", "invalid_value"),
        ('{"type": "hello", "version": 1}', None, "hello_required"),
    ],
)
def test_bad_commands_are_refused_and_change_nothing(shared_server: RunningServer,
                                                     client_factory: Factory, frame: str,
                                                     message_id: str | None, code: str) -> None:
    client = client_factory(shared_server, token=shared_server.token)
    assert client.role == "controller"
    # the robot's own start-up pull tests move the goals: compare from when it stands idle
    client.wait_for(lambda t: t.primitive is None and all(x.grip == "verified" for x in t.limbs),
                    timeout_s=90)
    goals, submitted = _goals(shared_server), dict(shared_server.hub.submitted)
    ack = client.send_raw(frame, message_id=message_id)
    assert not ack.accepted
    assert ack.code == code
    assert ack.message
    assert dict(shared_server.hub.submitted) == submitted
    assert _goals(shared_server) == goals
    # still connected and still in control
    assert client.send(p.Heartbeat(id=client.next_id())).accepted


def test_second_client_cannot_command_without_the_lease(shared_server: RunningServer,
                                                        client_factory: Factory) -> None:
    controller = client_factory(shared_server, token=shared_server.token, name="first")
    assert controller.role == "controller"
    other = client_factory(shared_server, token=shared_server.token, name="second")
    other.latest()  # the lease state is sent before any telemetry
    assert other.role == "observer"
    assert "another client" in other.leases[-1].reason
    submitted = dict(shared_server.hub.submitted)
    for command in (p.Grip(id="o1", limb="limb_0"), p.MoveBase(id="o2", displacement_world_m=(
            0, 0.01, 0)), p.Heartbeat(id="o3"), p.SelectSwingLimb(id="o4", limb="limb_1")):
        ack = other.send(command)
        assert not ack.accepted and ack.code == "no_lease", ack
    ack = other.send(p.TakeControl(id="o5", token=shared_server.token))
    assert not ack.accepted and ack.code == "lease_taken"
    anonymous = client_factory(shared_server, name="anonymous")
    ack = anonymous.send(p.Stop(id="a1"))
    assert not ack.accepted and ack.code == "no_lease"
    assert dict(shared_server.hub.submitted) == submitted
    # a token holder that only watches may still stop the robot
    ack = other.send(p.Stop(id="o6"))
    assert ack.accepted, ack
    assert shared_server.hub.submitted["stop"] == submitted.get("stop", 0) + 1
    assert controller.send(p.Heartbeat(id=controller.next_id())).accepted


def test_lease_passes_on_when_the_controller_leaves(shared_server: RunningServer,
                                                    client_factory: Factory) -> None:
    first = client_factory(shared_server, token=shared_server.token, name="leaver")
    watcher = client_factory(shared_server, token=shared_server.token, observe=True,
                             name="watcher")
    assert first.role == "controller" and watcher.role == "observer"
    first.close()
    watcher.wait_for(lambda t: not t.controlled, timeout_s=2.0)
    assert watcher.leases[-1].controlled is False
    ack = watcher.send(p.TakeControl(id="w1", token=shared_server.token))
    assert ack.accepted, ack
    watcher.latest()
    assert watcher.role == "controller"
    assert watcher.send(p.Heartbeat(id="w2")).accepted


def test_reconnect_never_replays_old_commands(shared_server: RunningServer,
                                              client_factory: Factory) -> None:
    first = client_factory(shared_server, token=shared_server.token, heartbeat_s=None)
    first.send(p.Heartbeat(id="r0"))
    submitted = dict(shared_server.hub.submitted)
    first.close()  # the server stops the robot when its controller leaves (one stop)
    second = client_factory(shared_server, token=shared_server.token, name="again")
    assert second.role == "controller"
    second.latest()
    second.latest()
    assert second.acks == {}, "the new connection received acknowledgements it never asked for"
    expected = dict(submitted)
    expected["stop"] = expected.get("stop", 0) + 1
    assert dict(shared_server.hub.submitted) == expected


def test_previews_run_beside_the_loop_and_are_bounded(shared_server: RunningServer,
                                                      client_factory: Factory) -> None:
    client = client_factory(shared_server, name="previewer")
    requests = [p.PreviewFoothold(id=f"pv{i}", limb="limb_1", point_world_m=(0.0, 0.0, 0.0),
                                  normal_world=(0.0, 0.0, 1.0)) for i in range(12)]
    for request in requests:
        client.send_nowait(request)
    acks = [client.wait_ack(r.id) for r in requests]
    accepted = [a.id for a in acks if a.accepted]
    busy = [a for a in acks if not a.accepted]
    assert accepted and busy, acks
    assert all(a.code == "busy" for a in busy)
    for message_id in accepted:
        assert client.wait_preview(message_id).limb == "limb_1"
    deadline = client.latest().time_s + 1.0
    while client.latest().time_s < deadline:
        pass
    assert set(client.previews) == set(accepted)  # one preview per accepted request, no more
