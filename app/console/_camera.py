"""A camera that serves climbing: above and behind the robot, looking down the wall.

The camera sits out of the wall and up-slope of what it looks at, so the terrain up-slope of
each foot (where the next foothold is) lies between the camera and the foot and is not hidden
under that limb's own gripper and leg (in the old view, from down-slope, it was). It follows
the robot: when the base moves, every camera moves by the same displacement, keeping the
angle the operator chose. Three one-click views: climbing (the robot), overview (the whole
map) and the swing limb's foot.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping

import numpy as np
import numpy.typing as npt
import viser

logger = logging.getLogger(__name__)

__all__ = ["FOLLOW_STEP_M", "CameraRig", "above_behind"]

FOLLOW_STEP_M = 0.005
"""The cameras follow the base once it has moved this far [m] (no redraw for noise)."""
VIEWS = ("Robot", "Overview", "Swing foot")


def above_behind(
    target_world: npt.ArrayLike, axes: Mapping[str, npt.NDArray[np.float64]], distance_m: float,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(camera position, look-at) [m, W]: ``distance_m`` from ``target_world``, mostly out of
    the wall (``axes['away']``) and up-slope (``axes['up-slope']``), looking a little
    up-slope of the target (where the next footholds are)."""
    target = np.asarray(target_world, dtype=np.float64).reshape(3)
    away = np.asarray(axes["away"], dtype=np.float64)
    up = np.asarray(axes["up-slope"], dtype=np.float64)
    offset = away * 0.8 + up * 0.6
    offset = offset / np.linalg.norm(offset) * distance_m
    look_at = target + up * 0.05 * distance_m / 0.8
    return look_at + offset, look_at


class CameraRig:
    """Owns the view buttons and the follow checkbox; ``update_base`` moves the cameras
    with the robot. ``overview`` frames the map (the terrain panel does it)."""

    def __init__(
        self, server: viser.ViserServer, *, order: float,
        overview: Callable[[], None],
        swing_foot: Callable[[], npt.ArrayLike | None],
        axes: Callable[[], Mapping[str, npt.NDArray[np.float64]]],
    ) -> None:
        self._server = server
        self._overview = overview
        self._swing_foot = swing_foot
        self._axes = axes
        self._lock = threading.Lock()
        self._base: npt.NDArray[np.float64] | None = None
        self._placed = False
        gui = server.gui
        self.views = gui.add_button_group("View", VIEWS, order=order)
        self.views.on_click(lambda event: self.show(str(event.target.value)))
        self.follow = gui.add_checkbox("Camera follows the robot", True, order=order + 0.01)

    def show(self, view: str) -> None:
        """Put every camera (and the initial one) on ``view`` (one of :data:`VIEWS`)."""
        if view == "Overview":
            self._overview()
            return
        with self._lock:
            base = self._base
        if view == "Swing foot":
            foot = self._swing_foot()
            if foot is not None:
                self._place(*above_behind(foot, self._axes(), 0.45))
            return
        if base is not None:
            self._place(*above_behind(base, self._axes(), 0.9))

    def _place(self, position: npt.NDArray[np.float64], look_at: npt.NDArray[np.float64],
               clients: bool = True) -> None:
        self._server.initial_camera.position = position
        self._server.initial_camera.look_at = look_at
        self._server.initial_camera.up = (0.0, 0.0, 1.0)
        if not clients:
            return
        for client in self._server.get_clients().values():
            with client.atomic():
                client.camera.position = position
                client.camera.look_at = look_at
                client.camera.up_direction = (0.0, 0.0, 1.0)

    def update_base(self, base_world: npt.ArrayLike) -> None:
        """The base is at ``base_world`` [m, W]: the first time, the climbing view; then, if
        following, every camera moves by the base's displacement."""
        base = np.asarray(base_world, dtype=np.float64).reshape(3)
        with self._lock:
            previous, placed = self._base, self._placed
            if previous is not None and np.linalg.norm(base - previous) < FOLLOW_STEP_M:
                return
            self._base, self._placed = base, True
        if not placed:
            self._place(*above_behind(base, self._axes(), 0.9))
            return
        if previous is None or not self.follow.value:
            return
        delta = base - previous
        self._server.initial_camera.position = np.asarray(
            self._server.initial_camera.position) + delta
        self._server.initial_camera.look_at = np.asarray(
            self._server.initial_camera.look_at) + delta
        for client in self._server.get_clients().values():
            with client.atomic():
                client.camera.position = np.asarray(client.camera.position) + delta
                client.camera.look_at = np.asarray(client.camera.look_at) + delta

    @property
    def placed(self) -> bool:
        """Whether the climbing view was set (on the first base pose)."""
        with self._lock:
            return self._placed
