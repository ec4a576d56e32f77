"""``limbero server``: run the robot server (``--sim``, or a real chain with ``--device``).

Settings come from, highest first: the command line, ``LIMBERO_*`` environment variables, the
TOML file given with ``--config`` (keys are the field names of
:class:`app.server.ServerSettings`, e.g. ``http_port = 8000``), then the defaults.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

__all__ = ["add_arguments", "load_settings_values", "run"]

logger = logging.getLogger(__name__)

LOG_LEVEL = "info"
"""The default ``--log-level``."""

_PROG = "limbero server"
_ENV_PREFIX = "LIMBERO_"


def _http_port(text: str) -> int:
    """``--port``'s type: an HTTP port, with a pointer for the old meaning (a serial device)."""
    try:
        return int(text)
    except ValueError:
        hint = (" (the serial device of the chain is --device)"
                if text.startswith("/") or text.upper().startswith("COM") else "")
        raise argparse.ArgumentTypeError(
            f"--port is the HTTP port (a number), got {text!r}{hint}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The server's command-line options (everything else: --config or LIMBERO_* variables)."""
    robot = parser.add_mutually_exclusive_group()
    robot.add_argument("--sim", action="store_true", default=None,
                       help="emulated servo chain and climbing model (no hardware)")
    robot.add_argument("--device", dest="serial_port", metavar="DEVICE",
                       help="serial device of the real chain, e.g. /dev/ttyUSB0")
    parser.add_argument("--baudrate", type=int, default=None,
                        help="bus baud rate [bit/s] (default 4000000)")
    parser.add_argument("--terrain", dest="terrain_path", type=Path,
                        help="scan the simulated wall is made of (default: synthetic test field)")
    parser.add_argument("--flat-wall", action="store_true", default=None,
                        help="simulate a flat wall where every grip holds (no terrain)")
    parser.add_argument("--host", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", "--http-port", dest="http_port", type=_http_port,
                        help="HTTP port (default 8000)")
    parser.add_argument("--token", help="control token (default: a new random one, printed)")
    parser.add_argument("--recordings", dest="recordings_dir", type=Path,
                        help="folder for session files (default ./recordings)")
    parser.add_argument("--no-record", dest="record", action="store_false", default=None,
                        help="do not record the session")
    parser.add_argument("--telemetry-rate", dest="telemetry_rate_hz", type=float,
                        help="telemetry rate [Hz] (default 50)")
    parser.add_argument("--config", type=Path, metavar="F.toml",
                        help="settings file: ServerSettings field names as TOML keys, "
                             "below the command line and LIMBERO_* variables")


_FLAGS = ("sim", "serial_port", "baudrate", "terrain_path", "flat_wall", "host", "http_port",
          "token", "recordings_dir", "record", "telemetry_rate_hz")


def load_settings_values(args: argparse.Namespace,
                         environ: dict[str, str] | None = None) -> dict[str, Any]:
    """The keyword arguments for ``ServerSettings``: the command line over the TOML file.

    A key set by a ``LIMBERO_*`` variable is left out of the file's values, so the variable
    (read by ``ServerSettings`` itself) wins over the file and the command line over both.

    Raises
    ------
    ValueError
        The file is missing, not TOML, or not a table of settings (the message names it).
    """
    values: dict[str, Any] = {}
    if args.config is not None:
        try:
            table = tomllib.loads(Path(args.config).read_text(encoding="utf-8"))
        except OSError as exc:
            raise ValueError(f"{args.config}: cannot read: {exc.strerror or exc}") from exc
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"{args.config}: not valid TOML: {exc}") from exc
        env = {key.upper() for key in (os.environ if environ is None else environ)}
        values = {key: value for key, value in table.items()
                  if f"{_ENV_PREFIX}{key.upper()}" not in env}
    values.update({key: getattr(args, key) for key in _FLAGS if getattr(args, key) is not None})
    return values


def run(args: argparse.Namespace) -> int:
    """Build the settings, print the URL and the token, serve until interrupted."""
    import uvicorn  # noqa: PLC0415 - only this command pays for the server stack

    from app.server import ServerSettings, create_app  # noqa: PLC0415

    try:
        values = load_settings_values(args)
        if not ({"sim", "serial_port"} & values.keys()
                or {f"{_ENV_PREFIX}SIM", f"{_ENV_PREFIX}SERIAL_PORT"} & set(os.environ)):
            print(f"{_PROG}: choose the robot: --sim, or --device /dev/ttyUSB0 for a real chain",
                  file=sys.stderr)
            return 2
        settings = ServerSettings(**values)
    except ValidationError as exc:
        source = f" ({args.config})" if args.config is not None else ""
        for error in exc.errors():
            where = ".".join(str(p) for p in error["loc"]) or "settings"
            print(f"{_PROG}: {where}{source}: {error['msg']}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"{_PROG}: {exc}", file=sys.stderr)
        return 2
    url = f"http://{settings.host}:{settings.http_port}/"
    print(f"{_PROG}: {url}#token={settings.token}", flush=True)
    print(f"control token: {settings.token}", flush=True)
    ws_url = f"ws://{settings.host}:{settings.http_port}/ws"
    print(f"console: limbero console --robot {ws_url}", flush=True)
    uvicorn.run(create_app(settings), host=settings.host, port=settings.http_port,
                log_level=args.log_level, log_config=None,
                **settings.uvicorn_options())  # type: ignore[arg-type]
    return 0
