"""The session's MCAP file reads back with every command and acknowledgement, in order."""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app import protocol as p
from app.recording import point_cloud_arrays, read_session
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer
Factory = Callable[..., ScriptClient]


def test_session_file_has_every_command_and_ack_in_order(
        server_factory: Callable[..., RunningServer], client_factory: Factory) -> None:
    server = server_factory(flat_wall=False)  # the scored synthetic field: terrain recorded too
    try:
        client = client_factory(server, token=server.token, name="rec", heartbeat_s=None)
        sent: list[str] = []
        for command in (p.Heartbeat(id="h1"), p.SelectSwingLimb(id="s1", limb="limb_2"),
                        p.Grip(id="g1", limb="limb_2"), p.Stop(id="st1"),
                        p.PreviewFoothold(id="pv1", limb="limb_2", point_world_m=(0, 0, 0),
                                          normal_world=(0, 0, 1))):
            client.send(command)
            sent.append(command.id)
        client.send_raw('{"type": "grip", "id": "bad1", "limb": "limb_9"}', message_id="bad1")
        sent.append("bad1")
        client.latest()
        client.latest()
        received = dict(client.acks)
        client.close()
    finally:
        server.stop()

    messages = list(read_session(server.session_file()))
    topics = [m[0] for m in messages]
    for topic in ("/session", "/robot/description", "/telemetry", "/client/command",
                  "/server/ack", "/server/preview"):
        assert topic in topics, topic
    if not server.settings.flat_wall:  # a flat simulated wall has no terrain to record
        assert "/terrain/points" in topics and "/terrain/scores" in topics
    from_client = [m[2] for m in messages if m[0] in {"/client/command", "/client/invalid"}
                   and m[2]["client"] == _client_id(messages)]
    acks = [m[2]["message"] for m in messages if m[0] == "/server/ack"
            and m[2]["client"] == _client_id(messages)]
    ids_in = [m["message"].get("id") if "message" in m else "bad1" for m in from_client]
    assert ids_in == [None, *sent]  # the hello first (no id), then every command in order
    assert [a["id"] for a in acks] == sent
    assert [a["accepted"] for a in acks] == [received[i].accepted for i in sent]
    assert acks[-1]["code"] == "invalid_value"
    # every ack comes after its command and before the next one
    order = [(m[0], m[2].get("message", {}).get("id", "bad1")) for m in messages
             if m[0] in {"/client/command", "/client/invalid", "/server/ack"}
             and m[2]["client"] == _client_id(messages)][1:]
    assert order == [pair for i in sent for pair in
                     ((("/client/invalid" if i == "bad1" else "/client/command"), i),
                      ("/server/ack", i))]
    assert all("token" not in m[2].get("message", {}) for m in messages
               if m[0] == "/client/command")
    description = next(m[2] for m in messages if m[0] == "/robot/description")
    assert "<robot" in description["urdf"]
    for scores in (m[2] for m in messages if m[0] == "/terrain/scores"):
        assert len(point_cloud_arrays(scores)["score"]) > 0
    telemetry = [m[2] for m in messages if m[0] == "/telemetry"]
    assert len(telemetry) > 5
    assert [t["seq"] for t in telemetry] == sorted(t["seq"] for t in telemetry)


def _client_id(messages: list[tuple[str, int, dict[str, Any]]]) -> str:
    """The recorded id of the one client that said hello as 'rec'."""
    return next(m[2]["client"] for m in messages if m[0] == "/client/command"
                and m[2]["message"].get("type") == "hello" and m[2]["message"]["client"] == "rec")


def test_cut_session_file_plays_up_to_the_cut(server_factory: Callable[..., RunningServer],
                                              tmp_path: Path) -> None:
    server = server_factory()
    time.sleep(3.0)  # several flushed chunks of telemetry
    server.stop()
    data = server.session_file().read_bytes()
    full = list(read_session(server.session_file()))
    # MCAP footer (spec): opcode, length, summary_start u64, ... then the 8-byte magic
    footer = len(data) - 8 - (1 + 8 + 8 + 8 + 4)
    data_end = struct.unpack_from("<Q", data, footer + 9)[0]
    assert 0 < data_end < len(data)
    counts = []
    for fraction in (0.5, 0.7, 0.9):  # what a crash mid-session leaves
        cut = tmp_path / f"cut{fraction}.mcap"
        cut.write_bytes(data[: int(data_end * fraction)])
        played = list(read_session(cut))
        assert played == full[: len(played)]
        counts.append(len(played))
    assert 0 < counts[0] <= counts[1] <= counts[2]
    assert counts[0] < len(full)
