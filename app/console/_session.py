"""A recorded session (``session.mcap``) loaded for playback: arrays for plots, raw messages
for the cursor, and the event list (commands, acknowledgements, faults)."""

from __future__ import annotations

import bisect
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pydantic

from app import protocol
from app.recording import point_cloud_arrays, read_session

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


def _terrain_from(scan: dict[str, Any] | None, scores: dict[str, Any] | None) -> TerrainMap | None:
    if scores is None and scan is None:
        return None
    scan_xyz = np.zeros((0, 3), np.float32)
    if scan is not None:
        a = point_cloud_arrays(scan)
        scan_xyz = np.stack([a["x"], a["y"], a["z"]], axis=1)
    if scores is None:
        pts, score, grasp = np.zeros((0, 3), np.float32), np.zeros(0), np.zeros(0, bool)
    else:
        a = point_cloud_arrays(scores)
        pts = np.stack([a["x"], a["y"], a["z"]], axis=1)
        score = a.get("score", np.zeros(len(pts), np.float32)).astype(np.float64)
        grasp = a.get("graspable", np.zeros(len(pts), np.float32)) > 0.5
    if len(scan_xyz) == 0:
        scan_xyz = pts
    return TerrainMap(scan_points=scan_xyz, points=pts, score_percent=score, graspable=grasp,
                      clusters=np.zeros((0, 3), np.float32), voxel_size_m=0.002,
                      label="recorded terrain")


def load_session(path: str | Path) -> RecordedSession:
    """Read ``path`` (also a file cut by a crash); raises ``ValueError`` naming the file when
    it holds no messages, ``FileNotFoundError`` when missing."""
    path = Path(path)
    try:
        records = list(read_session(path))
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise ValueError(f"{path}: not a session file ({type(exc).__name__}: {exc})") from exc
    if not records:
        raise ValueError(f"{path}: the session holds no messages")
    start_ns = min(r[1] for r in records)
    tel_t: list[float] = []
    tel: list[dict[str, Any]] = []
    events: list[SessionEvent] = []
    commands: dict[str, tuple[float, dict[str, Any]]] = {}
    steps: list[tuple[float, str, tuple[float, float, float]]] = []
    urdf: str | None = None
    scan: dict[str, Any] | None = None
    scores: dict[str, Any] | None = None
    last_faults: tuple[str, ...] = ()
    for topic, log_ns, msg in sorted(records, key=lambda r: r[1]):
        t = (log_ns - start_ns) / 1e9
        if topic == "/telemetry":
            tel_t.append(t)
            tel.append(msg)
            faults = tuple(f"{f['source']}: {f['message']}" for f in msg.get("faults", ()))
            if faults != last_faults:
                for text in set(faults) - set(last_faults):
                    events.append(SessionEvent(t, "fault", text))
                last_faults = faults
        elif topic == "/client/command":
            inner = msg.get("message", {})
            if inner.get("type") == "heartbeat":
                continue
            mid = inner.get("id")
            if isinstance(mid, str):
                commands[mid] = (t, inner)
            events.append(SessionEvent(t, "command", _describe_command(inner), mid))
        elif topic == "/server/ack":
            ack = msg.get("message", {})
            mid = ack.get("id")
            if ack.get("command") == "heartbeat":
                continue
            sent = commands.get(mid) if isinstance(mid, str) else None
            if ack.get("accepted"):
                events.append(SessionEvent(t, "ack", f"accepted {ack.get('command', '')}", mid))
                if sent is not None and sent[1].get("type") == "set_foothold":
                    p = sent[1]["point_world_m"]
                    steps.append((t, str(sent[1]["limb"]), (float(p[0]), float(p[1]),
                                                            float(p[2]))))
            else:
                events.append(SessionEvent(
                    t, "refusal", f"refused {ack.get('command', '')}: {ack.get('message', '')}",
                    mid))
        elif topic == "/robot/description" and urdf is None:
            urdf = msg.get("urdf")
        elif topic == "/terrain/points":
            scan = msg
        elif topic == "/terrain/scores":
            scores = msg
        elif topic == "/lease":
            events.append(SessionEvent(t, "lease", f"control: {msg.get('event', '')}"))
    times = np.asarray(tel_t, dtype=np.float64)
    power = np.array([
        m.get("power_total_w") if m.get("power_total_w") is not None
        else sum((j.get("power_w") or 0.0) for j in m.get("joints", ())) for m in tel
    ], dtype=np.float64)
    torques: dict[str, npt.NDArray[np.float64]] = {}
    by_name = [{j["name"]: j.get("torque_nm", 0.0) for j in m.get("joints", ())} for m in tel]
    for limb in protocol.LIMB_NAMES:
        torques[limb] = np.array(
            [[row.get(f"{limb}_{p}", 0.0) for row in by_name] for p in JOINT_PARTS],
            dtype=np.float64,
        ).reshape(len(JOINT_PARTS), len(tel))
    duration = max((r[1] for r in records), default=start_ns) - start_ns
    return RecordedSession(
        path=path, start_ns=start_ns, duration_s=duration / 1e9, telemetry_times_s=times,
        telemetry=tel, power_w=power, torques_nm=torques, events=events, steps=steps,
        urdf=urdf, terrain=_terrain_from(scan, scores),
    )
