"""``limbero play``: a recorded session on a timeline (play, pause, seek, speed)."""

from __future__ import annotations

import logging
import threading
import time

import viser

from ._faults_panel import FaultsPanel
from ._footholds import FootholdMarks
from ._limbs_panel import LimbsPanel
from ._plot_buffer import window_before
from ._plots_panel import WINDOW_S, PlotsPanel
from ._robot_view import RobotView
from ._session import RecordedSession
from ._terrain_panel import TerrainPanel

logger = logging.getLogger(__name__)

SPEEDS: tuple[str, ...] = ("0.25x", "0.5x", "1x", "2x", "4x", "8x")
TICK_S = 0.05
EVENT_ICONS = {"command": "→", "ack": "ok", "refusal": "REFUSED", "fault": "FAULT",
               "lease": "·"}


class PlaybackPanel:
    """Timeline controls; the app renders whatever time the cursor shows."""

    def __init__(self, server: viser.ViserServer, duration_s: float) -> None:
        gui = server.gui
        with gui.add_folder("Playback", order=1):
            self.play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY, color="green")
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE, visible=False)
            self.time_s = gui.add_slider("Time (s)", min=0.0, max=max(duration_s, 0.01),
                                         step=0.01, initial_value=0.0)
            self.speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1x")
            self.clock = gui.add_markdown(f"0.00 / {duration_s:.2f} s")

    def speed_factor(self) -> float:
        """The chosen speed as a factor (``'2x'`` → 2.0)."""
        return float(str(self.speed.value).rstrip("x"))


class PlaybackApp:
    """Renders a :class:`RecordedSession` at the cursor: robot, limbs, faults, plots, events."""

    def __init__(self, server: viser.ViserServer, session: RecordedSession) -> None:
        self.server = server
        self.session = session
        server.gui.configure_theme(control_width="large", dark_mode=False)
        server.scene.set_up_direction("+z")
        server.gui.add_markdown(f"## Playback: {session.path.name}", order=0)
        self.timeline = PlaybackPanel(server, session.duration_s)
        tabs = server.gui.add_tab_group(order=2)
        with tabs.add_tab("Events", viser.Icon.LIST):
            self.events = server.gui.add_markdown("_no events yet_")
        with tabs.add_tab("Limbs", viser.Icon.SHOE):
            self.limbs = LimbsPanel(server)
            self.faults = FaultsPanel(server)
        with tabs.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots = PlotsPanel(server)
        with tabs.add_tab("Map", viser.Icon.MAP):
            self.terrain = TerrainPanel(server)
        self.robot = RobotView(server, session.urdf)
        self.footholds = FootholdMarks(server)
        self._framed = False
        if session.terrain is not None:
            self.terrain.show(session.terrain)
            self.terrain.frame_camera()
            self._framed = True
        self._lock = threading.Lock()
        self._playing = False
        self._cursor_s = 0.0
        self._setting_slider = False
        self._shown_steps = -1
        self._closing = threading.Event()
        self.rendered = threading.Event()
        self.timeline.play.on_click(self._on_play)
        self.timeline.pause.on_click(self._on_pause)
        self.timeline.time_s.on_update(self._on_seek)
        self.plots.limb.on_update(self._on_limb)
        self.render(0.0)
        self._thread = threading.Thread(target=self._run, name="playback", daemon=True)
        self._thread.start()

    @property
    def cursor_s(self) -> float:
        """Where the timeline is [s from session start]."""
        with self._lock:
            return self._cursor_s

    def seek(self, time_s: float) -> None:
        """Move the cursor (clipped to the session) and render there."""
        t = min(max(time_s, 0.0), self.session.duration_s)
        with self._lock:
            self._cursor_s = t
        self._set_slider(t)
        self.render(t)

    def set_playing(self, playing: bool) -> None:
        """Play from the cursor (from the start when at the end) or pause."""
        with self._lock:
            if playing and self._cursor_s >= self.session.duration_s:
                self._cursor_s = 0.0
            self._playing = playing
        self.timeline.play.visible = not playing
        self.timeline.pause.visible = playing

    def render(self, t: float) -> None:
        """Show the session at ``t``: robot pose, grips, faults, plots, events, footholds."""
        s = self.session
        telemetry = s.telemetry_at(t)
        if telemetry is not None:
            if not self._framed and telemetry.T_world_base is not None:
                self.terrain.look_at_base(telemetry.T_world_base)
                self._framed = True
            self.robot.update(telemetry)
            self.limbs.update(telemetry)
            self.faults.update(telemetry.faults)
        window = window_before(s.telemetry_times_s, t, WINDOW_S)
        self.plots.show_window(
            s.telemetry_times_s[window], s.power_w[window],
            {limb: arr[:, window] for limb, arr in s.torques_nm.items()},
        )
        recent = s.events_before(t, 12)
        lines = [f"- `{e.time_s:7.2f} s` {EVENT_ICONS.get(e.kind, '')} {e.text}" for e in recent]
        refusals = [e for e in s.events_before(t, len(s.events)) if e.kind == "refusal"]
        if refusals:
            lines.append(f"\n**{len(refusals)} REFUSED so far**; last at "
                         f"{refusals[-1].time_s:.2f} s: {refusals[-1].text}")
        self.events.content = "\n".join(lines) or "_no events yet_"
        steps = s.steps_before(t)
        if len(steps) != self._shown_steps:
            self.footholds.reset()
            for _, limb, point in steps:
                self.footholds.add_step(limb, point)
            self._shown_steps = len(steps)
        self.timeline.clock.content = f"{t:.2f} / {s.duration_s:.2f} s"
        self.rendered.set()

    def _set_slider(self, t: float) -> None:
        self._setting_slider = True
        try:
            self.timeline.time_s.value = round(t, 2)  # type: ignore[misc]
        finally:
            self._setting_slider = False

    def _on_play(self, _event: viser.GuiEvent) -> None:
        self.set_playing(True)

    def _on_pause(self, _event: viser.GuiEvent) -> None:
        self.set_playing(False)

    def _on_seek(self, _event: viser.GuiEvent) -> None:
        if self._setting_slider:
            return
        self.seek(float(self.timeline.time_s.value))  # clipped to the session

    def _on_limb(self, _event: viser.GuiEvent) -> None:
        self.render(self.cursor_s)

    def _run(self) -> None:
        last = time.monotonic()
        while not self._closing.wait(TICK_S):
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                if not self._playing:
                    continue
                self._cursor_s = min(self._cursor_s + dt * self.timeline.speed_factor(),
                                     self.session.duration_s)
                t = self._cursor_s
                at_end = t >= self.session.duration_s
            self._set_slider(t)
            self.render(t)
            if at_end:
                self.set_playing(False)

    def close(self) -> None:
        """Stop the playback thread."""
        self._closing.set()
        self._thread.join(timeout=1.0)
