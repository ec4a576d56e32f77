"""The viser console: teleoperation (``limbero console``), offline inspection (``limbero
inspect``), session playback (``limbero play``) and the demo (``limbero demo``).

The console talks to the robot server only through ``app.protocol`` over ``/ws`` and two REST
reads (``/api/robot/urdf``, ``/api/terrain/map``).

The names below are loaded on first use: ``limbero demo`` starts the robot server's process
before it pays ~1 s for importing viser, open3d and the engine, so the two overlap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._cli_console import ConsoleSession
    from ._demo import Demo, SimServer
    from ._inspect_app import InspectApp
    from ._picking import nearest_point, pick_point_along_ray
    from ._playback_app import PlaybackApp
    from ._robot_link import RobotLink
    from ._scoring import ScoringKnobs, score_cloud
    from ._session import RecordedSession, load_session
    from ._teleop_app import TeleopApp
    from ._terrain_map import TerrainMap

_HOMES: dict[str, str] = {
    "ConsoleSession": "._cli_console",
    "Demo": "._demo",
    "InspectApp": "._inspect_app",
    "PlaybackApp": "._playback_app",
    "RecordedSession": "._session",
    "RobotLink": "._robot_link",
    "ScoringKnobs": "._scoring",
    "SimServer": "._demo",
    "TeleopApp": "._teleop_app",
    "TerrainMap": "._terrain_map",
    "load_session": "._session",
    "nearest_point": "._picking",
    "pick_point_along_ray": "._picking",
    "score_cloud": "._scoring",
}

__all__ = [
    "ConsoleSession",
    "Demo",
    "InspectApp",
    "PlaybackApp",
    "RecordedSession",
    "RobotLink",
    "ScoringKnobs",
    "SimServer",
    "TeleopApp",
    "TerrainMap",
    "load_session",
    "nearest_point",
    "pick_point_along_ray",
    "score_cloud",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(home, __name__), name)
