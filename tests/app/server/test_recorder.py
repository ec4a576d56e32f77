"""The session recorder and reader: order kept, flushed while running, a cut file still plays."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from app import protocol as p
from app.recording import point_cloud_arrays, read_session
from app.server._recorder import TOPICS, SessionRecorder, point_cloud_message


def _record(path: Path, count: int) -> None:
    recorder = SessionRecorder(path, flush_interval_s=0.1)
    recorder.start()
    for i in range(count):
        recorder.log("/client/command", {"client": "c", "message": p.Stop(id=f"s{i}").model_dump()})
        recorder.log("/server/ack", {"client": "c", "message": p.Ack(id=f"s{i}", accepted=True)
                                     .model_dump()})
        if i % 200 == 0:
            time.sleep(0.12)  # let the writer close a chunk, as a running server does
    recorder.stop()


def test_round_trip_keeps_order_and_the_standard_reader_agrees(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    _record(path, 500)
    messages = list(read_session(path))
    assert [m[2]["message"]["id"] for m in messages[0::2]] == [f"s{i}" for i in range(500)]
    assert [m[0] for m in messages[:2]] == ["/client/command", "/server/ack"]
    times = [m[1] for m in messages]
    assert times == sorted(times)
    with path.open("rb") as stream:  # the mcap package's own seeking reader uses the summary
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert sum(1 for _ in reader.iter_messages()) == 1000  # every chunk's CRC checks
    assert summary is not None
    assert {c.topic for c in summary.channels.values()} == set(TOPICS)
    assert summary.statistics is not None and summary.statistics.message_count == 1000


def test_running_recorder_has_flushed_within_the_interval(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    recorder = SessionRecorder(path, flush_interval_s=0.2)
    recorder.start()
    try:
        recorder.log("/lease", {"holder": "c", "event": "granted"})
        time.sleep(0.6)
        snapshot = tmp_path / "snapshot.mcap"  # what a crash right now would leave
        snapshot.write_bytes(path.read_bytes())
        assert [m[2] for m in read_session(snapshot)] == [{"holder": "c", "event": "granted"}]
    finally:
        recorder.stop()


def test_truncated_file_still_plays_up_to_the_cut(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    _record(path, 1000)
    data = path.read_bytes()
    full = len(list(read_session(path)))
    counts = []
    for fraction in (0.3, 0.6, 0.95):
        cut = tmp_path / f"cut{fraction}.mcap"
        cut.write_bytes(data[: int(len(data) * fraction)])
        got = list(read_session(cut))
        ids = [m[2]["message"]["id"] for m in got[0::2]]
        assert ids == [f"s{i}" for i in range(len(ids))]
        counts.append(len(got))
    # a cut in the summary section loses nothing; a cut in the data loses the chunk in progress
    assert 0 < counts[0] <= counts[1] <= counts[2] <= full
    assert counts[0] < full


def test_point_cloud_message_round_trips(tmp_path: Path) -> None:
    points = np.random.default_rng(0).random((50, 3)).astype(np.float32)
    score = np.arange(50, dtype=np.float32)
    message = point_cloud_message(points, fields={"score": score})
    arrays = point_cloud_arrays(message)
    np.testing.assert_array_equal(arrays["x"], points[:, 0])
    np.testing.assert_array_equal(arrays["score"], score)
    with pytest.raises(ValueError, match="score"):
        point_cloud_message(points, fields={"score": score[:3]})


def test_bad_input_is_refused(tmp_path: Path) -> None:
    recorder = SessionRecorder(tmp_path / "x.mcap")
    with pytest.raises(ValueError, match="unknown topic"):
        recorder.log("/nope", {})
    with pytest.raises(ValueError, match="flush_interval_s"):
        SessionRecorder(tmp_path / "y.mcap", flush_interval_s=5.0)
    not_mcap = tmp_path / "not.mcap"
    not_mcap.write_bytes(b"hello world, not an mcap file")
    with pytest.raises(Exception, match="magic"):
        list(read_session(not_mcap))
