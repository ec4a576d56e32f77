"""FastAPI dependencies, declared once as ``Annotated`` aliases the routers use."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import HTTPConnection

from app.server._guard import printable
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


def _authorized(connection: HTTPConnection, settings: SettingsDep, hub: HubDep,
                credentials: Annotated[HTTPAuthorizationCredentials | None,
                                       Depends(_BEARER)] = None) -> None:
    """Routes that change the server or read its recordings need ``Authorization: Bearer
    <control token>``; an address past its wrong-token limit gets 429 without a comparison,
    and every wrong token is counted and logged (sec, #9)."""
    address = connection.client.host if connection.client is not None else "?"
    if hub.tokens.throttled(address):
        raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS,
                            detail="too many wrong tokens from this address; try again later",
                            headers={"Retry-After": str(int(settings.bad_token_window_s))})
    token = credentials.credentials if credentials is not None else ""
    if credentials is None or not token_matches(token, settings.token):
        if credentials is not None:
            hub.tokens.failed(address, printable(connection.url.path))
        raise HTTPException(status.HTTP_401_UNAUTHORIZED,
                            detail="send 'Authorization: Bearer <control token>'",
                            headers={"WWW-Authenticate": "Bearer"})


AuthorizedDep = Annotated[None, Depends(_authorized)]
