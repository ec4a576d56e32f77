"""``limbero server``: run the robot server (``--sim`` or on a real chain ``--port``)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from pydantic import ValidationError

__all__ = ["add_arguments", "run"]

logger = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The server's command-line options (everything else: ``LIMBERO_*`` variables)."""
    robot = parser.add_mutually_exclusive_group(required=True)
    robot.add_argument("--sim", action="store_true",
                       help="emulated servo chain and climbing model (no hardware)")
    robot.add_argument("--port", dest="serial_port", metavar="DEVICE",
                       help="serial device of the real chain, e.g. /dev/ttyUSB0")
    parser.add_argument("--baud", dest="baudrate", type=int, default=4_000_000,
                        help="bus baud rate (default 4000000)")
    parser.add_argument("--terrain", dest="terrain_path", type=Path,
                        help="scan the simulated wall is made of (default: synthetic test field)")
    parser.add_argument("--flat-wall", action="store_true",
                        help="simulate a flat wall where every grip holds (no terrain)")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--http-port", type=int, default=8000, help="HTTP port (default 8000)")
    parser.add_argument("--token", help="control token (default: a new random one, printed)")
    parser.add_argument("--recordings", dest="recordings_dir", type=Path,
                        help="folder for session files (default ./recordings)")
    parser.add_argument("--no-record", action="store_true", help="do not record the session")
    parser.add_argument("--telemetry-rate", dest="telemetry_rate_hz", type=float,
                        help="telemetry rate [Hz] (default 50)")


def run(args: argparse.Namespace) -> int:
    """Build the settings, print the URL and the token, serve until interrupted."""
    import uvicorn  # noqa: PLC0415 - only this command pays for the server stack

    from app.server import ServerSettings, create_app  # noqa: PLC0415

    logging.basicConfig(level=logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    values = {key: getattr(args, key) for key in (
        "sim", "serial_port", "baudrate", "terrain_path", "flat_wall", "host", "http_port", "token",
        "recordings_dir", "telemetry_rate_hz") if getattr(args, key) not in (None, False)}
    if args.no_record:
        values["record"] = False
    try:
        settings = ServerSettings(**values)
    except ValidationError as exc:
        for error in exc.errors():
            where = ".".join(str(p) for p in error["loc"]) or "settings"
            print(f"limbero server: {where}: {error['msg']}")
        return 2
    url = f"http://{settings.host}:{settings.http_port}/"
    print(f"limbero server: {url}#token={settings.token}", flush=True)
    print(f"control token: {settings.token}", flush=True)
    ws_url = f"ws://{settings.host}:{settings.http_port}/ws"
    print(f"console: limbero console --robot {ws_url}", flush=True)
    uvicorn.run(create_app(settings), host=settings.host, port=settings.http_port,
                log_level="info", **settings.uvicorn_options())  # type: ignore[arg-type]
    return 0
