"""Offline inspection: one scan, scored live with adjustable knobs, read by clicking."""

from __future__ import annotations

import logging
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

import graspability

from ._scoring import GRIPPER_PRESETS, ScoringKnobs, score_cloud
from ._terrain_map import TerrainMap
from ._terrain_panel import TerrainPanel

logger = logging.getLogger(__name__)


class ScoringPanel:
    """Gripper, voxel size and thresholds; a change rescores in a worker thread.

    Only the newest request's result is drawn: a slow rescore that a newer one overtook is
    dropped, so the map always matches the knobs on screen.
    """

    def __init__(self, server: viser.ViserServer, app: InspectApp, knobs: ScoringKnobs) -> None:
        self._app = app
        with server.gui.add_folder("Scoring", order=1):
            self.gripper = server.gui.add_dropdown(
                "Gripper", GRIPPER_PRESETS, initial_value=knobs.gripper
            )
            self.voxel_mm = server.gui.add_number(
                "Voxel size (mm)", knobs.voxel_size_m * 1000, min=0.5, max=50.0, step=0.5
            )
            self.z_threshold_mm = server.gui.add_number(
                "Z-threshold (mm)", knobs.z_threshold_m * 1000, min=0.0, max=100.0, step=1.0
            )
            self.threshold = server.gui.add_slider(
                "Graspable ≥ (%)", min=0, max=100, step=1,
                initial_value=knobs.graspability_threshold_percent,
            )
            self.status = server.gui.add_markdown("_not scored yet_")
        for handle in (self.gripper, self.voxel_mm, self.z_threshold_mm, self.threshold):
            handle.on_update(self._on_change)

    def knobs(self) -> ScoringKnobs:
        """The knobs as shown (raises ``ValueError`` naming a bad value)."""
        return ScoringKnobs(
            gripper=str(self.gripper.value),
            voxel_size_m=float(self.voxel_mm.value) / 1000.0,
            z_threshold_m=float(self.z_threshold_mm.value) / 1000.0,
            graspability_threshold_percent=float(self.threshold.value),
        )

    def _on_change(self, event: viser.GuiEvent) -> None:
        try:
            knobs = self.knobs()
        except ValueError as exc:
            self.status.content = f"**Not rescored:** {exc}"
            if event.client is not None:
                event.client.add_notification("Bad setting", str(exc), color="red",
                                              auto_close_seconds=6.0)
            return
        self._app.rescore(knobs)


class PickPanel:
    """The clicked point: coordinates and score, marked in the scene."""

    def __init__(self, server: viser.ViserServer) -> None:
        self._server = server
        with server.gui.add_folder("Clicked point", order=2):
            self.readout = server.gui.add_markdown("_click the terrain to read its score_")

    def show(self, point: npt.NDArray[np.float64], terrain: TerrainMap) -> str:
        score, graspable, dist = terrain.score_at(point)
        text = (
            f"x {point[0]:+.3f} m, y {point[1]:+.3f} m, z {point[2]:+.3f} m  \n"
            f"**score {score:.0f} %** ({'graspable' if graspable else 'not graspable'}; "
            f"nearest candidate {dist * 1000:.1f} mm away)"
        )
        self.readout.content = text
        self._server.scene.add_icosphere(
            "/terrain/picked", radius=max(0.004, 2 * terrain.voxel_size_m),
            color=(0, 220, 255), position=tuple(point),
        )
        return text


class ExportPanel:
    """Write the current map as .npz or .ply (on disk, and as a browser download)."""

    def __init__(self, server: viser.ViserServer, app: InspectApp, default_stem: Path) -> None:
        self._app = app
        with server.gui.add_folder("Export", order=3):
            self.path = server.gui.add_text("File (no extension)", str(default_stem))
            self.npz = server.gui.add_button("Export .npz")
            self.ply = server.gui.add_button("Export .ply")
            self.status = server.gui.add_markdown("")
        self.npz.on_click(lambda event: self._export(event, ".npz"))
        self.ply.on_click(lambda event: self._export(event, ".ply"))

    def _export(self, event: viser.GuiEvent, suffix: str) -> None:
        try:
            path = self._app.export(Path(self.path.value).with_suffix(suffix))
        except (OSError, ValueError, AttributeError) as exc:
            logger.warning("export failed: %s", exc)
            self.status.content = f"**Export failed:** {exc}"
            return
        self.status.content = f"wrote `{path}`"
        if event.client is not None:
            event.client.send_file_download(path.name, path.read_bytes())


class InspectApp:
    """The ``limbero inspect`` console: terrain panel + scoring, picking and export panels."""

    def __init__(
        self,
        server: viser.ViserServer,
        scan_points: npt.NDArray[np.floating],
        *,
        label: str,
        knobs: ScoringKnobs | None = None,
        export_stem: Path | None = None,
        viewpoint_m: npt.ArrayLike | None = None,
    ) -> None:
        self.server = server
        self.scan_points = np.asarray(scan_points, dtype=np.float32)
        self.label = label
        self.viewpoint_m = None if viewpoint_m is None else np.asarray(viewpoint_m, float)
        knobs = knobs or ScoringKnobs()
        server.gui.configure_theme(control_width="large", dark_mode=False)
        server.scene.set_up_direction("+z")
        server.gui.add_markdown(f"## Inspect: {label}", order=0)
        self.terrain = TerrainPanel(
            server, graspable_threshold=knobs.graspability_threshold_percent
        )
        self.scoring = ScoringPanel(server, self, knobs)
        self.picks = PickPanel(server)
        self.exports = ExportPanel(server, self, export_stem or Path.cwd() / "terrain_map")
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rescore")
        self._lock = threading.Lock()
        self._generation = 0
        self._scored: Any = None
        self.scored_event = threading.Event()
        server.scene.on_click()(self._on_click)
        self.terrain.frame_camera(self.scan_points)

    def rescore(self, knobs: ScoringKnobs) -> Future[None]:
        """Queue a rescore with ``knobs``; returns its future (a stale result is dropped)."""
        with self._lock:
            self._generation += 1
            generation = self._generation
        self.scoring.status.content = "_scoring…_"
        return self._executor.submit(self._rescore, generation, knobs)

    def _rescore(self, generation: int, knobs: ScoringKnobs) -> None:
        try:
            terrain, scored = score_cloud(self.scan_points, knobs, label=self.label,
                                          viewpoint_m=self.viewpoint_m)
        except ValueError as exc:
            logger.warning("rescoring failed: %s", exc)
            self.scoring.status.content = f"**Scoring failed:** {exc}"
            return
        with self._lock:
            if generation != self._generation:
                logger.info("dropping stale rescore %d", generation)
                return
            self._scored = scored
        self.terrain.show(terrain, graspable_threshold=knobs.graspability_threshold_percent)
        seconds = getattr(scored, "seconds", {}) or {}
        total = seconds.get("total", sum(seconds.values()) if seconds else float("nan"))
        self.scoring.status.content = (
            f"scored with **{knobs.gripper}**, {knobs.voxel_size_m * 1000:g} mm in {total:.2f} s"
        )
        self.scored_event.set()

    def export(self, path: Path) -> Path:
        """Save the current map to ``path`` (.npz or .ply); raises if nothing is scored yet."""
        with self._lock:
            scored = self._scored
        if scored is None:
            raise ValueError("nothing scored yet")
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".npz":
            graspability.save_npz(scored, path)
        elif path.suffix == ".ply":
            graspability.save_ply(scored, path)
        else:
            raise ValueError(f"export to .npz or .ply, not {path.suffix!r}")
        logger.info("exported %s", path)
        return path

    def _on_click(self, event: viser.SceneClickEvent) -> None:
        point = self.terrain.pick(event.ray_origin, event.ray_direction)
        terrain = self.terrain.terrain
        if point is None or terrain is None:
            self.picks.readout.content = "_missed the terrain: click on a point_"
            return
        self.picks.show(point, terrain)

    def close(self) -> None:
        """Stop the worker (the viser server is the caller's)."""
        self._executor.shutdown(wait=False, cancel_futures=True)
