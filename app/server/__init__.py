"""The robot server: FastAPI + uvicorn, owns the robot, speaks ``app.protocol`` on ``/ws``."""

from app.server._app import STATIC_DIR, create_app
from app.server._settings import ServerSettings

__all__ = ["STATIC_DIR", "ServerSettings", "create_app"]
