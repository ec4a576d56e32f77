"""``limbero console --robot ws://127.0.0.1:8000/ws [--token T] [--port P]``."""

from __future__ import annotations

import argparse
import logging
import threading
from pathlib import Path

import graspability
from app import protocol

from ._auth import ConsoleAuth, check_token_with_server
from ._robot_link import RobotLink, http_base_of
from ._robot_rest import ServerUnavailableError, TerrainPoller, fetch_urdf
from ._scoring import ScoringKnobs, score_cloud
from ._serve import start_viser, url_of, wait_until_interrupted
from ._teleop_app import TeleopApp

logger = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Robot URL, control token, console port."""
    parser.add_argument("--robot", default="ws://127.0.0.1:8000/ws",
                        help="robot server WebSocket (default ws://127.0.0.1:8000/ws)")
    parser.add_argument("--token", default=None, help="control token (without it: observe)")
    parser.add_argument("--port", type=int, default=8080, help="console port (default 8080)")
    parser.add_argument("--terrain", type=Path, default=None,
                        help="a prescanned map to show and pick on (scored here) instead of "
                             "the server's")


class ConsoleSession:
    """A running teleoperation console: viser, the app, the link and the terrain poller."""

    def __init__(self, robot_url: str, token: str | None, port: int,
                 *, timeout_s: float = 20.0, terrain_file: Path | None = None,
                 wait_for_server: bool = True) -> None:
        """``wait_for_server`` (the CLI): fail with ``ServerUnavailableError`` unless the server
        answers within ``timeout_s``. Without it (the demo, which starts its own server) the
        console is up at once, showing "connecting…", and draws the robot when the server
        answers: the browser loads the page while the server boots."""
        base = http_base_of(robot_url)
        local = None
        if terrain_file is not None:  # the operator's prescanned map (the paper's workflow)
            points = graspability.load_point_cloud(terrain_file)
            local, _ = score_cloud(points, ScoringKnobs(), label=terrain_file.name)
        urdf = fetch_urdf(base, timeout_s=timeout_s, token=token) if wait_for_server else None
        self.auth = ConsoleAuth(token, on_token=self._adopt_token,
                                check_token=lambda typed: check_token_with_server(robot_url,
                                                                                  typed))
        self.server = start_viser(port, self.auth)
        self.link = RobotLink(robot_url, token)
        self.app = TeleopApp(self.server, self.link, urdf_text=urdf, terrain=local)
        self._closing = threading.Event()
        if urdf is None:
            threading.Thread(target=self._draw_robot_when_up, args=(base, token, timeout_s),
                             name="urdf-fetch", daemon=True).start()
        self.poller: TerrainPoller | None = None
        if local is None:
            self.poller = TerrainPoller(base, self.app.set_terrain, token=token)
            self.poller.start()
        self.link.start()

    def _draw_robot_when_up(self, base: str, token: str | None, timeout_s: float) -> None:
        try:
            urdf = fetch_urdf(base, timeout_s=max(timeout_s, 120.0), token=token)
        except ServerUnavailableError as exc:
            logger.warning("robot model not drawn: %s", exc)
            return
        if not self._closing.is_set():
            self.app.robot.load_urdf(urdf)

    def _adopt_token(self, token: str) -> None:
        """A login proved ``token`` to a console started without one: control with it."""
        self.link.token = token
        self.link.send(protocol.TakeControl(id=self.link.next_id(), token=token))

    @property
    def url(self) -> str:
        """A one-time login link to the console (each read makes a new one; the browser that
        opens it is logged in; see ``_auth.py``)."""
        return url_of(self.server) + self.auth.new_login_path()

    @property
    def plain_url(self) -> str:
        """The console's address (a tab opened here must log in with the token)."""
        return url_of(self.server)

    def close(self) -> None:
        """Stop everything this session started."""
        self._closing.set()
        if self.poller is not None:
            self.poller.stop()
        self.app.close()
        self.link.stop()
        self.server.stop()


def run(args: argparse.Namespace) -> int:
    """Serve the console until Ctrl+C; 2 when the robot URL is bad or the server is away."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        session = ConsoleSession(args.robot, args.token, args.port, terrain_file=args.terrain)
    except (ValueError, ServerUnavailableError) as exc:
        print(f"limbero console: {exc}")
        return 2
    # one-time login link: the browser that opens it may command (others log in with the token)
    print(f"console: {session.url}", flush=True)
    try:
        wait_until_interrupted()
    finally:
        session.close()
    return 0
