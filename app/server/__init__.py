"""The robot server: FastAPI + uvicorn, owns the robot, speaks ``app.protocol`` on ``/ws``."""

from app.server._app import STATIC_DIR, create_app
from app.server._script_client import HelloRefusedError, ScriptClient
from app.server._settings import ServerSettings

__all__ = ["STATIC_DIR", "HelloRefusedError", "ScriptClient", "ServerSettings", "create_app"]
