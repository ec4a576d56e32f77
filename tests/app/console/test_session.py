"""Playback's session loader on a file written by the server's real recorder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app import protocol
from app.console._session import load_session
from app.server._recorder import SessionRecorder, point_cloud_message

T0 = 1_700_000_000_000_000_000


def _telemetry(seq: int, t: float, torque: float, fault: bool = False) -> protocol.Telemetry:
    joints = tuple(
        protocol.JointTelemetry(name=name, position_rad=0.1 * seq, velocity_rad_s=0.0,
                                current_a=0.1, torque_nm=torque if name == "limb_1_pitch1" else 0.0,
                                power_w=0.5)
        for name in protocol.JOINT_NAMES
    )
    faults = (protocol.FaultReport(source="limb_1_pitch1", code="overload",
                                   message="overload: torque off"),) if fault else ()
    return protocol.Telemetry(seq=seq, time_s=t, joints=joints, faults=faults,
                              power_total_w=10.0 + seq)


@pytest.fixture
def session_file(tmp_path: Path) -> Path:
    path = tmp_path / "session.mcap"
    rec = SessionRecorder(path, flush_interval_s=0.1)
    rec.start()
    rec.log("/robot/description", {"urdf": "<robot name='r'/>", "description": {}},
            log_time_ns=T0)
    pts = np.array([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]], np.float32)
    rec.log("/terrain/points", point_cloud_message(pts), log_time_ns=T0)
    rec.log("/terrain/scores", point_cloud_message(
        pts[:2], fields={"score": np.array([95.0, 20.0]), "graspable": np.array([1.0, 0.0])}),
        log_time_ns=T0)
    for k in range(11):
        rec.log("/telemetry", _telemetry(k, 0.1 * k, float(k), fault=k >= 8),
                log_time_ns=T0 + k * 100_000_000)
    step = protocol.SetFoothold(id="c7", limb="limb_1", point_world_m=(0.1, 0.2, 0.3),
                                normal_world=(0.0, 0.0, 1.0))
    rec.log("/client/command", {"client": "a", "message": step.model_dump(mode="json")},
            log_time_ns=T0 + 250_000_000)
    rec.log("/server/ack", {"client": "a", "message": protocol.Ack(
        id="c7", command="set_foothold", accepted=True).model_dump(mode="json")},
        log_time_ns=T0 + 260_000_000)
    rel = protocol.Release(id="c8", limb="limb_2")
    rec.log("/client/command", {"client": "a", "message": rel.model_dump(mode="json")},
            log_time_ns=T0 + 500_000_000)
    rec.log("/server/ack", {"client": "a", "message": protocol.Ack(
        id="c8", command="release", accepted=False, code="too_few_grips",
        message="only two grips would remain").model_dump(mode="json")},
        log_time_ns=T0 + 510_000_000)
    rec.stop()
    return path


def test_load_session_indexes_telemetry_events_steps_and_terrain(session_file: Path) -> None:
    s = load_session(session_file)
    assert s.duration_s == pytest.approx(1.0)
    assert len(s.telemetry) == 11 and s.urdf == "<robot name='r'/>"
    at = s.telemetry_at(0.35)
    assert at is not None and at.seq == 3
    assert s.telemetry_at(-0.1) is None
    np.testing.assert_allclose(s.torques_nm["limb_1"][1], np.arange(11.0))
    np.testing.assert_allclose(s.power_w, 10.0 + np.arange(11))
    kinds = [e.kind for e in s.events]
    assert kinds == ["command", "ack", "command", "refusal", "fault"]
    assert "only two grips" in s.events[3].text and "limb_1_pitch1" in s.events[4].text
    assert s.steps_before(0.2) == [] and s.steps_before(0.3)[0][1] == "limb_1"
    assert [e.kind for e in s.events_before(0.3, 5)] == ["command", "ack"]
    assert s.terrain is not None
    assert len(s.terrain.scan_points) == 3 and s.terrain.graspable.tolist() == [True, False]
    assert s.terrain.score_at((0, 0, 0))[0] == pytest.approx(95.0)


def test_load_session_refuses_what_is_not_a_session(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="x.mcap"):
        load_session(bad)
    with pytest.raises(FileNotFoundError):
        load_session(tmp_path / "missing.mcap")
