"""Footholds on the map: the target under preview and the numbered step history (fig. 7)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import viser

logger = logging.getLogger(__name__)

TARGET_PENDING_RGB = (200, 200, 200)
TARGET_OK_RGB = (0, 200, 80)
TARGET_BAD_RGB = (230, 30, 30)


@dataclass(frozen=True)
class StepRecord:
    """One commanded step: number, limb, foothold (m, W)."""

    number: int
    limb: str
    point_world_m: tuple[float, float, float]


class FootholdMarks:
    """Owns ``/footholds/target``, ``/footholds/step_<n>`` and ``/footholds/initial_<limb>``."""

    def __init__(self, server: viser.ViserServer) -> None:
        self._server = server
        self.steps: list[StepRecord] = []
        self._initial_done = False

    def show_target(self, point: npt.ArrayLike, state: str, *,
                    graspable: bool | None = None) -> None:
        """Mark the foothold under preview; ``state`` is 'pending', 'ok' or 'bad'; the label
        says graspable or NOT graspable as loudly as feasible."""
        color = {"pending": TARGET_PENDING_RGB, "ok": TARGET_OK_RGB}.get(state, TARGET_BAD_RGB)
        p = np.asarray(point, dtype=np.float64).reshape(3)
        word = {"pending": "checking…", "ok": "feasible"}.get(state, "NOT feasible")
        if graspable is not None and state != "pending":
            word += " · graspable" if graspable else " · NOT GRASPABLE"
        with self._server.atomic():
            self._server.scene.add_icosphere("/footholds/target", radius=0.01, color=color,
                                             position=p)
            # Labels draw over geometry, so the target stays visible under a lifted foot.
            self._server.scene.add_label("/footholds/target/label", f"target: {word}",
                                         position=(0.0, 0.0, 0.02))

    def clear_target(self) -> None:
        """Remove the preview marker (after confirm or cancel)."""
        self._server.scene.remove_by_name("/footholds/target")

    def mark_initial(self, feet: dict[str, tuple[float, float, float]]) -> None:
        """Black dots where the feet first gripped (once per session), as in the paper."""
        if self._initial_done or not feet:
            return
        self._initial_done = True
        for limb, p in feet.items():
            self._server.scene.add_icosphere(f"/footholds/initial_{limb}", radius=0.006,
                                             color=(10, 10, 10), position=p)

    def add_step(self, limb: str, point_world_m: npt.ArrayLike) -> StepRecord:
        """Number and draw a new step (dot + label with the step number)."""
        p = np.asarray(point_world_m, dtype=np.float64).reshape(3)
        record = StepRecord(len(self.steps) + 1, limb, (float(p[0]), float(p[1]), float(p[2])))
        self.steps.append(record)
        name = f"/footholds/step_{record.number}"
        with self._server.atomic():
            self._server.scene.add_icosphere(name, radius=0.006, color=(255, 255, 255),
                                             position=p)
            self._server.scene.add_label(f"{name}/label", str(record.number),
                                         position=(0.0, 0.0, 0.015))
        return record

    def reset(self) -> None:
        """Remove the history (playback seeks backwards)."""
        for record in self.steps:
            self._server.scene.remove_by_name(f"/footholds/step_{record.number}")
        self.steps.clear()
