"""The two REST reads the console makes of the robot server: the robot's URDF and the
scored terrain (everything else goes over ``/ws``)."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import httpx

from ._terrain_map import TerrainMap

logger = logging.getLogger(__name__)

ROBOT_URDF_ROUTE = "/api/robot/urdf"
TERRAIN_ROUTE = "/api/terrain/map"
JOBS_ROUTE = "/api/terrain/jobs"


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
    """The server's scored terrain, or None while it has none (404: still scoring)."""
    try:
        response = _get(http_base, TERRAIN_ROUTE, timeout_s, token)
    except httpx.HTTPStatusError as exc:
        if exc.response.status_code == 404:
            return None
        raise
    return TerrainMap.from_json(response.json())


class TerrainPoller:
    """Fetches the server's map in a thread until one exists (the simulated wall is scored
    at start-up), then every ``recheck_s`` for a newer one; hands each new map to
    ``on_map``."""

    def __init__(self, http_base: str, on_map: Callable[[TerrainMap], None], *,
                 token: str | None = None, period_s: float = 0.5, recheck_s: float = 5.0):
        self._base = http_base
        self._on_map = on_map
        self._token = token
        self._period_s = period_s
        self._recheck_s = recheck_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="terrain-poll", daemon=True)
        self._seen: tuple[str, int] | None = None

    def start(self) -> None:
        """Start polling."""
        self._thread.start()

    def stop(self) -> None:
        """Stop polling (returns within one request timeout)."""
        self._stop.set()
        self._thread.join(timeout=6.0)

    def _done_jobs(self) -> tuple[str, ...] | None:
        """Ids of finished scoring jobs (a small document, unlike the map), None if unknown."""
        try:
            response = httpx.get(self._base + JOBS_ROUTE, timeout=5.0)
            response.raise_for_status()
            return tuple(str(j.get("job_id")) for j in response.json() if j.get("state") == "done")
        except (httpx.HTTPError, ValueError, AttributeError):
            return None

    def _run(self) -> None:
        jobs: tuple[str, ...] | None = None
        while not self._stop.is_set():
            wait = self._period_s if self._seen is None else self._recheck_s
            if self._seen is not None:
                # The map is large: fetch it again only when a new scoring job has finished.
                now = self._done_jobs()
                if now is None or now == jobs:
                    self._stop.wait(wait)
                    continue
                jobs = now
            else:
                jobs = self._done_jobs()
            try:
                terrain = fetch_terrain(self._base, timeout_s=2.0, token=self._token)
            except (ServerUnavailableError, httpx.HTTPError, ValueError) as exc:
                logger.info("terrain not fetched: %s", exc)
                terrain = None
            if terrain is not None:
                key = (terrain.label, len(terrain.points))
                if key != self._seen:
                    self._seen = key
                    try:
                        self._on_map(terrain)
                    except Exception:
                        logger.exception("showing the terrain failed")
            self._stop.wait(wait)
