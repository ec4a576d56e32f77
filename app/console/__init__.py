"""The viser console: teleoperation (``limbero console``), offline inspection (``limbero
inspect``), session playback (``limbero play``) and the demo (``limbero demo``).

The console talks to the robot server only through ``app.protocol`` over ``/ws`` and two REST
reads (``/api/robot/urdf``, ``/api/terrain/map``).
"""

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
