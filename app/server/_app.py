"""The app factory: one FastAPI app per server, with its own settings, robot and session file."""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import numpy as np
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from app import protocol
from app.server import (
    _routes_protocol,
    _routes_recordings,
    _routes_robot,
    _routes_session,
    _routes_settings,
    _routes_terrain,
    _routes_ws,
)
from app.server._guard import GuardMiddleware
from app.server._hub import ServerHub
from app.server._recorder import SessionRecorder, point_cloud_message
from app.server._robot_link import RobotLink
from app.server._settings import ServerSettings
from app.server._terrain import ScoredMap, TerrainService
from app.server._truth import TruthPublisher

__all__ = ["STATIC_DIR", "create_app"]

logger = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).resolve().parents[2] / "static"
"""The status page (``static/index.html`` and its script), served at ``/``."""

_START_ATTEMPTS = 5
"""A loaded host can starve the first bus exchanges (no status packet in time): the robot's
start is tried this often, each failure logged, before the server gives up."""


async def _start_robot(robot: RobotLink) -> None:
    """Start the robot off the loop, retrying a start that failed (the attempt is stopped
    cleanly first); raise the last error when every attempt failed."""
    for attempt in range(1, _START_ATTEMPTS + 1):
        try:
            await asyncio.to_thread(robot.start)
            return
        except Exception as exc:
            await asyncio.to_thread(robot.stop)
            if attempt == _START_ATTEMPTS:
                raise
            logger.warning("robot start failed (attempt %d of %d), retrying: %s", attempt,
                           _START_ATTEMPTS, exc)
            await asyncio.sleep(1.0 * attempt)


_API_DESCRIPTION = (
    "The LIMBERO robot server. REST for status, settings, the robot description, terrain "
    "scoring and recordings; routes that change the server need the control token as a bearer "
    "token. The robot is commanded over the WebSocket `/ws`: JSON messages of `app/protocol.py`, "
    "whose JSON Schema is served at `GET /api/protocol/schema`."
)


def _record_start(hub: ServerHub, robot: RobotLink, terrain: TerrainService) -> None:
    recorder = hub.recorder
    settings = hub.settings
    if recorder is not None:
        recorder.log("/session", {
            "session_id": hub.session_id, "protocol_version": protocol.PROTOCOL_VERSION,
            "started_s": time.time(), "settings": settings.model_dump(mode="json",
                                                                      exclude={"token"})})
        recorder.log_robot(robot.description)
    if robot.terrain is not None and robot.terrain_points_m is not None:
        scored = robot.terrain
        latest = ScoredMap("simulated wall", scored.points_input, scored.score_float,
                           scored.graspable, dict(scored.seconds), float(scored.voxel_size),
                           np.asarray(scored.clusters_input, dtype=np.float32).reshape(-1, 3))
        terrain.latest = latest
        if recorder is not None:
            recorder.log("/terrain/points", point_cloud_message(robot.terrain_points_m))
            recorder.log("/terrain/scores", point_cloud_message(
                scored.points_input, fields={"score": scored.score_float,
                                             "graspable": scored.graspable}))
            recorder.log("/terrain/summary", {
                "name": "simulated wall", "scan_points": len(robot.terrain_points_m),
                "points": len(scored.points_input), "graspable": int(scored.graspable.sum()),
                "voxel_size_m": latest.voxel_size_m,
                "clusters_m": latest.clusters_m.round(5).tolist()})


def create_app(settings: ServerSettings | None = None) -> FastAPI:
    """A robot server. ``settings`` default to ``ServerSettings()`` (environment), built here.

    Starting the app (its lifespan) starts the recorder, the robot (in simulation the emulated
    chain too), the telemetry pump and the lease watchdog; stopping it stops them in reverse.
    """
    settings = settings if settings is not None else ServerSettings()
    robot = RobotLink(settings)
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    recorder = None
    hub = ServerHub(settings, robot, None)
    if settings.record:
        path = settings.recordings_dir / f"session-{stamp}-{hub.session_id}.mcap"
        recorder = SessionRecorder(path, flush_interval_s=settings.recorder_flush_s)
        hub.recorder = recorder
    terrain = TerrainService(settings.recordings_dir / "uploads", settings.gripper, recorder,
                             workers=settings.scoring_workers,
                             max_queued=settings.max_queued_jobs)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if recorder is not None:
            recorder.start()
        try:
            await _start_robot(robot)
            _record_start(hub, robot, terrain)
            await hub.start()
            if robot.world is not None and robot.chain is not None:  # world (#11): sim truth
                truth = TruthPublisher(hub, robot.world, robot.chain)
                truth.start()
                app.state.truth = truth
        except Exception:
            logger.exception("server start failed")
            await asyncio.to_thread(robot.stop)
            if recorder is not None:
                recorder.stop()
            raise
        try:
            yield
        finally:
            if getattr(app.state, "truth", None) is not None:
                await app.state.truth.stop()
            await hub.stop()
            await asyncio.to_thread(robot.stop)
            await asyncio.to_thread(terrain.close)
            if recorder is not None:
                await asyncio.to_thread(recorder.stop)

    app = FastAPI(title="limbero robot server", version=str(protocol.PROTOCOL_VERSION),
                  description=_API_DESCRIPTION, lifespan=lifespan)
    app.state.settings = settings
    app.state.hub = hub
    app.state.robot = robot
    app.state.terrain = terrain
    for module in (_routes_session, _routes_robot, _routes_settings, _routes_terrain,
                   _routes_recordings, _routes_protocol, _routes_ws):
        app.include_router(module.router)
    app.mount("/", StaticFiles(directory=STATIC_DIR, html=True), name="static")
    app.add_middleware(GuardMiddleware, settings=settings)
    return app
