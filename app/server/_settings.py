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

    @model_validator(mode="after")
    def _one_robot(self) -> Self:
        if self.sim == (self.serial_port is not None):
            raise ValueError("choose exactly one robot: sim=True or serial_port='/dev/ttyUSB0'")
        if (self.terrain_path is not None or self.flat_wall) and not self.sim:
            raise ValueError("terrain_path and flat_wall are for the simulated robot (sim=True)")
        if self.terrain_path is not None and self.flat_wall:
            raise ValueError("choose terrain_path or flat_wall, not both")
        return self
