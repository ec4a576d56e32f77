"""The terrain in the scene: the scan, its colour-scored candidates, clusters and a legend."""

from __future__ import annotations

import logging
import threading

import numpy as np
import numpy.typing as npt
import viser

from ._cluster_choices import cluster_point
from ._colormap import GRASPABLE_RGB, legend_html, score_colors
from ._downsample import display_indices
from ._picking import pick_point_along_ray
from ._terrain_map import TerrainMap

logger = logging.getLogger(__name__)

SCAN_RGB: tuple[int, int, int] = (125, 125, 125)


def view_direction(points: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
    """Unit normal (3,) of the cloud's best-fit plane, pointing up-ish (+z side): the camera
    looks at a wall from outside."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 3:
        return np.array([0.0, 0.0, 1.0])
    sample = pts[:: max(1, len(pts) // 20_000)]
    _, _, vt = np.linalg.svd(sample - sample.mean(axis=0), full_matrices=False)
    normal = vt[-1]
    if normal[2] < 0.0 or (abs(normal[2]) < 1e-9 and normal[1] < 0.0):
        normal = -normal
    return normal / np.linalg.norm(normal)


class TerrainPanel:
    """Owns ``/terrain/...`` and the legend; ``pick`` turns a click ray into a scan point.

    Scores arrive as percent; point sizes are metres; positions go out as float32 (mm
    precision near the origin, where W's terrain lives).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        max_display_points: int = 120_000,
        graspable_threshold: float | None = None,
        order: float = 0.5,
    ) -> None:
        self._server = server
        self._max_display_points = max_display_points
        self._lock = threading.Lock()
        self._map: TerrainMap | None = None
        self._pick_points = np.zeros((0, 3), dtype=np.float32)
        self._markers = np.zeros((0, 3), dtype=np.float64)
        self._marker_radius_m = 0.006
        self.legend = server.gui.add_html(
            legend_html(graspable_threshold=graspable_threshold), order=order
        )
        self.summary = server.gui.add_markdown("_no terrain loaded_", order=order + 0.1)
        self.show_scan = server.gui.add_checkbox("Show raw scan", True, order=order + 0.2)
        self.show_scan.on_update(self._on_show_scan)
        self._scan_handle: viser.PointCloudHandle | None = None

    @property
    def terrain(self) -> TerrainMap | None:
        """The map on screen (None before the first ``show``)."""
        with self._lock:
            return self._map

    def show(self, terrain: TerrainMap, *, graspable_threshold: float | None = None) -> None:
        """Replace what is drawn by ``terrain`` (one atomic scene update)."""
        # A map whose scan is its candidates (the server's map) is drawn once, not twice.
        has_scan = terrain.scan_points is not terrain.points
        scan = (terrain.scan_points[display_indices(terrain.scan_points,
                                                    self._max_display_points // 2)]
                if has_scan else np.zeros((0, 3), np.float32))
        cand_idx = display_indices(
            terrain.points, self._max_display_points, keep=terrain.graspable
        )
        cand = terrain.points[cand_idx]
        colors = score_colors(terrain.score_percent[cand_idx])
        size_m = float(max(terrain.voxel_size_m, 0.001))
        pick = np.concatenate([scan, cand]).astype(np.float32)
        # Each marker is drawn at the graspable point it stands for: a click on it takes it.
        markers = np.array([cluster_point(terrain, i) for i in range(len(terrain.clusters))],
                           dtype=np.float64).reshape(-1, 3)
        marker_size = max(0.012, 5 * size_m)
        with self._server.atomic():
            if has_scan:
                self._scan_handle = self._server.scene.add_point_cloud(
                    "/terrain/scan", scan, SCAN_RGB, point_size=size_m * 0.8,
                    precision="float32", point_shape="circle", point_shading="flat",
                    visible=self.show_scan.value,
                )
            else:
                self._server.scene.remove_by_name("/terrain/scan")
                self._scan_handle = None
            self._server.scene.add_point_cloud(
                "/terrain/score", cand, colors, point_size=size_m * 1.4,
                precision="float32", point_shape="circle", point_shading="flat",
            )
            self._server.scene.add_point_cloud(
                "/terrain/clusters", markers.astype(np.float32), GRASPABLE_RGB,
                point_size=marker_size, precision="float32", point_shape="diamond",
                point_shading="flat",
            )
        if graspable_threshold is not None:
            self.legend.content = legend_html(graspable_threshold=graspable_threshold)
        n_grasp = int(terrain.graspable.sum())
        self.summary.content = (
            f"**{terrain.label or 'terrain'}**: {len(terrain.scan_points):,} scan points, "
            f"{len(terrain.points):,} candidates, {n_grasp:,} graspable, "
            f"{len(terrain.clusters)} clusters (voxel {terrain.voxel_size_m * 1000:.1f} mm)"
        )
        with self._lock:
            self._map = terrain
            self._pick_points = pick
            self._markers = markers
            self._marker_radius_m = marker_size / 2.0
        logger.info("terrain shown: %d scan, %d candidates", len(scan), len(cand))

    def pick(
        self, ray_origin: npt.ArrayLike, ray_direction: npt.ArrayLike
    ) -> npt.NDArray[np.float64] | None:
        """What a click ray hits (3,) m, or None if it missed: a graspable marker (◆) the
        ray passes through wins (it is drawn over the rock, and stands for a graspable
        point); otherwise the drawn scan point nearest the camera along the ray."""
        with self._lock:
            pts, terrain = self._pick_points, self._map
            markers, marker_radius = self._markers, self._marker_radius_m
        if terrain is None:
            return None
        if len(markers):
            hit = pick_point_along_ray(markers, ray_origin, ray_direction,
                                       radius_m=marker_radius)
            if hit is not None:
                return np.asarray(markers[hit], dtype=np.float64)
        radius = max(terrain.voxel_size_m * 2.0, 0.003)
        idx = pick_point_along_ray(pts, ray_origin, ray_direction, radius_m=radius)
        return None if idx is None else pts[idx].astype(np.float64)

    @property
    def markers(self) -> npt.NDArray[np.float64]:
        """Where the graspable markers are drawn (C, 3) m: each a graspable scored point."""
        with self._lock:
            return self._markers.copy()

    def frame_camera(
        self,
        points: npt.NDArray[np.floating] | None = None,
        client: viser.ClientHandle | None = None,
    ) -> None:
        """Point the initial (or one client's) camera at ``points`` (default: the terrain on
        screen) from outside the wall."""
        if points is None:
            terrain = self.terrain
            if terrain is None:
                return
            points = terrain.scan_points
        pts = np.asarray(points, dtype=np.float64)
        if len(pts) == 0:
            return
        center = 0.5 * (pts.min(axis=0) + pts.max(axis=0)).astype(np.float64)
        extent = float(np.max(pts.max(axis=0) - pts.min(axis=0)))
        self.look_from(center, view_direction(pts), max(extent * 0.85, 0.3), client)

    def look_at_base(self, t_world_base: npt.ArrayLike) -> None:
        """Every camera (the initial one and each connected client's) 1 m out along the base's
        z axis, looking at the base (no map to frame yet)."""
        pose = np.asarray(t_world_base)
        for client in (None, *self._server.get_clients().values()):
            self.look_from(pose[:3, 3], pose[:3, 2], 1.0, client)

    def look_from(
        self,
        center: npt.ArrayLike,
        normal: npt.ArrayLike,
        distance_m: float,
        client: viser.ClientHandle | None = None,
    ) -> None:
        """Camera ``distance_m`` out along ``normal`` from ``center`` (W), tilted to look a
        little up the wall so relief shows; the initial camera, or one client's."""
        c = np.asarray(center, dtype=np.float64).reshape(3)
        n = np.asarray(normal, dtype=np.float64).reshape(3)
        n = n / np.linalg.norm(n)
        down = np.array([0.0, 0.0, -1.0]) + n * n[2]
        down = down / np.linalg.norm(down) if np.linalg.norm(down) > 1e-6 else np.zeros(3)
        position = c + (n * 0.9 + down * 0.45) * distance_m
        if client is None:
            self._server.initial_camera.position = position
            self._server.initial_camera.look_at = c
            self._server.initial_camera.up = (0.0, 0.0, 1.0)
        else:
            with client.atomic():
                client.camera.position = position
                client.camera.look_at = c
                client.camera.up_direction = (0.0, 0.0, 1.0)

    def _on_show_scan(self, _event: viser.GuiEvent) -> None:
        if self._scan_handle is not None:
            self._scan_handle.visible = self.show_scan.value
