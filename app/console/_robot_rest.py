"""The two REST reads the console makes of the robot server: the robot's URDF and the
scored terrain (everything else goes over ``/ws``)."""

from __future__ import annotations

import logging
import time
from typing import Any

import httpx

from ._terrain_map import TerrainMap

logger = logging.getLogger(__name__)

ROBOT_URDF_ROUTE = "/api/robot/urdf"
TERRAIN_ROUTE = "/api/terrain"


class ServerUnavailableError(RuntimeError):
    """The robot server did not answer its REST routes in time (the message says where)."""


def _get(http_base: str, route: str, timeout_s: float, token: str | None) -> httpx.Response:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            response = httpx.get(http_base + route, timeout=5.0, headers=headers)
            if response.status_code == 503:  # server up, robot still starting
                last = RuntimeError(f"503 {response.text[:200]}")
            else:
                response.raise_for_status()
                return response
        except httpx.TransportError as exc:
            last = exc
        time.sleep(0.2)
    raise ServerUnavailableError(f"{http_base}{route} did not answer in {timeout_s:g} s: {last}")


def fetch_urdf(http_base: str, *, timeout_s: float = 20.0, token: str | None = None) -> str:
    """The robot's URDF text (the route answers text, or JSON with a ``urdf`` field)."""
    response = _get(http_base, ROBOT_URDF_ROUTE, timeout_s, token)
    if response.headers.get("content-type", "").startswith("application/json"):
        data: Any = response.json()
        return str(data["urdf"] if isinstance(data, dict) else data)
    return response.text


def fetch_terrain(http_base: str, *, timeout_s: float = 20.0,
                  token: str | None = None) -> TerrainMap | None:
    """The server's scored terrain, or None when the server has none (404)."""
    try:
        response = _get(http_base, TERRAIN_ROUTE, timeout_s, token)
    except httpx.HTTPStatusError as exc:
        if exc.response.status_code == 404:
            return None
        raise
    return TerrainMap.from_json(response.json(), label="robot terrain")
