"""Thousands of random frames at /ws: the server stays up and no invalid command reaches the robot.

Frames are drawn around the protocol (right types with wrong fields, wrong values, junk), sent
by the controller; each must get exactly one acknowledgement. A frame reaches
``RobotSystem.submit`` only if it is a valid robot command by ``app.protocol``'s own parser,
and the hub's count of submitted commands must equal the number of such frames.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app import protocol as p
from app.server import ScriptClient
from app.server._commands import SERVER_ONLY_TYPES

RunningServer = Any  # conftest.RunningServer

_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=-0.2, max_value=0.2),
    st.integers(min_value=-10**20, max_value=10**20),
    st.sampled_from([0, 1, -1, 0.5, 1e308, -1e-320]),
)
_scalars = st.one_of(st.none(), st.booleans(), _numbers, st.text(max_size=12))
_names = st.sampled_from([*p.LIMB_NAMES, *p.JOINT_NAMES[:6], "limb_4", "", "LIMB_0", "limb_0 "])
_vectors = st.one_of(st.lists(_numbers, min_size=0, max_size=5), _scalars)
_field_values = st.one_of(_scalars, _names, _vectors,
                          st.dictionaries(st.text(max_size=5), _scalars, max_size=3))
_types = st.sampled_from([*sorted(p.CLIENT_TYPES), "hello", "unknown", "STOP", "", "ack"])
_fields = st.sampled_from(["id", "limb", "joint", "point_world_m", "normal_world", "confirm",
                           "velocity_world_m_s", "displacement_world_m", "duration_s",
                           "override_min_grips", "token", "version", "extra"])


@st.composite
def _frames(draw: st.DrawFn) -> str | bytes:
    kind = draw(st.integers(min_value=0, max_value=9))
    if kind == 0:
        return draw(st.one_of(st.text(max_size=40), st.binary(max_size=40)))
    if kind == 1:
        return json.dumps(draw(_field_values))
    message: dict[str, Any] = {"type": draw(_types)}
    if draw(st.booleans()) or kind > 4:
        message["id"] = draw(st.one_of(st.text(min_size=1, max_size=8,
                                               alphabet="abcXYZ019_-.:"), _scalars))
    for name in draw(st.lists(_fields, max_size=5, unique=True)):
        message[name] = draw(_field_values)
    return json.dumps(message, allow_nan=True)


def _reaches_robot(frame: str | bytes) -> bool:
    try:
        message = p.parse_client_message(frame)
    except p.ProtocolError:
        return False
    return not isinstance(message, p.Hello) and message.type not in SERVER_ONLY_TYPES


@pytest.fixture(scope="module")
def fuzz_client(patient_server: RunningServer) -> Iterator[ScriptClient]:
    client = ScriptClient(patient_server.ws_url, token=patient_server.token, name="fuzz",
                          heartbeat_s=0.1)
    client.connect()
    yield client
    client.close()


_count: dict[str, int] = {"frames": 0, "valid": 0}


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(frames=st.lists(_frames(), min_size=20, max_size=20))
def test_random_frames_never_reach_the_robot_invalid(patient_server: RunningServer,
                                                     fuzz_client: ScriptClient,
                                                     frames: list[str | bytes]) -> None:
    hub = patient_server.hub
    before = _direct_submissions(hub)
    expected = 0
    for frame in frames:
        message_id = _ack_id(frame)
        if message_id is not None:
            fuzz_client.acks.pop(message_id, None)  # ids repeat; wait for this frame's ack
        ack = fuzz_client.send_raw(frame, message_id=message_id)
        valid = _reaches_robot(frame)
        if not valid and _type_of(frame) not in SERVER_ONLY_TYPES:
            assert not ack.accepted and ack.code, (frame, ack)
        expected += valid
        if fuzz_client.role != "controller":  # a random take_control cannot lose the lease
            pytest.fail("the fuzzing client lost control")
    _count["frames"] += len(frames)
    _count["valid"] += expected
    assert _direct_submissions(hub) - before == expected


def _direct_submissions(hub: Any) -> int:
    """Commands the hub submitted for a client frame (a plan's own steps are ``planner:*``)."""
    return sum(n for kind, n in hub.submitted.items() if not kind.startswith("planner:"))


def _ack_id(frame: str | bytes) -> str | None:
    """The id the acknowledgement of ``frame`` will carry (``None`` when none can be read)."""
    try:
        message = p.parse_client_message(frame)
    except p.ProtocolError as exc:
        return exc.message_id
    return None if isinstance(message, p.Hello) else message.id


def _type_of(frame: str | bytes) -> str | None:
    try:
        data = json.loads(frame)
    except (ValueError, UnicodeDecodeError):
        return None
    return data.get("type") if isinstance(data, dict) else None


def test_server_is_still_up_after_the_fuzzing(patient_server: RunningServer,
                                              fuzz_client: ScriptClient) -> None:
    assert _count["frames"] >= 3000 or _count["frames"] == 0  # 0: the fuzz test was deselected
    status = httpx.get(f"{patient_server.http_url}/api/status", timeout=5).json()
    assert status["robot_running"] is True
    assert fuzz_client.send(p.Heartbeat(id="after-fuzz")).accepted
    frame = fuzz_client.latest()
    assert all(math.isfinite(j.position_rad) for j in frame.joints)


def test_frame_ids_are_read_back_like_the_server_reads_them() -> None:
    assert _ack_id('{"type": "grip", "id": "x"}') == "x"
    assert _ack_id('{"type": "grip", "id": 5}') is None
    assert _ack_id('{"type": "hello", "version": 1, "id": "h"}') == "h"  # invalid: extra field
    assert _ack_id("[1]") is None
    assert _reaches_robot('{"type": "stop", "id": "a"}')
    assert not _reaches_robot('{"type": "heartbeat", "id": "a"}')
    assert not _reaches_robot('{"type": "stop", "id": "a", "x": 1}')
    assert not _reaches_robot('{"type": "plan_climb", "id": "a"}')  # the planner answers it

