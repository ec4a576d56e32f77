"""Session files that are valid MCAP but not what we record, or damaged: read what can be read.

The files are built with the ``mcap`` writer: our topic names with other content (a telemetry
that is a list, ``faults: 3``, a command that is text, bytes that are not JSON), and complete
files with one chunk damaged, whose later chunks and summary are intact.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from app import protocol
from app.console._session import load_session
from app.recording import ReadReport, read_session
from app.server._recorder import point_cloud_message

T0 = 1_700_000_000_000_000_000
ROOT = Path(__file__).resolve().parents[2]
TOPICS = ("/telemetry", "/client/command", "/server/ack", "/robot/description",
          "/terrain/points", "/terrain/scores", "/terrain/summary", "/faults", "/lease")


def _telemetry(seq: int) -> dict[str, Any]:
    joints = tuple(protocol.JointTelemetry(name=n, position_rad=0.01 * seq, velocity_rad_s=0.0,
                                           current_a=0.0, torque_nm=float(seq), power_w=1.0)
                   for n in protocol.JOINT_NAMES)
    message: dict[str, Any] = protocol.Telemetry(seq=seq, time_s=0.02 * seq,
                                                 joints=joints).model_dump(mode="json")
    return message


def _write(path: Path, messages: list[tuple[str, bytes]], *, chunk_every: int = 0,
           compression: CompressionType = CompressionType.ZSTD) -> None:
    """An MCAP file of JSON channels for ``messages`` (topic, raw data), 10 ms apart; with
    ``chunk_every`` a chunk is closed after every that many messages."""
    with path.open("wb") as stream:
        writer = Writer(stream, compression=compression, chunk_size=1 << 20)
        writer.start(profile="", library="test")
        schema = writer.register_schema("any", "jsonschema", b'{"type": "object"}')
        channels = {t: writer.register_channel(t, "json", schema) for t in TOPICS}
        for i, (topic, data) in enumerate(messages):
            writer.add_message(channels[topic], T0 + i * 10_000_000, data, T0 + i * 10_000_000)
            if chunk_every and (i + 1) % chunk_every == 0:
                writer.flush()  # close the chunk here, as the recorder does every flush
        writer.finish()


def _json(value: Any) -> bytes:
    return json.dumps(value).encode()


def test_our_topics_with_other_content_are_skipped_and_counted(tmp_path: Path) -> None:
    cloud = point_cloud_message(np.zeros((2, 3), np.float32),
                                fields={"score": np.array([90.0, 10.0]),
                                        "graspable": np.array([1.0, 0.0])})
    messages = [
        ("/robot/description", _json({"urdf": 42})),
        ("/robot/description", _json({"urdf": "<robot name='r'/>"})),
        ("/telemetry", _json([1, 2, 3])),  # valid JSON, not an object
        ("/telemetry", _json({**_telemetry(0), "faults": 3})),
        ("/telemetry", _json({"seq": "x"})),
        ("/telemetry", b"\xff not json"),
        *[("/telemetry", _json(_telemetry(k))) for k in range(1, 6)],
        ("/client/command", _json({"client": "a", "message": "grip limb_0"})),
        ("/client/command", _json({"client": "a", "message": {
            "type": "set_foothold", "id": "c1", "limb": "limb_0", "point_world_m": "here"}})),
        ("/client/command", _json({"client": "a", "message": {"type": "grip", "id": "c2",
                                                               "limb": "limb_0"}})),
        ("/server/ack", _json({"client": "a", "message": ["accepted"]})),
        ("/server/ack", _json({"client": "a", "message": {"id": "c2", "command": "grip",
                                                           "accepted": True}})),
        ("/terrain/scores", _json({**cloud, "data": "not base64 !"})),
        ("/terrain/scores", _json({**cloud, "fields": 7})),
        ("/terrain/scores", _json(cloud)),
        ("/terrain/summary", _json({"clusters_m": "many", "voxel_size_m": 0.004})),
        ("/terrain/summary", _json({"clusters_m": [[0.0, 0.0, 0.0]], "voxel_size_m": 0.004})),
    ]
    path = tmp_path / "foreign.mcap"
    _write(path, messages)
    session = load_session(path)  # no traceback
    assert [int(round(t * 100)) for t in session.telemetry_times_s] == list(range(6, 11))
    assert [session.telemetry_at(t).seq for t in session.telemetry_times_s] == [1, 2, 3, 4, 5]
    np.testing.assert_allclose(session.torques_nm["limb_0"][0], [1, 2, 3, 4, 5])
    np.testing.assert_allclose(session.power_w, [20.0] * 5)
    assert session.urdf == "<robot name='r'/>"
    assert [(e.kind, e.message_id) for e in session.events] == [("command", "c2"), ("ack", "c2")]
    assert session.terrain is not None and session.terrain.graspable.tolist() == [True, False]
    np.testing.assert_allclose(session.terrain.clusters, [[0, 0, 0]])
    assert session.terrain.voxel_size_m == 0.004
    assert session.skipped == {"/robot/description": 1, "/telemetry": 2, "/client/command": 2,
                               "/server/ack": 1, "/terrain/scores": 2, "/terrain/summary": 1,
                               "(not JSON)": 2}
    assert any("/telemetry" in p and "faults" in p for p in session.problems), session.problems


def test_a_file_with_nothing_of_a_session_gets_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    _write(path, [("/telemetry", _json([1])), ("/client/command", _json({"message": 3})),
                  ("/telemetry", _json({"faults": 3}))])
    with pytest.raises(ValueError, match=r"other\.mcap: no message .* could be read") as info:
        load_session(path)
    assert "/client/command" in str(info.value) or "/telemetry" in str(info.value)
    empty = tmp_path / "empty.mcap"
    _write(empty, [])
    with pytest.raises(ValueError, match="no readable messages"):
        load_session(empty)


def _damage_chunk(path: Path, which: int) -> None:
    """Overwrite 16 bytes in the middle of chunk ``which`` (file order)."""
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and len(summary.chunk_indexes) > which
    index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[which]
    data = bytearray(path.read_bytes())
    middle = index.chunk_start_offset + index.chunk_length // 2
    data[middle:middle + 16] = bytes(16)
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.NONE])
def test_a_damaged_chunk_is_skipped_and_the_chunks_after_it_are_read(
        tmp_path: Path, compression: CompressionType) -> None:
    path = tmp_path / "damaged.mcap"
    messages = [("/telemetry", _json(_telemetry(k))) for k in range(40)]
    _write(path, messages, chunk_every=10, compression=compression)  # four chunks of ten
    assert len(list(read_session(path))) == 40
    _damage_chunk(path, 1)
    report = ReadReport()
    seqs = [m["seq"] for _, _, m in read_session(path, report)]
    assert seqs == [*range(10), *range(20, 40)]  # chunk 2 lost, chunks 3 and 4 read
    assert report.damaged_chunks == 1 and report.lost_messages == 10
    assert not report.truncated and "damaged" in report.problems[0]
    session = load_session(path)
    assert len(session.telemetry) == 30 and session.damaged_chunks == 1
    assert any("damaged" in p for p in session.problems)


def test_a_cut_file_without_summary_still_plays_up_to_the_cut(tmp_path: Path) -> None:
    path = tmp_path / "cut.mcap"
    _write(path, [("/telemetry", _json(_telemetry(k))) for k in range(40)], chunk_every=10)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    report = ReadReport()
    seqs = [m["seq"] for _, _, m in read_session(path, report)]
    assert seqs == list(range(len(seqs))) and 10 <= len(seqs) < 40
    assert report.truncated


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def test_limbero_play_says_what_it_skipped_instead_of_a_traceback(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(  # this checkout's code, from anywhere
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    nothing = tmp_path / "other.mcap"
    _write(nothing, [("/telemetry", _json([1])), ("/telemetry", _json({"faults": 3}))])
    done = subprocess.run([sys.executable, "-m", "app.cli", "play", nothing.name], cwd=tmp_path,
                          env=env, text=True, capture_output=True, timeout=120, check=False)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "other.mcap" in done.stderr and "Traceback" not in done.stdout + done.stderr

    partly = tmp_path / "partly.mcap"
    _write(partly, [("/telemetry", _json([1, 2])), ("/telemetry", _json({"faults": 3})),
                    *[("/telemetry", _json(_telemetry(k))) for k in range(5)]], chunk_every=3)
    _damage_chunk(partly, 0)
    process = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "play", partly.name, "--port", str(_free_port())],
        cwd=tmp_path, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert process.stdout is not None
        line = process.stdout.readline()  # the server is up and serving the readable part
        assert line.startswith("play: ") and "telemetry frames" in line, line
    finally:
        process.terminate()
        _, err = process.communicate(timeout=60)
    assert "Traceback" not in err
    assert "damaged" in err  # the log says what was skipped
