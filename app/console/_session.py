"""A recorded session (``session.mcap``) loaded for playback: arrays for plots, raw messages
for the cursor, and the event list (commands, acknowledgements, faults)."""

from __future__ import annotations

import bisect
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pydantic

from app import protocol
from app.recording import ReadReport, point_cloud_arrays, read_session

from ._plots_panel import JOINT_PARTS
from ._terrain_map import TerrainMap

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SessionEvent:
    """One line of the event log: time [s from session start], kind, words."""

    time_s: float
    kind: str  # "command", "ack", "refusal", "fault", "lease"
    text: str
    message_id: str | None = None


@dataclass
class RecordedSession:
    """Everything playback needs, indexed by time [s from the first message]."""

    path: Path
    start_ns: int
    duration_s: float
    telemetry_times_s: npt.NDArray[np.float64]
    telemetry: list[dict[str, Any]]
    power_w: npt.NDArray[np.float64]
    torques_nm: dict[str, npt.NDArray[np.float64]]  # limb -> (4, M)
    events: list[SessionEvent]
    steps: list[tuple[float, str, tuple[float, float, float]]]  # accepted set_foothold
    urdf: str | None
    terrain: TerrainMap | None
    skipped: dict[str, int] = field(default_factory=dict)
    """Messages of our topics that could not be read, by topic (skipped, never fatal)."""
    damaged_chunks: int = 0
    """Chunks of the file that could not be read (the chunks after them were)."""
    problems: tuple[str, ...] = ()
    """The first problems met while reading, in words (for the console to show)."""

    def telemetry_at(self, time_s: float) -> protocol.Telemetry | None:
        """The last snapshot at or before ``time_s`` (None before the first one)."""
        i = int(np.searchsorted(self.telemetry_times_s, time_s, side="right")) - 1
        if i < 0:
            return None
        try:
            return protocol.Telemetry.model_validate(self.telemetry[i], strict=False)
        except pydantic.ValidationError as exc:
            logger.warning("telemetry %d unreadable: %s", i, exc)
            return None

    def events_before(self, time_s: float, count: int) -> list[SessionEvent]:
        """The last ``count`` events at or before ``time_s``, oldest first."""
        hi = bisect.bisect_right(self.events, time_s, key=lambda e: e.time_s)
        return self.events[max(0, hi - count):hi]

    def steps_before(self, time_s: float) -> list[tuple[float, str, tuple[float, float, float]]]:
        """Accepted steps commanded at or before ``time_s``."""
        return [s for s in self.steps if s[0] <= time_s]


def _describe_command(message: dict[str, Any]) -> str:
    kind = str(message.get("type", "?"))
    limb = message.get("limb")
    if kind in {"set_foothold", "preview_foothold"} and "point_world_m" in message:
        x, y, z = message["point_world_m"]
        return f"{kind} {limb} → ({x:+.3f}, {y:+.3f}, {z:+.3f}) m"
    if kind == "jog_limb":
        v = np.asarray(message.get("velocity_world_m_s", (0, 0, 0)), dtype=float)
        return f"jog {limb} at {np.linalg.norm(v) * 1000:.0f} mm/s"
    if kind == "move_base":
        d = np.asarray(message.get("displacement_world_m", (0, 0, 0)), dtype=float)
        return f"move base by {np.linalg.norm(d) * 1000:.0f} mm"
    if kind == "reboot_joint":
        return f"reboot {message.get('joint')}"
    return f"{kind} {limb}" if limb else kind


def _cloud(message: dict[str, Any]) -> npt.NDArray[np.float32]:
    """The (N, 3) points of a recorded ``foxglove.PointCloud``; ``ValueError`` if it is not one."""
    arrays = point_cloud_arrays(message)
    if not {"x", "y", "z"} <= set(arrays):
        raise ValueError("a point cloud without x, y and z")
    return np.stack([arrays["x"], arrays["y"], arrays["z"]], axis=1)


def _terrain_from(scan: dict[str, Any] | None, scores: dict[str, Any] | None,
                  summary: dict[str, Any] | None) -> TerrainMap | None:
    """The recorded terrain (the last scan, scores and summary; each already checked)."""
    if scores is None and scan is None:
        return None
    scan_xyz = _cloud(scan) if scan is not None else np.zeros((0, 3), np.float32)
    if scores is None:
        pts, score, grasp = np.zeros((0, 3), np.float32), np.zeros(0), np.zeros(0, bool)
    else:
        a = point_cloud_arrays(scores)
        pts = _cloud(scores)
        score = a.get("score", np.zeros(len(pts), np.float32)).astype(np.float64)
        grasp = a.get("graspable", np.zeros(len(pts), np.float32)) > 0.5
    if len(scan_xyz) == 0:
        scan_xyz = pts
    clusters, voxel = _summary_terrain(summary)
    return TerrainMap(scan_points=scan_xyz, points=pts, score_percent=score, graspable=grasp,
                      clusters=clusters, voxel_size_m=voxel, label="recorded terrain")


_DEFAULT_VOXEL_M = 0.002  # what files recorded before the summary carried the voxel were scored at


def _summary_terrain(summary: dict[str, Any] | None) -> tuple[npt.NDArray[np.float32], float]:
    """The scorer's clusters (C, 3) and voxel [m] from a ``/terrain/summary`` (none recorded in
    older files: no clusters, the 2 mm voxel)."""
    if summary is None:
        return np.zeros((0, 3), np.float32), _DEFAULT_VOXEL_M
    clusters = np.asarray(summary.get("clusters_m", []), dtype=np.float32).reshape(-1, 3)
    voxel = float(summary.get("voxel_size_m", _DEFAULT_VOXEL_M))
    if not (np.all(np.isfinite(clusters)) and np.isfinite(voxel) and voxel > 0.0):
        raise ValueError(f"terrain summary with voxel {voxel} or non-finite clusters")
    return clusters, voxel


_UNREADABLE = (TypeError, AttributeError, KeyError, ValueError, IndexError)
"""What a message of the right topic but the wrong shape raises while it is read."""


def _dict(value: object, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise TypeError(f"{what} is {type(value).__name__}, not an object")
    return value


_TELEMETRY = pydantic.TypeAdapter(protocol.Telemetry)


def load_session(path: str | Path) -> RecordedSession:
    """Read ``path`` (also a file cut by a crash, or with damaged chunks: what can be read is
    read). A message of one of our topics whose content is not what we record is skipped and
    counted in :attr:`RecordedSession.skipped`, never a traceback. Raises ``ValueError`` naming
    the file when it is not a session or holds no readable message, ``FileNotFoundError`` when
    missing."""
    path = Path(path)
    report = ReadReport()
    try:
        records = list(read_session(path, report))
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise ValueError(f"{path}: not a session file ({type(exc).__name__}: {exc})") from exc
    if not records:
        why = "; ".join(report.problems) or "no messages"
        raise ValueError(f"{path}: the session holds no readable messages ({why})")
    start_ns = min(r[1] for r in records)
    state = _Loader(start_ns)
    for topic, log_ns, msg in sorted(records, key=lambda r: r[1]):
        try:
            state.add(topic, log_ns, msg)
        except (*_UNREADABLE, pydantic.ValidationError) as exc:
            state.skip(topic, exc)
    try:
        terrain = _terrain_from(state.scan, state.scores, state.terrain_summary)
    except _UNREADABLE as exc:
        state.skip("/terrain/scores", exc)
        terrain = None
    skipped = dict(state.skipped)
    if report.bad_messages:
        skipped["(not JSON)"] = report.bad_messages
    problems = [*report.problems, *state.problems]
    if skipped or report.damaged_chunks:
        logger.warning("%s: %d damaged chunks, skipped messages %s", path.name,
                       report.damaged_chunks, skipped)
    if not state.tel and not state.events and terrain is None and state.urdf is None:
        raise ValueError(f"{path}: no message of this file could be read as a session "
                         f"({'; '.join(problems[:3]) or 'none of our topics'})")
    tel = state.tel
    times = np.asarray(state.tel_t, dtype=np.float64)
    power = np.asarray(state.power_w, dtype=np.float64)
    torques: dict[str, npt.NDArray[np.float64]] = {}
    for limb in protocol.LIMB_NAMES:
        torques[limb] = np.array(
            [[row.get(f"{limb}_{p}", 0.0) for row in state.torques] for p in JOINT_PARTS],
            dtype=np.float64,
        ).reshape(len(JOINT_PARTS), len(tel))
    duration = max((r[1] for r in records), default=start_ns) - start_ns
    return RecordedSession(
        path=path, start_ns=start_ns, duration_s=duration / 1e9, telemetry_times_s=times,
        telemetry=tel, power_w=power, torques_nm=torques, events=state.events,
        steps=state.steps, urdf=state.urdf, terrain=terrain, skipped=skipped,
        damaged_chunks=report.damaged_chunks, problems=tuple(problems),
    )


class _Loader:
    """The session being assembled, one message at a time (each raises on a bad shape before
    it changes anything, so a skipped message leaves no half of itself behind)."""

    def __init__(self, start_ns: int) -> None:
        self.start_ns = start_ns
        self.tel_t: list[float] = []
        self.tel: list[dict[str, Any]] = []
        self.power_w: list[float] = []
        self.torques: list[dict[str, float]] = []
        self.events: list[SessionEvent] = []
        self.commands: dict[str, tuple[float, dict[str, Any]]] = {}
        self.steps: list[tuple[float, str, tuple[float, float, float]]] = []
        self.urdf: str | None = None
        self.scan: dict[str, Any] | None = None
        self.scores: dict[str, Any] | None = None
        self.terrain_summary: dict[str, Any] | None = None
        self.last_faults: tuple[str, ...] = ()
        self.skipped: dict[str, int] = {}
        self.problems: list[str] = []

    def skip(self, topic: str, exc: Exception) -> None:
        """Count a message that could not be read; remember the first reason per topic."""
        count = self.skipped.get(topic, 0)
        self.skipped[topic] = count + 1
        if count == 0:
            if isinstance(exc, pydantic.ValidationError):
                first = exc.errors()[0]
                reason = f"{'.'.join(str(p) for p in first['loc']) or 'message'}: {first['msg']}"
            else:
                reason = str(exc).splitlines()[0] if str(exc) else ""
            self.problems.append(f"{topic}: unreadable message skipped ({type(exc).__name__}: "
                                 f"{reason[:200]})")

    def add(self, topic: str, log_ns: int, msg: dict[str, Any]) -> None:
        t = (log_ns - self.start_ns) / 1e9
        if topic == "/telemetry":
            checked = _TELEMETRY.validate_python(msg, strict=False)
            faults = tuple(f"{f.source}: {f.message}" for f in checked.faults)
            self.tel_t.append(t)
            self.tel.append(msg)
            self.power_w.append(checked.power_total_w if checked.power_total_w is not None
                                else sum(j.power_w or 0.0 for j in checked.joints))
            self.torques.append({j.name: j.torque_nm for j in checked.joints})
            if faults != self.last_faults:
                for text in set(faults) - set(self.last_faults):
                    self.events.append(SessionEvent(t, "fault", text))
                self.last_faults = faults
        elif topic == "/client/command":
            inner = _dict(msg.get("message", {}), "the command")
            if inner.get("type") == "heartbeat":
                return
            mid = inner.get("id")
            text = _describe_command(inner)
            if isinstance(mid, str):
                self.commands[mid] = (t, inner)
            self.events.append(SessionEvent(t, "command", text, mid if isinstance(mid, str)
                                            else None))
        elif topic == "/server/ack":
            self._ack(t, _dict(msg.get("message", {}), "the acknowledgement"))
        elif topic == "/robot/description" and self.urdf is None:
            urdf = msg.get("urdf")
            if not isinstance(urdf, str):
                raise TypeError(f"urdf is {type(urdf).__name__}, not text")
            self.urdf = urdf
        elif topic == "/terrain/points":
            _cloud(msg)
            self.scan = msg
        elif topic == "/terrain/scores":
            _cloud(msg)
            self.scores = msg
        elif topic == "/terrain/summary":
            _summary_terrain(msg)
            if "clusters_m" in msg or "voxel_size_m" in msg or self.terrain_summary is None:
                self.terrain_summary = msg
        elif topic == "/lease":
            self.events.append(SessionEvent(t, "lease", f"control: {msg.get('event', '')}"))

    def _ack(self, t: float, ack: dict[str, Any]) -> None:
        mid = ack.get("id")
        if ack.get("command") == "heartbeat":
            return
        key = mid if isinstance(mid, str) else None
        sent = self.commands.get(key) if key is not None else None
        if ack.get("accepted") is True:
            step = None
            if sent is not None and sent[1].get("type") == "set_foothold":
                x, y, z = (float(v) for v in sent[1]["point_world_m"])
                step = (t, str(sent[1]["limb"]), (x, y, z))
            self.events.append(SessionEvent(t, "ack", f"accepted {ack.get('command', '')}", key))
            if step is not None:
                self.steps.append(step)
        else:
            self.events.append(SessionEvent(
                t, "refusal", f"refused {ack.get('command', '')}: {ack.get('message', '')}",
                key))
