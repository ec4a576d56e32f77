"""The server's configuration: one pydantic-settings class, built by the app factory per server.

Values come from keyword arguments, else ``LIMBERO_*`` environment variables, else the defaults.
"""

from __future__ import annotations

import ipaddress
import secrets
from pathlib import Path
from typing import Annotated, Self

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["DYNAMIXEL_BAUDRATES", "ServerSettings"]

DYNAMIXEL_BAUDRATES: frozenset[int] = frozenset(
    {9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000}
)
"""Baud rates an X-series servo can be set to."""


class ServerSettings(BaseSettings):
    """Everything a robot server needs to start; invalid values raise at construction.

    Exactly one of ``sim`` (emulated chain + climbing model) or ``serial_port`` (real chain)
    selects the robot. ``token`` is generated when not given; it is printed at start.
    """

    model_config = SettingsConfigDict(env_prefix="LIMBERO_", extra="forbid", frozen=True)

    host: str = "127.0.0.1"
    http_port: Annotated[int, Field(ge=0, le=65_535)] = 8000
    token: Annotated[str, Field(min_length=8, max_length=256)] = Field(
        default_factory=lambda: secrets.token_urlsafe(16)
    )
    sim: bool = False
    serial_port: str | None = None
    baudrate: int = 4_000_000
    terrain_path: Path | None = None
    """Scan (.pcd/.ply/...) the simulated wall is made of; ``None``: the synthetic test field."""
    start_on_wall_m: tuple[float, float] | None = None
    """Where the simulated robot is placed (base centre along W's x and up-slope [m]); ``None``:
    the nearest place to the origin where all four feet stand on the terrain."""
    flat_wall: bool = False
    """Simulate a flat wall where every grip holds (no terrain, no scoring at start)."""
    incline_deg: Annotated[float, Field(gt=0.0, le=90.0)] = 60.0
    # -- world (#11): hidden weak holds of the simulated wall (robot.sim.WeakHolds)
    sim_weak_hold_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    """Share of the simulated wall's 3 cm squares that are weak (brittle or slippery), hidden
    from the map and the control (``LIMBERO_SIM_WEAK_HOLD_FRACTION``)."""
    sim_weak_hold_seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 0
    """Seed of the weak holds: the same seed, the same wall (``LIMBERO_SIM_WEAK_HOLD_SEED``)."""
    # -- belief (#11): how far a simulated robot's release opens its grippers
    sim_release_closure: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0
    """Closure a release opens the simulated grippers to (0 all the way, 5 horn turns, ~7 s;
    0.8 just past where the spines hold, for long scripted climbs)."""
    gripper: str = "limbero"
    telemetry_rate_hz: Annotated[float, Field(ge=1.0, le=200.0)] = 50.0
    heartbeat_timeout_s: Annotated[float, Field(gt=0.05, le=5.0)] = 0.5
    record: bool = True
    recordings_dir: Path = Path("recordings")
    recorder_flush_s: Annotated[float, Field(gt=0.0, le=1.0)] = 0.5
    """A crash loses at most this much of the session (the MCAP chunk in progress) [s]."""
    max_upload_bytes: Annotated[int, Field(gt=0)] = 64 * 1024 * 1024
    console_url: str = "http://127.0.0.1:8080/"
    """Where the status page links to the console (``limbero console`` serves on 8080)."""

    # -------------------------------------------------------------- bounds and guards (#9)
    allowed_origins: tuple[str, ...] = ()
    """Browser origins besides the console's (``console_url``) and this server's own page that
    may open ``/ws`` or change the server; a request without ``Origin`` is not a browser's."""
    allowed_hosts: tuple[str, ...] = ()
    """``Host`` header values besides ``host:port``, ``127.0.0.1:port`` and ``localhost:port``
    (anything else is a DNS-rebinding page and is refused)."""
    max_frame_bytes: Annotated[int, Field(ge=1024, le=1 << 20)] = 16_384
    """Largest WebSocket message; uvicorn refuses a larger one (1009) before reading it."""
    max_connections: Annotated[int, Field(ge=1, le=1024)] = 32
    """Open ``/ws`` connections in total (a refused one gets 403 before the handshake)."""
    max_connections_per_address: Annotated[int, Field(ge=1, le=1024)] = 16
    max_observers: Annotated[int, Field(ge=0, le=1024)] = 8
    """Connections without the token; the rest of ``max_connections`` stays for the operator."""
    hello_timeout_s: Annotated[float, Field(gt=0.0, le=30.0)] = 3.0
    max_frames_per_s: Annotated[float, Field(gt=0.0, le=10_000.0)] = 100.0
    """Pace of a connection that does not hold control (the controller is never paced)."""
    bad_token_limit: Annotated[int, Field(ge=1, le=1000)] = 5
    """Wrong tokens one address may try per ``bad_token_window_s`` before it is refused
    ``rate_limited``; a connection is closed after this many wrong tokens."""
    bad_token_window_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 60.0
    max_map_points: Annotated[int, Field(ge=1, le=2_000_000)] = 200_000
    """Most points one map response may carry (``max_points`` above it is refused)."""
    scoring_workers: Annotated[int, Field(ge=1, le=2)] = 1
    """Scoring processes at once; further jobs wait in a queue of ``max_queued_jobs``."""
    max_queued_jobs: Annotated[int, Field(ge=0, le=64)] = 4
    max_http_requests: Annotated[int, Field(ge=1, le=256)] = 8
    """REST requests served at once; more get 503 at once (the event loop stays free)."""

    @field_validator("host")
    @classmethod
    def _ip_address(cls, value: str) -> str:
        if value == "localhost":
            return "127.0.0.1"
        try:
            ipaddress.ip_address(value)
        except ValueError:
            raise ValueError(f"host must be an IP address, got {value!r}") from None
        return value

    @field_validator("baudrate")
    @classmethod
    def _dynamixel_baudrate(cls, value: int) -> int:
        if value not in DYNAMIXEL_BAUDRATES:
            raise ValueError(f"baudrate {value} is not one of {sorted(DYNAMIXEL_BAUDRATES)}")
        return value

    @field_validator("terrain_path")
    @classmethod
    def _terrain_exists(cls, value: Path | None) -> Path | None:
        if value is not None and not value.is_file():
            raise ValueError(f"terrain file {value} does not exist")
        return value

    def own_hosts(self) -> frozenset[str]:
        """``Host`` values this server answers to."""
        port = self.http_port
        return frozenset({f"{self.host}:{port}", f"127.0.0.1:{port}", f"localhost:{port}",
                          *self.allowed_hosts})

    def own_origins(self) -> frozenset[str]:
        """Browser origins allowed on ``/ws`` and on the routes that change the server."""
        scheme, _, rest = self.console_url.partition("://")
        console = f"{scheme}://{rest.split('/', 1)[0]}"
        return frozenset({console, *(f"http://{h}" for h in self.own_hosts()),
                          *self.allowed_origins})

    def uvicorn_options(self) -> dict[str, object]:
        """What uvicorn must be run with for the bounds to hold at the transport (frame size,
        header size, idle keep-alive); every launcher of the server passes these."""
        return {"ws_max_size": self.max_frame_bytes, "h11_max_incomplete_event_size": 16_384,
                "timeout_keep_alive": 5, "ws_ping_interval": 5.0, "ws_ping_timeout": 5.0}

    @model_validator(mode="after")
    def _one_robot(self) -> Self:
        if self.sim == (self.serial_port is not None):
            raise ValueError("choose exactly one robot: sim=True or serial_port='/dev/ttyUSB0'")
        if (self.terrain_path is not None or self.flat_wall) and not self.sim:
            raise ValueError("terrain_path and flat_wall are for the simulated robot (sim=True)")
        if self.terrain_path is not None and self.flat_wall:
            raise ValueError("choose terrain_path or flat_wall, not both")
        return self
