"""``limbero play SESSION.mcap``: replay a recorded session in the console (no server)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from ._playback_app import PlaybackApp
from ._serve import start_viser, url_of, wait_until_interrupted
from ._session import load_session

logger = logging.getLogger(__name__)

LOG_LEVEL = "info"
"""The default ``--log-level``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SESSION file and console port."""
    parser.add_argument("session", type=Path, help="recorded session (.mcap)")
    parser.add_argument("--port", type=int, default=8080,
                        help="HTTP port of the console (default 8080)")
    parser.add_argument("--autoplay", action="store_true", help="start playing at once")


def run(args: argparse.Namespace) -> int:
    """Serve the playback until Ctrl+C; 2 when the file is missing or not a session."""
    try:
        session = load_session(args.session)
    except (OSError, ValueError) as exc:
        print(f"limbero play: {exc}", file=sys.stderr)
        return 2
    server = start_viser(args.port)
    app = PlaybackApp(server, session)
    if args.autoplay:
        app.set_playing(True)
    print(f"play: {url_of(server)} ({session.duration_s:.1f} s, "
          f"{len(session.telemetry)} telemetry frames, {len(session.events)} events)", flush=True)
    try:
        wait_until_interrupted()
    finally:
        app.close()
        server.stop()
    return 0
