"""``limbero console``: the robot live, the scored map, and a click-to-step workflow."""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import numpy.typing as npt
import viser

from app import protocol

from ._faults_panel import FaultsPanel
from ._footholds import FootholdMarks
from ._limbs_panel import LimbsPanel
from ._picking import nearest_point
from ._plots_panel import PlotsPanel
from ._robot_link import RobotLink
from ._robot_view import RobotView
from ._teleop_panel import TeleopPanel, wall_axes
from ._terrain_map import TerrainMap, surface_normal_at
from ._terrain_panel import TerrainPanel

logger = logging.getLogger(__name__)

SCENE_RATE_HZ = 10.0
COMMAND_WORDS: dict[str, str] = {
    "set_foothold": "step", "preview_foothold": "foothold preview", "jog_limb": "jog",
    "move_base": "base move", "grip": "grip", "release": "release", "stop": "stop",
    "torque_off": "torque off", "torque_on": "torque on", "reboot_joint": "reboot",
    "select_swing_limb": "swing limb selection", "take_control": "take control",
}


def preview_markdown(preview: protocol.FootholdPreview, local_score: float | None) -> str:
    """The preview in words: reach, graspability, stability and torque margins, verdict."""
    x, y, z = preview.point_world_m
    lines = [f"**Foothold for {preview.limb}** at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m", ""]
    lines.append(f"- reachable: {'yes' if preview.reachable else '**no**'}")
    score = preview.graspability_score if preview.graspability_score is not None else local_score
    if score is not None:
        grasp = "" if preview.graspable is None else (
            " (graspable)" if preview.graspable else " (**not graspable**)")
        lines.append(f"- graspability: {score:.0f} %{grasp}")
    if preview.stability_margin_m is not None:
        lines.append(f"- predicted stability margin: {preview.stability_margin_m * 1000:.0f} mm")
    if preview.min_torque_margin_nm is not None:
        margins = preview.torque_margins_nm or {}
        worst = f" ({min(margins, key=margins.__getitem__)})" if margins else ""
        lines.append(
            f"- smallest joint torque margin: {preview.min_torque_margin_nm:.2f} N·m{worst}"
        )
    lines.append("")
    if preview.feasible:
        lines.append("**FEASIBLE**: press *Confirm step* to move")
    else:
        lines.append(f"**NOT FEASIBLE**: {preview.message or preview.code or 'refused'}")
    return "\n".join(lines)


class TeleopApp:
    """Wires the panels to the robot link: GUI → commands, server messages → GUI/scene."""

    def __init__(self, server: viser.ViserServer, link: RobotLink, *,
                 urdf_text: str | None, terrain: TerrainMap | None) -> None:
        self.server = server
        self.link = link
        server.gui.configure_theme(control_width="large", dark_mode=False)
        server.scene.set_up_direction("+z")
        self.status = server.gui.add_markdown("connecting to the robot…", order=-99)
        self.take_control = server.gui.add_button("Take control", visible=False, order=-98)
        self.take_control.on_click(self._on_take_control)
        self.teleop = TeleopPanel(
            server, link.send, link.next_id, on_confirm=self.confirm_step,
            on_cancel=self.cancel_step, on_cluster=self.pick_cluster,
            on_select=self._on_select, on_step_up=self.pick_up_slope,
        )
        with self.teleop.tabs.add_tab("Limbs", viser.Icon.LIST):
            self.limbs = LimbsPanel(server)
        with self.teleop.tabs.add_tab("Faults", viser.Icon.ALERT_TRIANGLE):
            self.faults = FaultsPanel(server, on_reboot=self.reboot)
        with self.teleop.tabs.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots = PlotsPanel(server)
        with self.teleop.tabs.add_tab("Map", viser.Icon.MAP):
            self.terrain = TerrainPanel(server)
        self.robot = RobotView(server, urdf_text)
        self.footholds = FootholdMarks(server)
        self._lock = threading.Lock()
        self._target: tuple[str, npt.NDArray[np.float64], npt.NDArray[np.float64]] | None = None
        self._preview_id: str | None = None
        self._preview_ok = False
        self._steps: dict[str, tuple[str, tuple[float, float, float]]] = {}
        self._active_step: tuple[int, str, npt.NDArray[np.float64]] | None = None
        self._active_since = 0.0
        self._active_moved = False
        self.latest: protocol.Telemetry | None = None
        self._telemetry_event = threading.Event()
        self._closing = threading.Event()
        self._framed = False
        self._was_controller = False
        self.preview_shown = threading.Event()
        if terrain is not None:
            self.set_terrain(terrain)
        link.listeners.telemetry.append(self._on_telemetry)
        link.listeners.ack.append(self._on_ack)
        link.listeners.preview.append(self._on_preview)
        link.listeners.lease.append(self._on_lease)
        link.listeners.status.append(self._on_status)
        server.scene.on_click()(self._on_scene_click)
        self._renderer = threading.Thread(target=self._render_loop, name="telemetry-render",
                                          daemon=True)
        self._renderer.start()

    # ------------------------------------------------------------------ terrain
    def set_terrain(self, terrain: TerrainMap) -> None:
        """Draw the scored map and list its clusters for the deterministic pick path."""
        first = self.terrain.terrain is None
        self.terrain.show(terrain)
        if first:
            self.terrain.frame_camera()
            for client in self.server.get_clients().values():
                self.terrain.frame_camera(None, client)
            self._framed = True
        labels = []
        for i, c in enumerate(terrain.clusters):
            score, _, _ = terrain.score_at(c)
            labels.append(f"#{i + 1} ({c[0]:+.2f}, {c[1]:+.2f}, {c[2]:+.2f}) {score:.0f} %")
        self.teleop.set_clusters(tuple(labels))

    # ------------------------------------------------------------------ foothold flow
    def _wall_normal(self) -> npt.NDArray[np.float64]:
        with self._lock:
            pose = self.teleop.t_world_base
        return wall_axes(pose)["away"]

    def request_preview(self, point_world: npt.ArrayLike) -> str | None:
        """Ask the server what a step of the swing limb to ``point_world`` would do."""
        terrain = self.terrain.terrain
        point = np.asarray(point_world, dtype=np.float64).reshape(3)
        if terrain is None:
            return None
        normal = surface_normal_at(terrain.scan_points, point, radius_m=0.02,
                                   toward=self._wall_normal())
        limb = self.teleop.selected_limb
        message_id = self.link.next_id()
        with self._lock:
            self._target = (limb, point, normal)
            self._preview_id = message_id
            self._preview_ok = False
        self.preview_shown.clear()
        self.teleop.confirm.disabled = True
        self.teleop.cancel.disabled = False
        self.teleop.preview.content = f"_checking the foothold for {limb}…_"
        self.footholds.show_target(point, "pending")
        self.link.send(protocol.PreviewFoothold(
            id=message_id, limb=limb,  # type: ignore[arg-type]
            point_world_m=tuple(float(c) for c in point),  # type: ignore[arg-type]
            normal_world=tuple(float(c) for c in normal),  # type: ignore[arg-type]
        ))
        return message_id

    def pick_cluster(self, index: int) -> None:
        """Preview the scan point nearest graspable cluster ``index``."""
        terrain = self.terrain.terrain
        if terrain is None or not 0 <= index < len(terrain.clusters):
            return
        i = nearest_point(terrain.scan_points, terrain.clusters[index])
        self.request_preview(terrain.scan_points[i])

    def pick_up_slope(self, distance_m: float) -> None:
        """Preview the scan point ``distance_m`` up-slope of the swing limb's foot."""
        terrain, telemetry = self.terrain.terrain, self.latest
        limb = self.teleop.selected_limb
        foot = None
        if telemetry is not None:
            foot = next((t.foot_world_m for t in telemetry.limbs if t.limb == limb), None)
        if terrain is None or foot is None:
            self._notify("No foothold", f"{limb}'s foot position or the map is not known yet.",
                         "yellow")
            return
        with self._lock:
            pose = self.teleop.t_world_base
        target = np.asarray(foot) + wall_axes(pose)["up-slope"] * distance_m
        self.request_preview(terrain.scan_points[nearest_point(terrain.scan_points, target)])

    def confirm_step(self) -> None:
        """Send the previewed step (only a feasible preview of the current target)."""
        with self._lock:
            target, ok = self._target, self._preview_ok
        if target is None or not ok:
            self._notify("Nothing to confirm", "Pick a foothold and wait for a feasible preview.",
                         "yellow")
            return
        limb, point, normal = target
        message_id = self.link.next_id()
        p = (float(point[0]), float(point[1]), float(point[2]))
        with self._lock:
            self._steps[message_id] = (limb, p)
            self._preview_ok = False
        self.teleop.confirm.disabled = True
        self.link.send(protocol.SetFoothold(
            id=message_id, limb=limb, point_world_m=p,  # type: ignore[arg-type]
            normal_world=tuple(float(c) for c in normal),  # type: ignore[arg-type]
        ))

    def cancel_step(self) -> None:
        """Forget the target."""
        with self._lock:
            self._target, self._preview_id, self._preview_ok = None, None, False
        self.teleop.confirm.disabled = True
        self.teleop.cancel.disabled = True
        self.teleop.preview.content = "_no foothold picked_"
        self.footholds.clear_target()

    def reboot(self, joint: str) -> None:
        """Ask the server to reboot ``joint`` (it checks the load is carried)."""
        self.link.send(protocol.RebootJoint(id=self.link.next_id(), joint=joint))  # type: ignore[arg-type]

    # ------------------------------------------------------------------ viser callbacks
    def _on_scene_click(self, event: viser.SceneClickEvent) -> None:
        point = self.terrain.pick(event.ray_origin, event.ray_direction)
        if point is None:
            event.client.add_notification("Missed the terrain", "Click on the map's points.",
                                          auto_close_seconds=3.0)
            return
        self.request_preview(point)

    def _on_select(self, _limb: str) -> None:
        self.cancel_step()

    def _on_take_control(self, _event: viser.GuiEvent) -> None:
        if self.link.token is None:
            self._notify("No token", "Start the console with --token to take control.", "red")
            return
        self.link.send(protocol.TakeControl(id=self.link.next_id(), token=self.link.token))

    # ------------------------------------------------------------------ link callbacks
    def _notify(self, title: str, body: str, color: str = "red") -> None:
        for client in self.server.get_clients().values():
            client.add_notification(title, body, color=color,  # type: ignore[call-overload]
                                    auto_close_seconds=8.0)

    def _on_status(self, text: str) -> None:
        self.status.content = f"robot link: {text}"

    def _on_lease(self, lease: protocol.LeaseState) -> None:
        lost = self._was_controller and lease.role != "controller" and not lease.controlled
        self._was_controller = lease.role == "controller"
        if lost and self.link.token is not None:
            # The robot has already stopped (freeze and hold); take the free lease back so
            # the operator can go on, and say what happened.
            self._notify("Link hiccup: the robot stopped",
                         f"{lease.reason or 'control was lost'}; taking control back.", "yellow")
            self.link.send(protocol.TakeControl(id=self.link.next_id(), token=self.link.token))
        role = "**You control the robot.**" if lease.role == "controller" else (
            "Observing" + (" (someone else controls)" if lease.controlled else ""))
        self.status.content = role + (f"  \n{lease.reason}" if lease.reason else "")
        self.take_control.visible = lease.role != "controller"

    def _on_ack(self, ack: protocol.Ack, kind: str | None) -> None:
        with self._lock:
            step = self._steps.pop(ack.id, None) if ack.id else None
            is_preview = ack.id is not None and ack.id == self._preview_id
        if ack.accepted:
            if step is not None:
                record = self.footholds.add_step(*step)
                self.footholds.clear_target()
                with self._lock:
                    self._active_step = (record.number, record.limb,
                                         np.asarray(record.point_world_m))
                    self._active_since, self._active_moved = time.monotonic(), False
                self.teleop.preview.content = (
                    f"step {record.number}: {record.limb} moving to the foothold")
            elif kind == "stop":
                self._notify("Stopped", "Motion frozen; grippers stay closed, torque stays on.",
                             "blue")
            return
        if kind == "heartbeat":
            logger.info("heartbeat refused: %s", ack.message)
            return
        what = COMMAND_WORDS.get(kind or "", kind or "command")
        self._notify(f"Refused: {what}", ack.message or f"the server said {ack.code}")
        if is_preview:
            self.teleop.preview.content = f"**PREVIEW REFUSED**: {ack.message}"
            self.preview_shown.set()

    def _on_preview(self, preview: protocol.FootholdPreview) -> None:
        with self._lock:
            if preview.id != self._preview_id:
                return
            self._preview_ok = preview.feasible
        terrain = self.terrain.terrain
        local = terrain.score_at(preview.point_world_m)[0] if terrain is not None else None
        self.teleop.preview.content = preview_markdown(preview, local)
        self.footholds.show_target(preview.point_world_m, "ok" if preview.feasible else "bad")
        self.teleop.confirm.disabled = not preview.feasible
        self.preview_shown.set()

    def _on_telemetry(self, telemetry: protocol.Telemetry) -> None:
        """On the link's loop: keep it cheap (the heartbeat shares that loop)."""
        pose = None if telemetry.T_world_base is None else np.asarray(telemetry.T_world_base)
        with self._lock:
            self.latest = telemetry
            self.teleop.t_world_base = pose
        self.plots.add(telemetry)
        self._telemetry_event.set()

    def _render_loop(self) -> None:
        """Draw the newest snapshot at most :data:`SCENE_RATE_HZ` times a second."""
        while not self._closing.is_set():
            if not self._telemetry_event.wait(0.2):
                continue
            self._telemetry_event.clear()
            with self._lock:
                telemetry = self.latest
            if telemetry is None:
                continue
            try:
                self._render(telemetry)
            except Exception:
                logger.exception("drawing telemetry %d failed", telemetry.seq)
            self._closing.wait(1.0 / SCENE_RATE_HZ)

    def _render(self, telemetry: protocol.Telemetry) -> None:
        self.robot.update(telemetry)
        self.limbs.update(telemetry)
        self.faults.update(telemetry.faults)
        self.plots.refresh()
        if telemetry.swing_limb is not None:
            self.teleop.set_selected(telemetry.swing_limb)
        self._show_reach(telemetry)
        self.footholds.mark_initial({
            limb.limb: limb.foot_world_m for limb in telemetry.limbs
            if limb.foot_world_m is not None and limb.grip in ("gripped", "verified")
        })
        if not self._framed and self.terrain.terrain is None and telemetry.T_world_base:
            self.terrain.look_at_base(telemetry.T_world_base)
            self._framed = True

    def _show_reach(self, telemetry: protocol.Telemetry) -> None:
        """'N mm to go' for the step in progress, then 'reached' (the operator watches)."""
        with self._lock:
            active = self._active_step
        if active is None:
            return
        number, limb, point = active
        foot = next((t.foot_world_m for t in telemetry.limbs if t.limb == limb), None)
        if foot is None:
            return
        dist_mm = float(np.linalg.norm(np.asarray(foot) - point)) * 1000.0
        moving = telemetry.primitive is not None and telemetry.primitive.limb == limb
        if moving:
            self._active_moved = True
        elif not self._active_moved and time.monotonic() - self._active_since < 2.0:
            return  # the swing has not started yet
        if not moving and dist_mm < 15.0:
            self.teleop.preview.content = (
                f"step {number}: **{limb} reached the foothold** ({dist_mm:.0f} mm off); "
                "press *Grip*")
            with self._lock:
                self._active_step = None
        elif moving:
            p = telemetry.primitive
            progress = f", {p.name} {p.progress * 100:.0f} %" if p is not None else ""
            self.teleop.preview.content = (
                f"step {number}: {limb} moving, {dist_mm:.0f} mm to go{progress}")
        else:
            self.teleop.preview.content = (
                f"step {number}: {limb} stopped {dist_mm:.0f} mm from the foothold")
            with self._lock:
                self._active_step = None

    def close(self) -> None:
        """Stop the panels' threads (the link and the viser server are the caller's)."""
        self._closing.set()
        self._renderer.join(timeout=2.0)
        self.teleop.close()
