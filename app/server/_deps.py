"""FastAPI dependencies, declared once as ``Annotated`` aliases the routers use."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import HTTPConnection

from app.server._hub import ServerHub
from app.server._lease import token_matches
from app.server._robot_link import RobotLink
from app.server._settings import ServerSettings
from app.server._terrain import TerrainService

__all__ = ["AuthorizedDep", "HubDep", "RobotDep", "SettingsDep", "TerrainDep"]


def _hub(connection: HTTPConnection) -> ServerHub:
    hub: ServerHub = connection.app.state.hub
    return hub


def _settings(connection: HTTPConnection) -> ServerSettings:
    settings: ServerSettings = connection.app.state.settings
    return settings


def _terrain(connection: HTTPConnection) -> TerrainService:
    terrain: TerrainService = connection.app.state.terrain
    return terrain


def _robot(connection: HTTPConnection) -> RobotLink:
    robot: RobotLink = connection.app.state.robot
    return robot


HubDep = Annotated[ServerHub, Depends(_hub)]
SettingsDep = Annotated[ServerSettings, Depends(_settings)]
TerrainDep = Annotated[TerrainService, Depends(_terrain)]
RobotDep = Annotated[RobotLink, Depends(_robot)]


_BEARER = HTTPBearer(
    scheme_name="control token", auto_error=False,
    description="The server's control token (printed at start), as `Authorization: Bearer "
                "<token>`. The WebSocket sends it in its hello instead.")
"""The bearer scheme as OpenAPI shows it; the check itself is :func:`_authorized`."""


def _authorized(settings: SettingsDep,
                credentials: Annotated[HTTPAuthorizationCredentials | None,
                                       Depends(_BEARER)] = None) -> None:
    """Routes that change the server need ``Authorization: Bearer <control token>``."""
    token = credentials.credentials if credentials is not None else ""
    if credentials is None or not token_matches(token, settings.token):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED,
                            detail="send 'Authorization: Bearer <control token>'",
                            headers={"WWW-Authenticate": "Bearer"})


AuthorizedDep = Annotated[None, Depends(_authorized)]
