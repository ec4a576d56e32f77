"""The session file as Foxglove reads it: the robot's frames, joints and URDF beside our channels.

Every message is checked against the JSON schema stored in the file for its channel (what a
reader such as Foxglove gets), the frames against the URDF's own joints (what Foxglove's URDF
layer hangs the links on), and the feet at the end of the frame tree against the robot's
telemetry.
"""

from __future__ import annotations

import json
import math
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from app import protocol as p
from app.server._foxglove import RobotFrames
from app.server._recorder import DERIVED_TOPICS, TOPICS, SessionRecorder
from robot import load_robot_description
from robot.kinematics import limb_forward
from robot.urdf import build_urdf

RunningServer = Any  # conftest.RunningServer
T0 = 1_700_000_000_000_000_000
PARTS = ("yaw", "pitch1", "pitch2", "wrist")


def _matrix(q: dict[str, float]) -> np.ndarray:
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _pose(transform: dict[str, Any]) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = _matrix(transform["rotation"])
    t = transform["translation"]
    out[:3, 3] = (t["x"], t["y"], t["z"])
    return out


def _rpy(r: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx  # URDF: fixed-axis roll, pitch, yaw


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def _urdf_joint_transforms(urdf: str, positions: dict[str, float]) -> dict[tuple[str, str],
                                                                             np.ndarray]:
    """``T_parent_child`` of every URDF joint at ``positions``, straight from the XML."""
    out = {}
    for joint in ET.fromstring(urdf).iter("joint"):
        origin = joint.find("origin")
        xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()] if origin is not None \
            else [0.0] * 3
        rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()] if origin is not None \
            else [0.0] * 3
        pose = np.eye(4)
        pose[:3, :3] = _rpy(*rpy)
        pose[:3, 3] = xyz
        if joint.get("type") != "fixed":
            axis_el = joint.find("axis")
            assert axis_el is not None
            axis = np.array([float(v) for v in axis_el.get("xyz", "1 0 0").split()])
            motion = np.eye(4)
            motion[:3, :3] = _axis_angle(axis, positions[joint.get("name", "")])
            pose = pose @ motion
        parent, child = joint.find("parent"), joint.find("child")
        assert parent is not None and child is not None
        out[(parent.get("link", ""), child.get("link", ""))] = pose
    return out


def _telemetry(positions: dict[str, float], pose: np.ndarray | None, seq: int = 0) -> p.Telemetry:
    joints = tuple(p.JointTelemetry(name=name, position_rad=positions.get(name, 0.0),
                                    velocity_rad_s=0.1, current_a=0.0, torque_nm=0.2)
                   for name in p.JOINT_NAMES)
    base: Any = None if pose is None else tuple(tuple(float(v) for v in row) for row in pose)
    return p.Telemetry(seq=seq, time_s=0.02 * seq, joints=joints, T_world_base=base)


def _random_positions(rng: np.random.Generator) -> dict[str, float]:
    return {f"{limb}_{part}": float(rng.uniform(-1.2, 1.2)) for limb in p.LIMB_NAMES
            for part in PARTS}


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = _axis_angle(rng.normal(size=3), float(rng.uniform(-math.pi, math.pi)))
    pose[:3, 3] = rng.uniform(-1, 1, size=3)
    return pose


def test_frames_are_the_urdfs_joints_and_end_at_the_kinematic_feet() -> None:
    description = load_robot_description()
    urdf = build_urdf(description)
    frames = RobotFrames(description)
    links = {link.get("name") for link in ET.fromstring(urdf).iter("link")}
    rng = np.random.default_rng(7)
    for k in range(20):
        positions, pose = _random_positions(rng), _random_pose(rng)
        message = frames.transforms(_telemetry(positions, pose).model_dump(mode="json"), T0 + k)
        by_pair = {(t["parent_frame_id"], t["child_frame_id"]): t for t in message["transforms"]}
        assert len(by_pair) == len(message["transforms"])  # one transform per frame
        assert {child for _, child in by_pair} == links  # every link, base from the world
        np.testing.assert_allclose(_pose(by_pair[("world", "base")]), pose, rtol=0, atol=1e-6)
        expected = _urdf_joint_transforms(urdf, positions)
        assert set(by_pair) - {("world", "base")} == set(expected)
        for pair, transform in expected.items():
            # exact but for the rounding to 1 um and 1e-9 per quaternion component
            np.testing.assert_allclose(_pose(by_pair[pair]), transform, rtol=0, atol=1e-6,
                                       err_msg=str(pair))
            q = by_pair[pair]["rotation"]
            assert abs(math.hypot(q["x"], q["y"], q["z"], q["w"]) - 1.0) < 1e-8
        for limb in description.limbs:  # world -> ... -> foot is the FK foot in W
            chain, parent = pose.copy(), "base"
            for link in ("shoulder", "thigh", "shank", "gripper", "foot"):
                chain = chain @ _pose(by_pair[(parent, f"{limb.name}_{link}")])
                parent = f"{limb.name}_{link}"
            fk = limb_forward(limb, [positions[f"{limb.name}_{part}"] for part in PARTS])
            np.testing.assert_allclose(chain[:3, 3], pose[:3, :3] @ fk.foot_in_base + pose[:3, 3],
                                       atol=1e-5)
            np.testing.assert_allclose(chain[:3, 2], pose[:3, :3] @ fk.palm_normal_in_base,
                                       atol=1e-7)  # the palm frame's z is the palm normal
        assert all(t["timestamp"] == {"sec": T0 // 10**9, "nsec": k}
                   for t in message["transforms"])


def _read_checked(path: Path) -> Iterator[tuple[str, str, int, dict[str, Any]]]:
    """Every message as ``(topic, schema name, log time, message)``, each validated against the
    JSON schema the file stores for its channel."""
    with path.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        validators: dict[int, jsonschema.protocols.Validator] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "jsonschema", channel.topic
            assert channel.message_encoding == "json"
            if channel.id not in validators:
                document = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(document,
                                                          default=jsonschema.Draft202012Validator)
                cls.check_schema(document)
                validators[channel.id] = cls(document)
            data = json.loads(message.data)
            errors = list(validators[channel.id].iter_errors(data))
            assert not errors, f"{channel.topic}: {errors[0].message} at {list(errors[0].path)}"
            yield channel.topic, schema.name, message.log_time, data


def test_recorder_writes_frames_joints_and_urdf_that_match_their_schemas(tmp_path: Path) -> None:
    description = load_robot_description()
    path = tmp_path / "s.mcap"
    recorder = SessionRecorder(path, flush_interval_s=0.1)
    recorder.start()
    recorder.log_robot(description, log_time_ns=T0)
    rng = np.random.default_rng(1)
    sent = []
    for k in range(30):
        positions, pose = _random_positions(rng), _random_pose(rng)
        sent.append((positions, pose))
        recorder.log("/telemetry", _telemetry(positions, pose, seq=k),
                     log_time_ns=T0 + k * 20_000_000)
    recorder.log("/telemetry", _telemetry({}, None, seq=99), log_time_ns=T0 + 10**9)  # no pose
    with pytest.raises(ValueError, match="unknown topic"):
        recorder.log("/tf", {"transforms": []})  # derived channels are the recorder's own
    recorder.stop()
    assert recorder.derive_failures == 0

    messages = list(_read_checked(path))
    names = {topic: name for topic, name, _, _ in messages}
    assert names["/tf"] == "foxglove.FrameTransforms"
    assert names["/joint_states"] == "foxglove.JointStates"
    assert names["/robot_description"] == "std_msgs/String"
    urdf = next(m for t, _, _, m in messages if t == "/robot_description")["data"]
    assert urdf == build_urdf(description)
    assert next(m for t, _, _, m in messages if t == "/robot/description")["urdf"] == urdf
    tf = [(ns, m) for t, _, ns, m in messages if t == "/tf"]
    joints = [(ns, m) for t, _, ns, m in messages if t == "/joint_states"]
    assert len(tf) == len(joints) == 31  # one of each per telemetry message, at its time
    for (ns, message), (positions, pose) in zip(tf, sent, strict=False):
        base = next(t for t in message["transforms"] if t["child_frame_id"] == "base")
        np.testing.assert_allclose(_pose(base), pose, rtol=0, atol=1e-6)
        assert base["timestamp"] == {"sec": ns // 10**9, "nsec": ns % 10**9}
    assert not any(t["child_frame_id"] == "base" for t in tf[-1][1]["transforms"])
    for (_, message), (positions, _) in zip(joints, sent, strict=False):
        got = {j["name"]: j["position"] for j in message["joints"]}
        assert set(got) == set(p.JOINT_NAMES)
        assert all(abs(got[name] - positions[name]) <= 5e-8 for name in positions)
    assert {topic for topic, *_ in messages} == DERIVED_TOPICS | {
        "/telemetry", "/robot/description", "/robot_description"}
    assert DERIVED_TOPICS <= set(TOPICS)


def test_unreadable_telemetry_gets_no_frames_and_is_counted(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    recorder = SessionRecorder(path, flush_interval_s=0.1)
    recorder.start()
    recorder.log_robot(load_robot_description(), log_time_ns=T0)
    recorder.log("/telemetry", '{"seq": 1, "joints": "none"}', log_time_ns=T0 + 1)
    recorder.log("/telemetry", _telemetry({}, np.eye(4)), log_time_ns=T0 + 2)
    recorder.stop()
    assert recorder.derive_failures == 1
    with path.open("rb") as stream:
        topics = [c.topic for _, c, _ in make_reader(stream).iter_messages()]
    assert topics.count("/telemetry") == 2 and topics.count("/tf") == 1


@pytest.mark.slow
def test_a_served_session_has_the_robot_on_the_terrain_in_foxglove_terms(
        server_factory: Callable[..., RunningServer]) -> None:
    server = server_factory(flat_wall=False)  # the scored synthetic field
    try:
        deadline = time.monotonic() + 60.0
        while server.hub.telemetry_sent < 20 and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        server.stop()

    messages = list(_read_checked(server.session_file()))  # every message, every channel
    topics = {topic for topic, *_ in messages}
    assert {"/tf", "/joint_states", "/robot_description", "/terrain/scores"} <= topics
    scores = next(m for t, _, _, m in messages if t == "/terrain/scores")
    assert scores["frame_id"] == "world"  # the terrain hangs on the frame tree's root
    telemetry = {ns: m for t, _, ns, m in messages if t == "/telemetry"}
    checked = 0
    for topic, _, ns, message in messages:
        if topic != "/tf":
            continue
        snapshot = telemetry[ns]  # each frame set has its snapshot, at the same time
        by_child = {t["child_frame_id"]: t for t in message["transforms"]}
        world_base = _pose(by_child["base"])
        np.testing.assert_allclose(world_base, np.asarray(snapshot["T_world_base"]), atol=1e-6)
        for limb in snapshot["limbs"]:
            pose = world_base
            for link in ("shoulder", "thigh", "shank", "gripper", "foot"):
                pose = pose @ _pose(by_child[f"{limb['limb']}_{link}"])
            # the frame tree's foot is where the robot's own estimate puts it, on the wall
            np.testing.assert_allclose(pose[:3, 3], limb["foot_world_m"], atol=1e-5)
        checked += 1
    assert checked == len(telemetry) >= 20
