"""``limbero console --robot ws://127.0.0.1:8000/ws [--token T] [--port P]``."""

from __future__ import annotations

import argparse
import logging

from ._robot_link import RobotLink, http_base_of
from ._robot_rest import ServerUnavailableError, fetch_terrain, fetch_urdf
from ._serve import start_viser, url_of, wait_until_interrupted
from ._teleop_app import TeleopApp

logger = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Robot URL, control token, console port."""
    parser.add_argument("--robot", default="ws://127.0.0.1:8000/ws",
                        help="robot server WebSocket (default ws://127.0.0.1:8000/ws)")
    parser.add_argument("--token", default=None, help="control token (without it: observe)")
    parser.add_argument("--port", type=int, default=8080, help="console port (default 8080)")


def open_console(robot_url: str, token: str | None, port: int,
                 *, timeout_s: float = 20.0) -> tuple[TeleopApp, RobotLink]:
    """Fetch the URDF and terrain, start viser and the link; the caller closes both."""
    base = http_base_of(robot_url)
    urdf = fetch_urdf(base, timeout_s=timeout_s, token=token)
    terrain = fetch_terrain(base, timeout_s=timeout_s, token=token)
    server = start_viser(port)
    link = RobotLink(robot_url, token)
    app = TeleopApp(server, link, urdf_text=urdf, terrain=terrain)
    link.start()
    return app, link


def run(args: argparse.Namespace) -> int:
    """Serve the console until Ctrl+C; 2 when the robot URL is bad or the server is away."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        app, link = open_console(args.robot, args.token, args.port)
    except (ValueError, ServerUnavailableError) as exc:
        print(f"limbero console: {exc}")
        return 2
    print(f"console: {url_of(app.server)}", flush=True)
    try:
        wait_until_interrupted()
    finally:
        app.close()
        link.stop()
        app.server.stop()
    return 0
