"""Every session to an MCAP file: commands, acknowledgements, telemetry, faults, terrain, robot.

Messages are JSON with a JSON-schema per channel (what the ``mcap`` tools and Foxglove read);
the terrain goes out as ``foxglove.PointCloud`` and the robot as Foxglove draws it: the URDF on
``/robot_description`` (``std_msgs/String``), and from every ``/telemetry`` snapshot the link
frames on ``/tf`` (``foxglove.FrameTransforms``, from forward kinematics) and the joints on
``/joint_states`` (``foxglove.JointStates``), computed in the writer thread. Writing happens in the
recorder's own thread: :meth:`SessionRecorder.log` only enqueues, so the event loop and the
control loop never wait on the disk. The chunk in progress is closed, flushed and fsynced at least
every ``flush_interval_s``, so a crash loses at most that much and a cut file still plays.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import queue
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray
from pydantic import BaseModel, TypeAdapter

from app import protocol
from app.server._foxglove import (
    FRAME_TRANSFORMS_SCHEMA,
    JOINT_STATES_SCHEMA,
    POINT_CLOUD_SCHEMA,
    STRING_SCHEMA,
    RobotFrames,
    robot_description_message,
)
from robot import RobotDescription
from robot.urdf import build_urdf

__all__ = ["DERIVED_TOPICS", "TOPICS", "SessionRecorder", "point_cloud_message"]

logger = logging.getLogger(__name__)


def _envelope(name: str, inner: dict[str, Any]) -> dict[str, Any]:
    return {
        "title": name,
        "type": "object",
        "properties": {"client": {"type": "string"}, "message": inner},
        "required": ["client", "message"],
    }


_OBJECT: dict[str, Any] = {"type": "object"}

TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "/session": ("limbero.Session", _OBJECT),
    # world (#11): the simulated world's truth (app/server/_truth.py), simulation only
    "/sim/truth": ("limbero.SimTruth", protocol.SimTruth.model_json_schema()),
    "/robot/description": ("limbero.RobotDescription", {
        "type": "object",
        "properties": {"urdf": {"type": "string"}, "description": {"type": "object"}},
    }),
    "/client/command": ("limbero.ClientCommand",
                        _envelope("limbero.ClientCommand",
                                  TypeAdapter(protocol.ClientMessage).json_schema())),
    "/client/invalid": ("limbero.InvalidMessage", {
        "type": "object",
        "properties": {"client": {"type": "string"}, "raw": {"type": "string"},
                       "code": {"type": "string"}, "reason": {"type": "string"}},
    }),
    "/server/ack": ("limbero.Ack", _envelope("limbero.Ack", protocol.Ack.model_json_schema())),
    "/server/preview": ("limbero.FootholdPreview",
                        _envelope("limbero.FootholdPreview",
                                  protocol.FootholdPreview.model_json_schema())),
    "/lease": ("limbero.Lease", {
        "type": "object",
        "properties": {"holder": {"type": ["string", "null"]}, "event": {"type": "string"}},
    }),
    "/telemetry": ("limbero.Telemetry", protocol.Telemetry.model_json_schema()),
    "/faults": ("limbero.Faults", {
        "type": "object",
        "properties": {"faults": {"type": "array",
                                  "items": protocol.FaultReport.model_json_schema()}},
    }),
    "/terrain/points": ("foxglove.PointCloud", POINT_CLOUD_SCHEMA),
    "/terrain/scores": ("foxglove.PointCloud", POINT_CLOUD_SCHEMA),
    "/terrain/summary": ("limbero.TerrainSummary", _OBJECT),
    # the robot as Foxglove draws it (app/server/_foxglove.py), derived from /telemetry
    "/tf": ("foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA),
    "/joint_states": ("foxglove.JointStates", JOINT_STATES_SCHEMA),
    "/robot_description": ("std_msgs/String", STRING_SCHEMA),
}
"""Every channel of a session file: topic -> (schema name, JSON schema)."""

DERIVED_TOPICS: frozenset[str] = frozenset({"/tf", "/joint_states"})
"""Written by the recorder itself from each ``/telemetry`` message once :meth:`SessionRecorder.
log_robot` has named the robot; not for :meth:`SessionRecorder.log`."""

_FLOAT32 = 7  # foxglove.NumericType.FLOAT32


def point_cloud_message(points: NDArray[np.floating[Any]], *, frame_id: str = "world",
                        fields: Mapping[str, NDArray[Any]] | None = None,
                        stamp_ns: int | None = None) -> dict[str, Any]:
    """A ``foxglove.PointCloud`` message (JSON form) of ``points`` (N,3) [m] plus extra float32
    ``fields`` of shape (N,) each (e.g. ``{"score": ...}``)."""
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    columns = [points[:, 0], points[:, 1], points[:, 2]]
    names = ["x", "y", "z"]
    for name, raw_values in (fields or {}).items():
        values = np.asarray(raw_values, dtype=np.float32).reshape(-1)
        if values.shape[0] != points.shape[0]:
            raise ValueError(f"field {name!r} has {values.shape[0]} values for "
                             f"{points.shape[0]} points")
        columns.append(values)
        names.append(name)
    packed = np.ascontiguousarray(np.stack(columns, axis=1), dtype="<f4")
    stamp = time.time_ns() if stamp_ns is None else stamp_ns
    return {
        "timestamp": {"sec": stamp // 1_000_000_000, "nsec": stamp % 1_000_000_000},
        "frame_id": frame_id,
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "point_stride": 4 * len(names),
        "fields": [{"name": n, "offset": 4 * i, "type": _FLOAT32} for i, n in enumerate(names)],
        "data": base64.b64encode(packed.tobytes()).decode("ascii"),
    }


@dataclass(frozen=True)
class _Entry:
    topic: str
    log_time_ns: int
    data: bytes


_STOP = object()


class SessionRecorder:
    """Writes one session file from its own thread.

    Parameters
    ----------
    path : the ``.mcap`` file to create (its folder is created).
    flush_interval_s : longest time [s] a logged message waits before it is on disk.
    max_queue : messages buffered before new ones are dropped (counted in :attr:`dropped`).
    """

    def __init__(self, path: Path, *, flush_interval_s: float = 0.5, max_queue: int = 50_000):
        if not 0 < flush_interval_s <= 1.0:
            raise ValueError(f"flush_interval_s must be in (0, 1], got {flush_interval_s}")
        self.path = Path(path)
        self._flush_interval_s = flush_interval_s
        self._queue: queue.Queue[_Entry | object] = queue.Queue(maxsize=max_queue)
        self._thread: threading.Thread | None = None
        self._frames: RobotFrames | None = None
        self.dropped = 0
        self.written = 0
        self.flushed_bytes = 0
        """Bytes of the file that are flushed and fsynced, ending on a record boundary: what a
        download of the live file serves (a consistent, playable cut)."""
        self.derive_failures = 0
        """Telemetry messages no frames could be computed from (logged once)."""

    def start(self) -> None:
        """Create the file, write the header and the channels, start the writer thread."""
        if self._thread is not None:
            raise RuntimeError("recorder already started")
        self.path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        # 0600 from the first byte (sec, #9): a session holds the operator's commands
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        stream = os.fdopen(fd, "wb")  # closed by the writer thread
        writer = Writer(stream, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
        writer.start(profile="", library="limbero-console")
        channels: dict[str, int] = {}
        for topic, (schema_name, schema) in TOPICS.items():
            schema_id = writer.register_schema(schema_name, "jsonschema",
                                               json.dumps(schema).encode())
            channels[topic] = writer.register_channel(topic, "json", schema_id)
        writer.flush()
        stream.flush()
        self.flushed_bytes = stream.tell()
        self._thread = threading.Thread(target=self._run, args=(writer, stream, channels),
                                        name="mcap-recorder", daemon=True)
        self._thread.start()
        logger.info("recording session to %s", self.path)

    def log_robot(self, description: RobotDescription, *,
                  log_time_ns: int | None = None) -> None:
        """Record the robot: its description and URDF (``/robot/description``), the URDF for
        Foxglove (``/robot_description``), and from now on the frames and joint states of every
        ``/telemetry`` message (``/tf``, ``/joint_states``)."""
        urdf = build_urdf(description)
        self._frames = RobotFrames(description)
        self.log("/robot/description", {"urdf": urdf,
                                        "description": description.model_dump(mode="json")},
                 log_time_ns=log_time_ns)
        self.log("/robot_description", robot_description_message(urdf), log_time_ns=log_time_ns)

    def log(self, topic: str, message: BaseModel | Mapping[str, Any] | str, *,
            log_time_ns: int | None = None) -> None:
        """Queue one message for ``topic`` (thread-safe, never blocks); a ``str`` is taken as
        the message's JSON text already encoded (telemetry is encoded once for all uses)."""
        if topic not in TOPICS or topic in DERIVED_TOPICS:
            raise ValueError(f"unknown topic {topic!r}; topics: "
                             f"{', '.join(t for t in TOPICS if t not in DERIVED_TOPICS)}")
        if isinstance(message, str):
            data = message.encode()
        elif isinstance(message, BaseModel):
            data = message.model_dump_json().encode()
        else:
            data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
        entry = _Entry(topic, time.time_ns() if log_time_ns is None else log_time_ns, data)
        try:
            self._queue.put_nowait(entry)
        except queue.Full:
            self.dropped += 1
            if self.dropped == 1 or self.dropped % 1000 == 0:
                logger.error("recorder queue full: %d messages dropped", self.dropped)

    @property
    def running(self) -> bool:
        """Whether the file is still being written (then only ``flushed_bytes`` are final)."""
        return self._thread is not None

    def stop(self) -> None:
        """Write what is queued, finish the file (summary and footer) and join the thread."""
        if self._thread is None:
            return
        self._queue.put(_STOP)
        self._thread.join(timeout=10.0)
        self._thread = None

    def _derive(self, frames: RobotFrames, entry: _Entry) -> list[tuple[str, bytes]]:
        """The ``/tf`` and ``/joint_states`` messages of one telemetry entry (none, counted in
        :attr:`derive_failures`, when the telemetry cannot be read)."""
        try:
            telemetry = json.loads(entry.data)
            out = [("/tf", frames.transforms(telemetry, entry.log_time_ns)),
                   ("/joint_states", frames.joint_states(telemetry, entry.log_time_ns))]
            return [(topic, json.dumps(message, separators=(",", ":"), allow_nan=False).encode())
                    for topic, message in out]
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            self.derive_failures += 1
            if self.derive_failures == 1:
                logger.error("no robot frames from a telemetry message: %s: %s",
                             type(exc).__name__, exc)
            return []

    def _run(self, writer: Writer, stream: Any, channels: dict[str, int]) -> None:
        last_flush = time.monotonic()
        pending = False
        sequence: dict[str, int] = {}
        try:
            while True:
                timeout = max(0.0, self._flush_interval_s - (time.monotonic() - last_flush))
                try:
                    item = self._queue.get(timeout=timeout if pending else None)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if isinstance(item, _Entry):
                    seq = sequence.get(item.topic, 0)
                    sequence[item.topic] = seq + 1
                    writer.add_message(channels[item.topic], item.log_time_ns, item.data,
                                       item.log_time_ns, sequence=seq)
                    self.written += 1
                    if item.topic == "/telemetry" and self._frames is not None:
                        for topic, data in self._derive(self._frames, item):
                            seq = sequence.get(topic, 0)
                            sequence[topic] = seq + 1
                            writer.add_message(channels[topic], item.log_time_ns, data,
                                               item.log_time_ns, sequence=seq)
                            self.written += 1
                    if not pending:
                        pending = True
                        last_flush = time.monotonic()
                if pending and time.monotonic() - last_flush >= self._flush_interval_s:
                    writer.flush()
                    stream.flush()
                    os.fsync(stream.fileno())
                    self.flushed_bytes = stream.tell()
                    pending = False
                    last_flush = time.monotonic()
        except Exception:
            logger.exception("recorder failed; the file holds what was flushed")
        finally:
            try:
                writer.finish()
            finally:
                stream.close()
            logger.info("session file %s closed (%d messages, %d dropped)", self.path,
                        self.written, self.dropped)
