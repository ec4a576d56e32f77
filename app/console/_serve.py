"""Start a viser server the way every console mode needs it: 127.0.0.1, a chosen port."""

from __future__ import annotations

import contextlib
import io
import logging
import signal
import threading
import time

import viser

logger = logging.getLogger(__name__)


def start_viser(port: int) -> viser.ViserServer:
    """A viser server bound to 127.0.0.1 only (viser's default binds every interface).

    viser prints a banner with its own URLs; our commands print the one URL to open, so the
    banner is swallowed.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    logger.info("viser on http://127.0.0.1:%d", server.get_port())
    return server


def url_of(server: viser.ViserServer) -> str:
    """The one URL to open."""
    return f"http://127.0.0.1:{server.get_port()}"


def wait_until_interrupted(stop: threading.Event | None = None) -> None:
    """Block the CLI's main thread until Ctrl+C, SIGTERM (or ``stop`` is set), so the
    caller's cleanup runs either way (the demo must stop its server child)."""
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda _sig, _frame: stop.set())
    try:
        while not stop.is_set():
            time.sleep(0.2)
    except KeyboardInterrupt:
        logger.info("interrupted")
