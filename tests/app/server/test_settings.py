"""Server settings: built per server, invalid values refused with a reason."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from app.server._settings import ServerSettings


def test_defaults_bind_loopback_and_generate_a_token() -> None:
    one, two = ServerSettings(sim=True), ServerSettings(sim=True)
    assert one.host == "127.0.0.1"
    assert one.telemetry_rate_hz == 50.0
    assert len(one.token) >= 16 and one.token != two.token


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({}, "exactly one robot"),
        ({"sim": True, "serial_port": "/dev/ttyUSB0"}, "exactly one robot"),
        ({"sim": True, "baudrate": 12345}, "baudrate"),
        ({"sim": True, "host": "example.org"}, "IP address"),
        ({"sim": True, "telemetry_rate_hz": 0.0}, "telemetry_rate_hz"),
        ({"sim": True, "token": "short"}, "token"),
        ({"sim": True, "terrain_path": Path("/nonexistent/scan.pcd")}, "does not exist"),
        ({"serial_port": "/dev/ttyUSB0", "sim": False, "unknown": 1}, "unknown"),
        ({"serial_port": "/dev/ttyUSB0", "flat_wall": True}, "simulated robot"),
        ({"sim": True, "flat_wall": True, "terrain_path": Path(__file__)}, "not both"),
        ({"sim": True, "incline_deg": 0.0}, "incline_deg"),
    ],
)
def test_invalid_settings_are_refused(kwargs: dict[str, object], fragment: str) -> None:
    with pytest.raises(ValidationError, match=fragment):
        ServerSettings(**kwargs)  # type: ignore[arg-type]


def test_environment_supplies_values(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LIMBERO_TELEMETRY_RATE_HZ", "20")
    monkeypatch.setenv("LIMBERO_TOKEN", "from-the-environment")
    settings = ServerSettings(sim=True)
    assert settings.telemetry_rate_hz == 20.0
    assert settings.token == "from-the-environment"
