"""Start a viser server the way every console mode needs it: 127.0.0.1, a chosen port."""

from __future__ import annotations

import contextlib
import io
import logging
import signal
import threading
import time

import viser

from ._auth import ConsoleAuth, guarded_viser

logger = logging.getLogger(__name__)


def start_viser(port: int, auth: ConsoleAuth | None = None) -> viser.ViserServer:
    """A viser server bound to 127.0.0.1 only (viser's default binds every interface), lit
    plainly.

    viser prints a banner with its own URLs; our commands print the one URL to open, so the
    banner is swallowed. viser's default lighting is an HDR environment map plus shadow-casting
    lights: on a field laptop without a usable GPU (software WebGL) the environment map's
    prefiltering alone blocks the page for ~4.5 s before the first click can land, and shadows
    double every frame. Primitive robot links and a point cloud need neither, so the console
    uses the default lights without shadows and a hemisphere fill light instead.
    """
    if auth is not None:  # the teleoperation console: login, Host and Origin (see _auth.py)
        server = guarded_viser(port, auth)
    else:
        with contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    server.scene.configure_environment_map(None)
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
    server.scene.add_light_hemisphere("/lights/fill", sky_color=(255, 255, 255),
                                      ground_color=(120, 110, 100), intensity=1.2)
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
