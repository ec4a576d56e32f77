"""``limbero console``: the robot live, the scored map, and a click-to-step workflow."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from app import protocol
from graspability import WallFrame

from ._camera import CameraRig
from ._cluster_choices import UP_SLOPE_SEARCH_M, cluster_choices, cluster_point, nearest_graspable
from ._faults_panel import FaultsPanel
from ._footholds import FootholdMarks
from ._limbs_panel import LimbsPanel
from ._planner_panel import PLANNER_KINDS, PlannerPanel, planner_advice
from ._plots_panel import PlotsPanel
from ._refusals import Advice, advise, command_words
from ._robot_link import RobotLink, lower_thread_priority
from ._robot_view import RobotView
from ._status_strip import StatusStrip
from ._teleop_panel import TeleopPanel, wall_axes
from ._terrain_map import TerrainMap, surface_normal_at
from ._terrain_panel import TerrainPanel
from ._truth_overlay import TruthOverlay

logger = logging.getLogger(__name__)

SCENE_RATE_HZ = 10.0
REACHED_MM = 15.0
"""A finished swing whose foot is this close to the foothold has reached it [mm]."""
STOPPED_AFTER_S = 1.5
"""How long a seen swing must be absent from telemetry before its step is called stopped [s]
(seen in the gait cycle: one frame between two phases of a running swing read as 'stopped at
4 %', and the Resume it offered was refused: 'swing of limb_1 is running')."""
SWING_START_WAIT_S = 30.0
"""How long an accepted step may take to show its swing in telemetry (a busy host) [s]."""
HELD_STATES = frozenset({"gripped", "verified", "unverified", "slipping"})
"""Grip states of a closed gripper (the old and the #11 vocabulary)."""
QUIET_ACCEPTS = frozenset({"heartbeat", "jog_limb", "preview_foothold", "select_swing_limb"})
"""Accepted commands the strip does not announce (too frequent, or shown elsewhere)."""


def preview_markdown(preview: protocol.FootholdPreview, local_score: float | None,
                     local_graspable: bool | None = None) -> str:
    """The preview in words: a headline that says feasible *and* graspable (or not) as
    loudly, then reach, graspability, stability and torque margins."""
    x, y, z = preview.point_world_m
    score = preview.graspability_score if preview.graspability_score is not None else local_score
    graspable = preview.graspable if preview.graspable is not None else local_graspable
    grasp_head = ("GRASPABLE" if graspable else "NOT GRASPABLE") if graspable is not None \
        else "graspability unknown"
    if score is not None:
        grasp_head += f" ({score:.0f} %)"
    head = "FEASIBLE" if preview.feasible else "NOT FEASIBLE"
    lines = [f"### {head} · {grasp_head}", "",
             f"**Foothold for {preview.limb}** at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m", ""]
    lines.append(f"- reachable: {'yes' if preview.reachable else '**no**'}")
    if score is not None:
        grasp = "" if graspable is None else (
            " (graspable)" if graspable else " (**NOT graspable**)")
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
    if preview.feasible and graspable is False:
        lines.append("**FEASIBLE but NOT GRASPABLE**: the gripper may not hold here. "
                     "*Confirm step* asks once more before it moves.")
    elif preview.feasible:
        lines.append("**FEASIBLE**: press *Confirm step* to move")
    else:
        advice = advise("set_foothold", preview.code, preview.message, preview.limb)
        lines.append(f"**NOT FEASIBLE**: {advice.why}.  \n**Next:** {advice.next}")
        if preview.message:
            lines.append(f"  \n_robot: {preview.message}_")
    return "\n".join(lines)


@dataclass
class ActiveStep:
    """The step in progress, as telemetry shows it: whether its swing has been seen, how far
    it got (0..1) and what the robot last said; the line under the preview is told from it."""

    number: int
    limb: str
    point: npt.NDArray[np.float64]
    normal: npt.NDArray[np.float64]
    since_s: float
    seen_swing: bool = False
    progress: float = 0.0
    event: str = ""
    quiet_since: float | None = None
    """Since when [s, monotonic] the seen swing has been absent from telemetry."""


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
        self.strip = StatusStrip(server, order=-97, on_way_out=self.way_out)
        self.truth = TruthOverlay(server, order=-96)  # simulation only: drawn on first truth
        self._lock = threading.Lock()
        self._limb_of: dict[str, str | None] = {}
        self.teleop = TeleopPanel(
            server, self.send, link.next_id, on_confirm=self.confirm_step,
            on_cancel=self.cancel_step, on_cluster=self.pick_cluster,
            on_select=self._on_select, on_step_up=self.pick_up_slope,
        )
        self.planner = PlannerPanel(server, self.send, link.next_id,
                                    limb_now=self.teleop.limb_now,
                                    on_take=self._take_suggestion,
                                    base_world=self._base_world, order=3)
        with self.teleop.tabs.add_tab("Limbs", viser.Icon.LIST):
            self.limbs = LimbsPanel(server)
        with self.teleop.tabs.add_tab("Faults", viser.Icon.ALERT_TRIANGLE):
            self.faults = FaultsPanel(server, on_reboot=self.reboot)
        with self.teleop.tabs.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots = PlotsPanel(server)
        with self.teleop.tabs.add_tab("Map", viser.Icon.MAP):
            self.terrain = TerrainPanel(server)
        self.camera = CameraRig(server, order=-90, overview=self.overview,
                                swing_foot=self._swing_foot,
                                axes=self._axes)
        self.robot = RobotView(server, urdf_text)
        self.footholds = FootholdMarks(server)
        self._target: tuple[str, npt.NDArray[np.float64], npt.NDArray[np.float64]] | None = None
        self._preview_id: str | None = None
        self._preview_ok = False
        self._preview_graspable: bool | None = None
        self._confirm_armed = False
        self._steps: dict[str, tuple[str, tuple[float, float, float],
                                     npt.NDArray[np.float64]]] = {}
        self._active: ActiveStep | None = None
        self._grip_watch: str | None = None
        self._grip_closed_seen = False
        """Whether the watched gripper has left ``open`` since its grip was accepted (an open
        gripper then means the robot let go of a grip that failed its pull test)."""
        """The limb whose grip (or asked-for pull test) is followed to its verdict."""
        self._release: tuple[str, str] | None = None
        """(limb, the robot's last event when its release was accepted): watched until the
        limb is open, or the robot stops it half-way and the gripper closes again."""
        self._last_step: ActiveStep | None = None
        self.latest: protocol.Telemetry | None = None
        self._telemetry_event = threading.Event()
        self._closing = threading.Event()
        self._was_controller = False
        self.preview_shown = threading.Event()
        if terrain is not None:
            self.set_terrain(terrain)
        link.listeners.telemetry.append(self._on_telemetry)
        link.listeners.ack.append(self._on_ack)
        link.listeners.preview.append(self._on_preview)
        link.listeners.lease.append(self._on_lease)
        link.listeners.status.append(self._on_status)
        link.listeners.suggestions.append(self.planner.on_suggestions)
        link.listeners.plan.append(self.planner.on_plan)
        link.listeners.truth.append(self.truth.on_truth)
        server.scene.on_click()(self._on_scene_click)
        self._renderer = threading.Thread(target=self._render_loop, name="telemetry-render",
                                          daemon=True)
        self._renderer.start()

    # ------------------------------------------------------------------ sending
    def send(self, command: Any) -> str:
        """Send ``command`` through the link, remembering the limb it is for (its ack's
        words name it, whatever is selected by then)."""
        limb = getattr(command, "limb", None)
        with self._lock:
            self._limb_of[str(command.id)] = None if limb is None else str(limb)
            if len(self._limb_of) > 1000:  # acks that never came (a dropped link)
                for key in list(self._limb_of)[:500]:
                    self._limb_of.pop(key, None)
        return self.link.send(command)

    def way_out(self, key: str, limb: str | None) -> None:
        """A way-out button of the status strip: ``grip_again``, ``release_again``,
        ``torque_on``, ``resume_step``, ``take_control``."""
        target = limb or self.teleop.limb_now()
        if key == "grip_again":
            self.teleop.grip_limb(target)
        elif key == "release_again":
            self.teleop.release_limb(target)
        elif key == "torque_on":
            self.send(protocol.TorqueOn(id=self.link.next_id()))
        elif key == "resume_step":
            self.resume_step()
        elif key == "take_control":
            self._on_take_control(None)

    # ------------------------------------------------------------------ terrain
    def set_terrain(self, terrain: TerrainMap) -> None:
        """Draw the scored map and list its clusters for the deterministic pick path."""
        first = self.terrain.terrain is None
        self.terrain.show(terrain)
        if first and not self.camera.placed:  # no robot yet: the map, until it comes
            self.overview()
        self._list_clusters(force=True)

    def overview(self) -> None:
        """Every camera on the whole map (the 'Overview' view)."""
        self.terrain.frame_camera()
        for client in self.server.get_clients().values():
            self.terrain.frame_camera(None, client)

    def _swing_foot(self) -> npt.NDArray[np.float64] | None:
        telemetry, limb = self.latest, self.teleop.limb_now()
        if telemetry is None:
            return None
        foot = next((t.foot_world_m for t in telemetry.limbs if t.limb == limb), None)
        return None if foot is None else np.asarray(foot, dtype=np.float64)

    def _base_world(self) -> npt.NDArray[np.float64] | None:
        with self._lock:
            pose = self.teleop.t_world_base
        return None if pose is None else np.asarray(pose, dtype=np.float64)[:3, 3].copy()

    def _take_suggestion(self, limb: str, point: npt.NDArray[np.float64]) -> None:
        """A suggestion taken (its button or its marker): preview it for its limb."""
        self.request_preview(point, limb)

    def _list_clusters(self, *, force: bool = False) -> None:
        """The cluster picker, most useful first for the selected limb's foot."""
        terrain, telemetry = self.terrain.terrain, self.latest
        if terrain is None:
            return
        limb = self.teleop.limb_now()
        foot = None
        if telemetry is not None:
            foot = next((t.foot_world_m for t in telemetry.limbs if t.limb == limb), None)
        key = (limb, None if foot is None else tuple(np.round(foot, 2)), len(terrain.clusters))
        if not force and key == getattr(self, "_clusters_key", None):
            return
        self._clusters_key = key
        with self._lock:
            pose = self.teleop.t_world_base
        choices = cluster_choices(terrain, foot, self._axes(pose), limb)
        self.teleop.set_clusters(tuple(label for _, label in choices))

    # ------------------------------------------------------------------ foothold flow
    def _axes(self, pose: npt.NDArray[np.float64] | None = None
              ) -> dict[str, npt.NDArray[np.float64]]:
        """The operator's directions: the wall frame of the welcome, else the base pose."""
        if self.teleop.wall is None and self.link.welcome is not None \
                and self.link.welcome.wall_incline_deg is not None:
            self.teleop.wall = WallFrame(self.link.welcome.wall_incline_deg)
        if pose is None:
            with self._lock:
                pose = self.teleop.t_world_base
        return wall_axes(pose, self.teleop.wall)

    def _wall_normal(self) -> npt.NDArray[np.float64]:
        with self._lock:
            pose = self.teleop.t_world_base
        return self._axes(pose)["away"]

    def request_preview(self, point_world: npt.ArrayLike, limb: str | None = None) -> str | None:
        """Ask the server what a step of ``limb`` (default: the selected one, read now) to
        ``point_world`` would do."""
        terrain = self.terrain.terrain
        point = np.asarray(point_world, dtype=np.float64).reshape(3)
        if terrain is None:
            return None
        normal = surface_normal_at(terrain.scan_points, point, radius_m=0.02,
                                   toward=self._wall_normal())
        limb = limb or self.teleop.limb_now()
        message_id = self.link.next_id()
        with self._lock:
            self._target = (limb, point, normal)
            self._preview_id = message_id
            self._preview_ok = False
            self._preview_graspable = None
            self._confirm_armed = False
        self.preview_shown.clear()
        self._show_confirm(enabled=False, graspable=True)
        self.teleop.cancel.disabled = False
        self.teleop.preview.content = f"_checking the foothold for {limb}…_"
        self.footholds.show_target(point, "pending")
        self.teleop.send_for_limb(protocol.PreviewFoothold(
            id=message_id, limb=limb,  # type: ignore[arg-type]
            point_world_m=tuple(float(c) for c in point),  # type: ignore[arg-type]
            normal_world=tuple(float(c) for c in normal),  # type: ignore[arg-type]
        ))
        return message_id

    def pick_cluster(self, index: int) -> None:
        """Preview graspable cluster ``index`` at its graspable point (the marker's point)."""
        terrain = self.terrain.terrain
        if terrain is None or not 0 <= index < len(terrain.clusters):
            return
        self.request_preview(cluster_point(terrain, index))

    def pick_up_slope(self, distance_m: float) -> None:
        """Preview the graspable point nearest ``distance_m`` up-slope of the selected
        limb's foot (only graspable points are picked)."""
        terrain, telemetry = self.terrain.terrain, self.latest
        limb = self.teleop.limb_now()
        foot = None
        if telemetry is not None:
            foot = next((t.foot_world_m for t in telemetry.limbs if t.limb == limb), None)
        if terrain is None or foot is None:
            self._notify("No foothold", f"{limb}'s foot position or the map is not known yet.",
                         "yellow")
            return
        with self._lock:
            pose = self.teleop.t_world_base
        target = np.asarray(foot) + self._axes(pose)["up-slope"] * distance_m
        index = nearest_graspable(terrain, target, max_distance_m=UP_SLOPE_SEARCH_M)
        if index is None:
            self._notify("No graspable point there",
                         f"no graspable point within {UP_SLOPE_SEARCH_M * 1000:.0f} mm of "
                         f"{distance_m * 1000:.0f} mm up-slope of {limb}'s foot; try another "
                         "distance or click a magenta ◆.", "yellow")
            return
        self.request_preview(terrain.points[index].astype(np.float64), limb)

    def _show_confirm(self, *, enabled: bool, graspable: bool | None) -> None:
        """Confirm's label says what a click does; a non-graspable one asks twice."""
        with self._lock:
            armed = self._confirm_armed
        button = self.teleop.confirm
        if graspable is False and armed:
            button.label, button.color = "Really step onto NOT graspable rock", "red"
        elif graspable is False:
            button.label, button.color = "Confirm step (NOT graspable)…", "orange"
        else:
            button.label, button.color = "Confirm step", "green"
        button.disabled = not enabled

    def confirm_step(self) -> None:
        """Send the previewed step (only a feasible preview of the current target); a
        non-graspable foothold needs a second, deliberate click."""
        with self._lock:
            target, ok = self._target, self._preview_ok
            graspable, armed = self._preview_graspable, self._confirm_armed
        if target is None or not ok:
            self._notify("Nothing to confirm", "Pick a foothold and wait for a feasible preview.",
                         "yellow")
            return
        if graspable is False and not armed:
            with self._lock:
                self._confirm_armed = True
            self._show_confirm(enabled=True, graspable=False)
            self._notify("NOT graspable", "The gripper may not hold there. Click "
                         "'Really step onto NOT graspable rock' to go anyway, or pick another "
                         "foothold.", "yellow")
            return
        self._send_step(*target)

    def _send_step(self, limb: str, point: npt.NDArray[np.float64],
                   normal: npt.NDArray[np.float64]) -> None:
        message_id = self.link.next_id()
        p = (float(point[0]), float(point[1]), float(point[2]))
        with self._lock:
            self._steps[message_id] = (limb, p, normal)
            self._preview_ok = False
            self._confirm_armed = False
        self._show_confirm(enabled=False, graspable=True)
        self.teleop.send_for_limb(protocol.SetFoothold(
            id=message_id, limb=limb, point_world_m=p,  # type: ignore[arg-type]
            normal_world=tuple(float(c) for c in normal),  # type: ignore[arg-type]
        ))

    def resume_step(self) -> None:
        """Send the last step again (after a stop or a stall short of its foothold)."""
        with self._lock:
            last = self._last_step
        if last is None:
            return
        self._send_step(last.limb, last.point, last.normal)

    def cancel_step(self) -> None:
        """Forget the target."""
        with self._lock:
            self._target, self._preview_id, self._preview_ok = None, None, False
            self._confirm_armed = False
        self._show_confirm(enabled=False, graspable=True)
        self.teleop.cancel.disabled = True
        self.teleop.preview.content = "_no foothold picked_"
        self.footholds.clear_target()

    def reboot(self, joint: str) -> None:
        """Ask the server to reboot ``joint`` (it checks the load is carried)."""
        self.send(protocol.RebootJoint(id=self.link.next_id(), joint=joint))  # type: ignore[arg-type]

    # ------------------------------------------------------------------ viser callbacks
    def _on_scene_click(self, event: viser.SceneClickEvent) -> None:
        hit = self.planner.suggestion_hit(event.ray_origin, event.ray_direction)
        if hit is not None:  # a suggestion's marker: it wins over the rock behind it
            self.planner.take(hit)
            return
        point = self.terrain.pick(event.ray_origin, event.ray_direction)
        if point is None:
            event.client.add_notification("Missed the terrain", "Click on the map's points.",
                                          auto_close_seconds=3.0)
            return
        if self.planner.take_goal_click(point):  # "Goal: Pick on the map" was pressed
            return
        self.request_preview(point)

    def _on_select(self, _limb: str) -> None:
        self.cancel_step()
        self.planner.clear_suggestions()
        self._list_clusters()

    def _on_take_control(self, _event: viser.GuiEvent | None) -> None:
        if self.link.token is None:
            self._notify("No token", "Start the console with --token to take control.", "red")
            return
        self.send(protocol.TakeControl(id=self.link.next_id(), token=self.link.token))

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
            self.send(protocol.TakeControl(id=self.link.next_id(), token=self.link.token))
        role = "**You control the robot.**" if lease.role == "controller" else (
            "Observing" + (" (someone else controls)" if lease.controlled else ""))
        self.status.content = role + (f"  \n{lease.reason}" if lease.reason else "")
        self.take_control.visible = lease.role != "controller"

    def _on_ack(self, ack: protocol.Ack, kind: str | None) -> None:
        with self._lock:
            step = self._steps.pop(ack.id, None) if ack.id else None
            is_preview = ack.id is not None and ack.id == self._preview_id
            limb = self._limb_of.pop(ack.id, None) if ack.id else None
        if ack.accepted:
            if step is not None:
                record = self.footholds.add_step(step[0], step[1])
                self.footholds.clear_target()
                active = ActiveStep(record.number, record.limb,
                                    np.asarray(record.point_world_m), step[2], time.monotonic())
                with self._lock:
                    self._active = self._last_step = active
                line = f"step {record.number}: {record.limb} moving to the foothold"
                self.teleop.preview.content = line
                self.strip.set_step_line(line)
            elif kind == "stop":
                self._notify("Stopped", "Motion frozen; grippers stay closed, torque stays on.",
                             "blue")
            elif kind in {"grip", "pull_test"} and limb is not None:
                with self._lock:
                    self._grip_watch = limb
                    self._grip_closed_seen = False
            elif kind == "release" and limb is not None:
                with self._lock:
                    event = self.latest.last_event if self.latest is not None else ""
                    self._release = (limb, event)
            if kind not in QUIET_ACCEPTS:
                who = f" {limb}" if limb else ""
                self.strip.show_accepted(
                    f"{command_words(kind)}{who}: {ack.message or 'accepted'}")
            return
        if kind == "heartbeat":
            logger.info("heartbeat refused: %s", ack.message)
            return
        if kind in PLANNER_KINDS:
            self.planner.on_ack(ack, kind)
            advice = planner_advice(kind, ack.code, ack.message)
        else:
            advice = advise(kind, ack.code, ack.message, limb)
        self._notify(advice.title, f"{advice.why}. Next: {advice.next}")
        self.strip.show_refusal(advice, limb)
        if is_preview:
            self.teleop.preview.content = "**PREVIEW REFUSED**: " + advice.markdown()
            self.preview_shown.set()

    def _on_preview(self, preview: protocol.FootholdPreview) -> None:
        terrain = self.terrain.terrain
        local, local_ok = (terrain.score_at(preview.point_world_m)[:2] if terrain is not None
                           else (None, None))
        graspable = preview.graspable if preview.graspable is not None else local_ok
        with self._lock:
            if preview.id != self._preview_id:
                return
            self._preview_ok = preview.feasible
            self._preview_graspable = graspable
            self._confirm_armed = False
        self.teleop.preview.content = preview_markdown(preview, local, local_ok)
        self.footholds.show_target(preview.point_world_m, "ok" if preview.feasible else "bad",
                                   graspable=graspable)
        self._show_confirm(enabled=preview.feasible, graspable=graspable)
        self.preview_shown.set()

    def _on_telemetry(self, telemetry: protocol.Telemetry) -> None:
        """On the link's dispatch thread: keep it cheap; every frame counts for the step's
        progress (the render loop sees one in five)."""
        pose = None if telemetry.T_world_base is None else np.asarray(telemetry.T_world_base)
        with self._lock:
            self.latest = telemetry
            self.teleop.t_world_base = pose
            active = self._active
            if active is not None:
                p = telemetry.primitive
                if p is not None and p.limb == active.limb and p.name.startswith("swing"):
                    active.seen_swing = True
                    active.progress = max(active.progress, p.progress)
                elif active.seen_swing and telemetry.last_event:
                    active.event = telemetry.last_event
        self.plots.add(telemetry)
        self._telemetry_event.set()

    def _render_loop(self) -> None:
        """Draw the newest snapshot at most :data:`SCENE_RATE_HZ` times a second (scheduled
        below the link's heartbeat thread)."""
        lower_thread_priority()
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
        self.teleop.follow_robot_selection(telemetry.swing_limb)
        if self.teleop.wall is None:
            self._axes()  # takes the wall frame from the welcome once it is there
        self.robot.update(telemetry)
        self.limbs.update(telemetry)
        self.faults.update(telemetry.faults)
        self._show_reach(telemetry)
        self._watch_release(telemetry)
        self._watch_grip(telemetry)
        self.strip.update(telemetry)
        self.planner.update(telemetry)
        self.truth.update(telemetry)
        self.plots.refresh()
        self._list_clusters()
        self.footholds.mark_initial({
            limb.limb: limb.foot_world_m for limb in telemetry.limbs
            if limb.foot_world_m is not None and limb.grip in {"gripped", "verified"}
        })
        if telemetry.T_world_base is not None:
            self.camera.update_base(np.asarray(telemetry.T_world_base)[:3, 3])

    def _watch_grip(self, telemetry: protocol.Telemetry) -> None:
        """The grip as a step with its result: closing, pull test running (what it has
        measured), then verified, or slipped with the way out (release, pick again)."""
        with self._lock:
            limb = self._grip_watch
        if limb is None:
            return
        state = next((t for t in telemetry.limbs if t.limb == limb), None)
        if state is None:
            return
        p = telemetry.primitive
        testing = p is not None and p.limb == limb and p.name.startswith("pull_test")
        done = False
        if state.grip != "open":
            with self._lock:
                self._grip_closed_seen = True
        with self._lock:
            closed_seen = self._grip_closed_seen
        if testing and p is not None:
            line = (f"{limb}: **pull test** {p.progress * 100:.0f} %"
                    + (f" ({p.detail})" if p.detail else ""))
        elif state.grip in {"closing", "opening"}:
            line = f"{limb}: gripper {state.grip}…"
        elif state.grip == "unverified":
            line = f"{limb}: closed, **unverified**: the pull test comes next"
        elif state.grip in {"verified", "gripped"}:
            why = f" ({state.grip_reason})" if state.grip_reason else ""
            line = f"{limb}: **{state.grip}**{why}: pick the next limb"
            done = True
        elif state.grip in {"slipped", "slipping"}:
            line = f"{limb}: **grip {state.grip.upper()}**"
            self.strip.show_refusal(Advice(
                f"Grip of {limb} does not hold", state.grip_reason or "the pull test failed",
                f"press **Release again ({limb})**, then pick another foothold (a magenta ◆).",
                ("release_again",), state.grip_reason), limb)
            done = True
        elif state.grip == "open" and not closed_seen:
            line = f"{limb}: gripper starting to close…"  # the grip was just accepted
        elif state.grip == "open":
            # Closed, tested, failed and opened again by the robot: nothing holds there.
            why = state.grip_reason or telemetry.last_event or "the pull test failed"
            line = f"{limb}: **grip did not hold** ({why}); the gripper is open"
            self.strip.show_refusal(Advice(
                f"Grip of {limb} did not hold", why,
                "pick another foothold (a magenta ◆ or *Pick foothold up-slope*), confirm, "
                f"then **Grip {limb}** again.", (), telemetry.last_event), limb)
            done = True
        else:
            line, done = f"{limb}: {state.grip}", True
        self.strip.set_step_line(line)
        if done:
            with self._lock:
                self._grip_watch = None

    def _watch_release(self, telemetry: protocol.Telemetry) -> None:
        """A release the robot stopped half-way (a stall, a fault stop) leaves the gripper
        closed again with nothing on screen to say so: offer Release again."""
        with self._lock:
            release = self._release
        if release is None:
            return
        limb, event_then = release
        grip = next((t.grip for t in telemetry.limbs if t.limb == limb), None)
        if grip in {"open", "opening"}:
            if grip == "open":
                with self._lock:
                    self._release = None
            return
        if telemetry.last_event != event_then and grip in HELD_STATES:
            with self._lock:
                self._release = None
            self.strip.show_refusal(Advice(
                f"Release of {limb} did not finish",
                "the robot stopped during it and closed the gripper again",
                f"press **Release again ({limb})**.", ("release_again",),
                telemetry.last_event), limb)

    def _show_reach(self, telemetry: protocol.Telemetry, now_s: float | None = None) -> None:
        """The step line: moving (how far to go), reached (press Grip), or stopped short
        (resume or pick again). 'Reached' needs the swing seen to its end and the foot at
        the foothold; a stop or a stall mid-swing is never called reached."""
        with self._lock:
            active = self._active
        if active is None:
            return
        foot = next((t.foot_world_m for t in telemetry.limbs if t.limb == active.limb), None)
        if foot is None:
            return
        dist_mm = float(np.linalg.norm(np.asarray(foot) - active.point)) * 1000.0
        p = telemetry.primitive
        moving = p is not None and p.limb == active.limb and p.name.startswith("swing")
        now = time.monotonic() if now_s is None else now_s
        waited = now - active.since_s
        if moving or not active.seen_swing:
            active.quiet_since = None
        elif active.quiet_since is None:
            active.quiet_since = now
        quiet_s = 0.0 if active.quiet_since is None else now - active.quiet_since
        line: str
        done = True
        if moving and p is not None:
            line = (f"step {active.number}: {active.limb} moving, {dist_mm:.0f} mm to go "
                    f"({p.name} {p.progress * 100:.0f} %)")
            done = False
        elif not active.seen_swing and waited < SWING_START_WAIT_S:
            line = f"step {active.number}: {active.limb} starting its swing…"
            done = False
        elif dist_mm < REACHED_MM and (active.progress >= 0.99 or not active.seen_swing):
            line = (f"step {active.number}: **{active.limb} reached the foothold** "
                    f"({dist_mm:.0f} mm off); press **Grip {active.limb}**")
        elif quiet_s < STOPPED_AFTER_S:
            line = (f"step {active.number}: {active.limb} moving, {dist_mm:.0f} mm to go "
                    f"({active.progress * 100:.0f} %)")
            done = False
        else:
            why = f" ({active.event})" if active.event else ""
            line = (f"step {active.number}: **{active.limb} stopped at "
                    f"{active.progress * 100:.0f} % of its swing**, {dist_mm:.0f} mm from the "
                    f"foothold{why}: press **Resume step**, or pick another foothold")
            self.strip.show_refusal(Advice(
                f"Step {active.number} stopped short", f"{active.limb} is {dist_mm:.0f} mm "
                "from the foothold", "press **Resume step** to go on, or pick another "
                "foothold.", ("resume_step",), active.event), active.limb)
        self.teleop.preview.content = line
        self.strip.set_step_line(line)
        if done:
            with self._lock:
                self._active = None

    def close(self) -> None:
        """Stop the panels' threads (the link and the viser server are the caller's)."""
        self._closing.set()
        self._renderer.join(timeout=2.0)
        self.teleop.close()
