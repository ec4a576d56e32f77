"""The REST API's response documents as pydantic models: what each route returns, in OpenAPI.

Each route declares one of these as its ``response_model``, so ``/openapi.json`` describes every
answer (and FastAPI checks each answer against it before it leaves). Units are in the names,
as in the protocol. The WebSocket protocol has its own schema (``GET /api/protocol/schema``).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from app import protocol
from app.server._settings import ServerSettings

__all__ = [
        "ErrorResponse",
    "ProtocolSchema",
    "RecordingEntry",
    "SettingsView",
    "StatusResponse",
    "TerrainJobSummary",
    "TerrainMapResponse",
    "error_responses",
]


class _Response(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ErrorResponse(_Response):
    """Every refusal: the HTTP status says what kind, ``detail`` says why: in words, or for a
    request whose parameters fail validation (422) FastAPI's list of issues (``loc``, ``msg``,
    ``type``)."""

    detail: str | list[dict[str, Any]]


def error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The ``responses=`` of a route that may answer ``codes`` with an :class:`ErrorResponse`."""
    words = {401: "the control token is missing or wrong", 404: "no such item",
             408: "the body did not arrive in time", 409: "not ready yet",
             413: "the body is too large", 422: "a parameter or the body is invalid",
             429: "too many wrong tokens from this address", 503: "busy: try again later"}
    return {code: {"model": ErrorResponse, "description": words.get(code, "refused")}
            for code in codes}


class StatusResponse(_Response):
    """``GET /api/status``: is the robot up, who controls, what is wrong."""

    session_id: str
    protocol_version: int
    uptime_s: float
    robot_running: bool
    mode: Literal["sim", "hardware"]
    controlled: bool
    """Whether a client holds the control lease."""
    clients: int
    telemetry_rate_hz: float
    telemetry_sent: int
    commands_submitted: dict[str, int]
    """Commands handed to the robot so far, by message type."""
    recording: str | None
    """The session file's name, or ``None`` when not recording."""
    faults: list[protocol.FaultReport]
    stability_margin_m: float | None
    limbs: list[protocol.LimbTelemetry]


SettingsView: type[BaseModel] = create_model(  # type: ignore[call-overload]
    "SettingsView",
    __doc__="``GET /api/settings``: every server setting as it runs, except the control token.",
    __config__=ConfigDict(extra="forbid"),
    **{name: (info.annotation, info) for name, info in ServerSettings.model_fields.items()
       if name != "token"},
)
"""The server's settings less ``token``, made from :class:`ServerSettings` so the two never
drift apart."""


JobState = Literal["queued", "running", "done", "failed"]


class TerrainJobSummary(_Response):
    """A scoring job: where it is and, once done, what it found."""

    job_id: str
    name: str
    """The uploaded scan's file name."""
    state: JobState
    progress: float = Field(ge=0.0, le=1.0)
    message: str
    """What the job is doing, or why it failed."""
    created_s: float
    """When the scan was uploaded [s since the epoch]."""
    finished_s: float | None
    points: int | None = None
    """Scored candidate points (when done)."""
    graspable: int | None = None
    """Graspable candidates (when done)."""
    seconds: dict[str, float] | None = None
    """Time per scoring stage [s] (when done)."""


class TerrainMapResponse(_Response):
    """A graspability map, thinned to at most ``max_points`` candidates (every ``stride``-th),
    in the scan's frame (W for the simulated wall)."""

    name: str
    points: int
    """Candidates in the full map (before thinning)."""
    stride: int = Field(ge=1)
    voxel_size_m: float = Field(gt=0.0)
    """The scoring voxel [m]."""
    points_m: list[tuple[float, float, float]]
    """Candidate positions [m], (K, 3)."""
    score: list[float]
    """Graspability score of each candidate [%], (K,)."""
    graspable: list[bool]
    """Whether each candidate is graspable, (K,)."""
    clusters_m: list[tuple[float, float, float]]
    """Centroids of the graspable clusters [m], (C, 3), largest first (the scorer's own)."""
    seconds: dict[str, float]
    """Time per scoring stage [s]."""


class RecordingEntry(_Response):
    """One session file of the recordings folder."""

    name: str
    bytes: int
    modified_s: float
    """Last write [s since the epoch]."""


class ProtocolSchema(_Response):
    """``GET /api/protocol/schema``: the WebSocket protocol on ``/ws`` as JSON Schema."""

    protocol_version: int
    client: dict[str, Any]
    """JSON Schema of every message a client may send (``app.protocol.ClientMessage``)."""
    server: dict[str, Any]
    """JSON Schema of every message the server sends (``app.protocol.ServerMessage``)."""
