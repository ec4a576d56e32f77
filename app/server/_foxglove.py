"""The robot in Foxglove's own terms: frame transforms, joint states and the URDF, as JSON.

Foxglove draws a recording from well-known schemas, matched by schema name: the 3D panel places
every frame from ``foxglove.FrameTransforms``, draws a URDF from a ``std_msgs/String`` topic on
the frames named after its links, and plots ``foxglove.JointStates``. The schemas here follow
Foxglove's published JSON schemas (``schemas/jsonschema`` of the foxglove-sdk, descriptions left
out: field names, types, bounds and required fields as published); the recorder stores them in
the file, so any reader can check a message against them.

The link frames are the joints of the robot's kinematic chain (the geometry and conventions of
:mod:`robot.kinematics`; tests check that the chain of frames ends at ``limb_forward``'s foot and
palm normal), named as :func:`robot.urdf.build_urdf` names its links, each given relative to its
URDF parent link (as a robot state publisher does): world -> ``base`` from the telemetry's
``T_world_base``, then per limb ``base`` -> ``limb_i_shoulder`` -> ``_thigh`` -> ``_shank`` ->
``_gripper`` -> ``_foot``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from robot import RobotDescription

__all__ = [
    "FRAME_TRANSFORMS_SCHEMA",
    "JOINT_STATES_SCHEMA",
    "POINT_CLOUD_SCHEMA",
    "STRING_SCHEMA",
    "WORLD_FRAME",
    "RobotFrames",
    "robot_description_message",
    "stamp",
]

# Digits kept: 1 um, 1e-9 per quaternion component (~2e-9 rad), 1e-7 rad (and rad/s, N·m):
# far below one encoder tick (2 pi / 4096 = 1.5 mrad at the horn); the full doubles of noisy
# readings compress poorly (60 s of noisy 50 Hz telemetry: 3.2 MB with them, 2.7 MB rounded,
# 1.0 MB without these channels).
_METRE_DIGITS = 6
_QUATERNION_DIGITS = 9
_ANGLE_DIGITS = 7

WORLD_FRAME = "world"
"""The frame of the terrain clouds and the parent of ``base`` (W, z up)."""

_TIME: dict[str, Any] = {
    "type": "object", "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0},
                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
}


def _xyz(title: str, keys: str) -> dict[str, Any]:
    return {"title": title, "type": "object",
            "properties": {k: {"type": "number"} for k in keys}, "required": list(keys)}


FRAME_TRANSFORMS_SCHEMA: dict[str, Any] = {
    "title": "foxglove.FrameTransforms",
    "type": "object",
    "properties": {"transforms": {"type": "array", "items": {
        "title": "foxglove.FrameTransform",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _xyz("foxglove.Vector3", "xyz"),
            "rotation": _xyz("foxglove.Quaternion", "xyzw"),
        },
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation",
                     "rotation"],
    }}},
    "required": ["transforms"],
}
"""``foxglove.FrameTransforms`` (JSON schema encoding)."""

JOINT_STATES_SCHEMA: dict[str, Any] = {
    "title": "foxglove.JointStates",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "joints": {"type": "array", "items": {
            "title": "foxglove.JointState",
            "type": "object",
            "properties": {"name": {"type": "string"}, "position": {"type": "number"},
                           "velocity": {"type": "number"}, "acceleration": {"type": "number"},
                           "effort": {"type": "number"}},
            "required": ["name"],
        }},
    },
    "required": ["timestamp", "joints"],
}
"""``foxglove.JointStates`` (JSON schema encoding): position [rad], velocity [rad/s], effort
[N·m] per joint; the grippers' "joints" are their worm-wheel angles."""

POINT_CLOUD_SCHEMA: dict[str, Any] = {
    "title": "foxglove.PointCloud",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "pose": {"title": "foxglove.Pose", "type": "object", "properties": {
            "position": {"title": "foxglove.Vector3", "type": "object",
                         "properties": {k: {"type": "number"} for k in "xyz"}},
            "orientation": {"title": "foxglove.Quaternion", "type": "object",
                            "properties": {k: {"type": "number"} for k in "xyzw"}},
        }},
        "point_stride": {"type": "integer", "minimum": 0},
        "fields": {"type": "array", "items": {
            "title": "foxglove.PackedElementField",
            "type": "object",
            "properties": {
                "name": {"type": "string"},
                "offset": {"type": "integer", "minimum": 0},
                "type": {"title": "foxglove.NumericType",
                         "oneOf": [{"title": name, "const": value} for value, name in enumerate(
                             ("UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32",
                              "FLOAT32", "FLOAT64"))]},
            },
        }},
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}
"""``foxglove.PointCloud`` (JSON schema encoding)."""

STRING_SCHEMA: dict[str, Any] = {
    "title": "std_msgs/String",
    "type": "object",
    "properties": {"data": {"type": "string"}},
    "required": ["data"],
}
"""``std_msgs/String``: the message a Foxglove URDF layer reads its robot from (Topic source)."""


def stamp(time_ns: int) -> dict[str, int]:
    """A Foxglove ``time`` of ``time_ns`` [ns since the epoch]."""
    return {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}


def robot_description_message(urdf: str) -> dict[str, str]:
    """The ``/robot_description`` message: the URDF text as a ``std_msgs/String``."""
    return {"data": urdf}


def _quaternion(m: Sequence[Sequence[float]]) -> dict[str, float]:
    """Unit quaternion ``{x, y, z, w}`` (w >= 0) of a 3x3 rotation matrix (Shepperd's method:
    the largest of the four squares first, so no division by a small number)."""
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, \
            (m[1][0] - m[0][1]) / s
    elif m[0][0] >= m[1][1] and m[0][0] >= m[2][2]:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + m[0][0] - m[1][1] - m[2][2]))
        w, x, y, z = (m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, \
            (m[0][2] + m[2][0]) / s
    elif m[1][1] >= m[2][2]:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + m[1][1] - m[0][0] - m[2][2]))
        w, x, y, z = (m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, \
            (m[1][2] + m[2][1]) / s
    else:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + m[2][2] - m[0][0] - m[1][1]))
        w, x, y, z = (m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, \
            (m[1][2] + m[2][1]) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        norm = -norm
    return _rounded({"x": x / norm, "y": y / norm, "z": z / norm, "w": w / norm})


def _rounded(q: dict[str, float]) -> dict[str, float]:
    return {k: round(v, _QUATERNION_DIGITS) for k, v in q.items()}


def _about_z(angle: float) -> dict[str, float]:
    return _rounded({"x": 0.0, "y": 0.0, "z": math.sin(angle / 2), "w": math.cos(angle / 2)})


def _about_minus_y(angle: float) -> dict[str, float]:
    """A turn by ``angle`` about -y: the pitch axes (a positive angle lifts x toward +z)."""
    return _rounded({"x": 0.0, "y": -math.sin(angle / 2), "z": 0.0, "w": math.cos(angle / 2)})


def _transform(parent: str, child: str, xyz: Sequence[float], rotation: dict[str, float],
               time: dict[str, int]) -> dict[str, Any]:
    return {"timestamp": time, "parent_frame_id": parent, "child_frame_id": child,
            "translation": {k: round(float(v), _METRE_DIGITS) for k, v in zip("xyz", xyz,
                                                                             strict=True)},
            "rotation": rotation}


class RobotFrames:
    """Turns recorded telemetry (the JSON of :class:`app.protocol.Telemetry`) into Foxglove's
    ``FrameTransforms`` and ``JointStates`` for one robot description."""

    _PARTS = ("yaw", "pitch1", "pitch2", "wrist")
    _PALM = _about_minus_y(math.pi / 2)

    def __init__(self, description: RobotDescription) -> None:
        self.description = description
        self._limbs = tuple(description.limbs)

    def transforms(self, telemetry: Mapping[str, Any], time_ns: int) -> dict[str, Any]:
        """A ``foxglove.FrameTransforms`` of the snapshot: world -> base (when the telemetry
        has a base pose) and every link relative to its URDF parent, stamped ``time_ns``.

        Each link transform is one joint of the limb's kinematic chain (``robot.kinematics``:
        the yaw about B's z at the mount, the pitches about the yawed -y, the palm a quarter
        turn past the wrist so its z is the palm normal), written out per joint in plain floats
        so the recorder keeps up with 50 Hz on a small computer.
        """
        time = stamp(time_ns)
        transforms: list[dict[str, Any]] = []
        pose = telemetry.get("T_world_base")
        if pose is not None:
            transforms.append(_transform(WORLD_FRAME, "base",
                                         (pose[0][3], pose[1][3], pose[2][3]),
                                         _quaternion(pose), time))
        positions = {j["name"]: j["position_rad"] for j in telemetry["joints"]}
        for limb in self._limbs:
            n, geo = limb.name, limb.geometry
            yaw, pitch1, pitch2, wrist = (float(positions.get(f"{n}_{part}", math.nan))
                                          for part in self._PARTS)
            if not all(math.isfinite(v) for v in (yaw, pitch1, pitch2, wrist)):
                continue  # a limb without readings is left where it was last drawn
            transforms += [
                _transform("base", f"{n}_shoulder", limb.mount_xyz_in_base_m,
                           _about_z(limb.mount_yaw_rad + yaw), time),
                _transform(f"{n}_shoulder", f"{n}_thigh", (geo.yaw_to_pitch1_m, 0.0, 0.0),
                           _about_minus_y(pitch1), time),
                _transform(f"{n}_thigh", f"{n}_shank", (geo.thigh_m, 0.0, 0.0),
                           _about_minus_y(pitch2), time),
                _transform(f"{n}_shank", f"{n}_gripper", (geo.shank_m, 0.0, 0.0),
                           _about_minus_y(wrist), time),
                _transform(f"{n}_gripper", f"{n}_foot", (geo.wrist_to_palm_m, 0.0, 0.0),
                           self._PALM, time),
            ]
        return {"transforms": transforms}

    @staticmethod
    def joint_states(telemetry: Mapping[str, Any], time_ns: int) -> dict[str, Any]:
        """A ``foxglove.JointStates`` of the snapshot: every servo's position [rad], velocity
        [rad/s] and torque [N·m] (joint side of the reducer)."""
        digits = _ANGLE_DIGITS
        joints = [{"name": str(j["name"]), "position": round(float(j["position_rad"]), digits),
                   "velocity": round(float(j["velocity_rad_s"]), digits),
                   "effort": round(float(j["torque_nm"]), digits)}
                  for j in telemetry["joints"]]
        return {"timestamp": stamp(time_ns), "joints": joints}
