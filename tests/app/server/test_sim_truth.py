"""The simulated world over the protocol: its wall frame, and (in simulation) its truth."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer (conftest modules cannot be imported)
Factory = Callable[..., ScriptClient]


def test_welcome_carries_the_wall_incline(server_factory: Callable[..., RunningServer],
                                          client_factory: Factory) -> None:
    server = server_factory(incline_deg=70.0)
    client = client_factory(server)
    assert client.welcome is not None
    assert client.welcome.wall_incline_deg == 70.0
