"""The operator's controls: stop, swing limb, foothold preview/confirm, jog, base, grip.

Every button only builds a protocol command and hands it to ``send`` (the robot link, which
never blocks). Jog buttons are hold-to-move: while held they renew a ``jog_limb`` five times a
second (the server lets a jog expire after 0.5 s); a watchdog sends a zero velocity as soon
as the renewals stop, so releasing the button stops the foot at once.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from app import protocol
from graspability import WallFrame

from ._limbs_panel import LIMB_LABELS

logger = logging.getLogger(__name__)

JOG_RENEW_HZ = 5.0
JOG_RELEASE_S = 0.3
"""No renewal for this long means the button was released: send zero velocity."""

SELECT_WAIT_S = 3.0
"""How long the operator's selection wins over telemetry that does not show it yet [s]."""


def wall_axes(t_world_base: npt.ArrayLike | None,
              wall: WallFrame | None = None) -> dict[str, npt.NDArray[np.float64]]:
    """Operator directions (unit, W). With the wall frame the server sent (its incline in
    the welcome): up-slope and away from the wall are the wall's, left is base y of a robot
    on it. Without it, from the base pose (base x up-slope, y left, z away from the wall);
    with neither, graspability's default wall frame."""
    if wall is None and t_world_base is not None:
        r = np.asarray(t_world_base, dtype=np.float64).reshape(4, 4)[:3, :3]
        x, y, z = r[:, 0], r[:, 1], r[:, 2]
    else:
        frame = wall if wall is not None else WallFrame()
        x, z = frame.up_slope, frame.normal
        y = np.cross(z, x)
    return {"up-slope": x, "down-slope": -x, "left": y, "right": -y, "away": z, "toward": -z}


def jog_velocity(direction_world: npt.ArrayLike, speed_m_s: float) -> tuple[float, float, float]:
    """A jog velocity (m/s, W) of ``speed`` along a direction, inside the protocol's limits."""
    d = np.asarray(direction_world, dtype=np.float64).reshape(3)
    d = d / np.linalg.norm(d)
    speed = float(np.clip(speed_m_s, 0.0, protocol.MAX_JOG_SPEED_M_S * 0.999))
    v = d * speed
    return (float(v[0]), float(v[1]), float(v[2]))


class TeleopPanel:
    """GUI handles and callbacks for commanding the robot (the app wires ``send``)."""

    def __init__(
        self,
        server: viser.ViserServer,
        send: Callable[[Any], str],
        next_id: Callable[[], str],
        *,
        on_confirm: Callable[[], None],
        on_cancel: Callable[[], None],
        on_cluster: Callable[[int], None],
        on_select: Callable[[str], None],
        on_step_up: Callable[[float], None],
    ) -> None:
        self._send = send
        self._next_id = next_id
        self._on_select = on_select
        self._select_lock = threading.Lock()
        self.selected_limb: str = "limb_0"
        self.server_swing_limb: str | None = None
        self._pending_select: tuple[str, float] | None = None
        """The swing limb the robot last reported (telemetry); a command for another limb
        selects it first, in the same ordered stream."""
        self.t_world_base: npt.NDArray[np.float64] | None = None
        self.wall: WallFrame | None = None
        """The wall frame from the server's welcome (None until it came, or from an old
        server): the operator's directions follow the wall."""
        gui = server.gui
        self.stop = gui.add_button("STOP: freeze and hold", color="red",
                                   icon=viser.Icon.HAND_STOP, order=-100,
                                   hint="Motion stops; grippers stay closed, torque stays on.")
        self.stop.on_click(self._on_stop)
        tabs = gui.add_tab_group(order=5)
        with tabs.add_tab("Step", viser.Icon.SHOE):
            self.limb_buttons = gui.add_button_group(
                "Swing limb", tuple(LIMB_LABELS[name] for name in protocol.LIMB_NAMES)
            )
            self.limb_buttons.on_click(self._on_limb_button)
            self.selected = gui.add_markdown("swing limb: **limb_0 (0 front-left)**")
            gui.add_markdown("Click the terrain to pick a foothold, or pick a cluster:")
            self.clusters = gui.add_dropdown("Graspable cluster", ("(none)",))
            self.clusters.on_update(lambda _e: self._on_cluster_change(on_cluster))
            self.step_mm = gui.add_number("Step up-slope (mm)", 40.0, min=5.0, max=150.0,
                                          step=5.0)
            self.step_up = gui.add_button("Pick foothold up-slope of the foot",
                                          icon=viser.Icon.ARROW_UP)
            self.step_up.on_click(lambda _e: on_step_up(float(self.step_mm.value) / 1000.0))
            self.preview = gui.add_markdown("_no foothold picked_")
            self.confirm = gui.add_button("Confirm step", color="green", disabled=True,
                                          icon=viser.Icon.CHECK)
            self.cancel = gui.add_button("Cancel", disabled=True)
            self.confirm.on_click(lambda _e: on_confirm())
            self.cancel.on_click(lambda _e: on_cancel())
            with gui.add_folder("Gripper of the swing limb"):
                self.grip = gui.add_button("Grip limb_0", color="teal",
                                           icon=viser.Icon.HAND_GRAB)
                self.release = gui.add_button("Release limb_0", color="orange",
                                              icon=viser.Icon.HAND_MOVE)
                self.pull_test = gui.add_button(
                    "Pull test limb_0", icon=viser.Icon.ARROW_BAR_TO_DOWN,
                    hint="Load the closed grip a little and watch the foot and the joint "
                         "loads; only a passed test makes it verified (the robot runs one by "
                         "itself after every grip).")
                self.override = gui.add_checkbox(
                    "Allow release with fewer than 3 grips (once)", False,
                    hint="Still refused unless the remaining grips keep the robot stable; "
                         "unticked again after one release.",
                )
            self.grip.on_click(self._on_grip)
            self.release.on_click(self._on_release)
            self.pull_test.on_click(self._on_pull_test)
            # The base move sits in the Step tab too: a gait cycle needs no tab switch.
            with gui.add_folder("Base (all grips hold)"):
                self.base_step_mm = gui.add_number("Base step (mm)", 20.0, min=1.0, max=99.0,
                                                   step=1.0)
                self.base_buttons: dict[str, viser.GuiButtonHandle] = {}
                for key in ("up-slope", "down-slope", "left", "right"):
                    button = gui.add_button(f"Move base {key}")
                    button.on_click(self._base_callback(key))
                    self.base_buttons[key] = button
        with tabs.add_tab("Jog", viser.Icon.ARROWS_MOVE):
            gui.add_markdown("Hold a button to move the swing limb's foot; let go to stop.")
            self.jog_speed_mm_s = gui.add_slider("Jog speed (mm/s)", min=1, max=49, step=1,
                                                 initial_value=10)
            self.jog_buttons: dict[str, viser.GuiButtonHandle] = {}
            for label, key in (("▲ up-slope", "up-slope"), ("▼ down-slope", "down-slope"),
                               ("◀ left", "left"), ("▶ right", "right"),
                               ("away from the wall", "away"), ("toward the wall", "toward")):
                button = gui.add_button(f"Jog {label}")
                button.on_hold(self._jog_callback(key), callback_hz=JOG_RENEW_HZ)
                self.jog_buttons[key] = button
            with gui.add_folder("Torque", expand_by_default=False):
                self.torque_confirm = gui.add_checkbox("I mean it: cut torque", False)
                self.torque_off = gui.add_button("Torque off (all servos)", color="red")
                self.torque_on = gui.add_button("Torque on (hold positions)")
            self.torque_off.on_click(self._on_torque_off)
            self.torque_on.on_click(self._on_torque_on)
        self.tabs = tabs
        self._jog_lock = threading.Lock()
        self._jog_last = 0.0
        self._jog_active = False
        self._jog_limb = "limb_0"
        self._closing = threading.Event()
        self._watchdog = threading.Thread(target=self._jog_watchdog, name="jog-watchdog",
                                          daemon=True)
        self._watchdog.start()

    # -------------------------------------------------------------- selection and step
    def set_selected(self, limb: str) -> None:
        """Show ``limb`` as the swing limb (the operator's click, or the robot's own change)."""
        with self._select_lock:
            changed = limb != self.selected_limb or "limb" not in self.selected.content
            self.selected_limb = limb
        if changed:
            label = LIMB_LABELS.get(limb, "")
            self.selected.content = f"swing limb: **{limb} ({label})**"
            self.grip.label = f"Grip {limb}"
            self.release.label = f"Release {limb}"
            self.pull_test.label = f"Pull test {limb}"

    def follow_robot_selection(self, swing_limb: str | None, now_s: float | None = None) -> None:
        """Take the robot's swing limb when the robot changes it. While the operator's own
        selection is on its way (until telemetry shows it, at most :data:`SELECT_WAIT_S`),
        telemetry sent before it arrived must not undo it."""
        now = time.monotonic() if now_s is None else now_s
        with self._select_lock:
            if self._pending_select is not None:
                limb, since = self._pending_select
                if swing_limb != limb and now - since < SELECT_WAIT_S:
                    return
                self._pending_select = None
            previous, self.server_swing_limb = self.server_swing_limb, swing_limb
        if swing_limb is not None and swing_limb != previous:
            self.set_selected(swing_limb)

    def limb_now(self) -> str:
        """The selected limb, read once at the moment of a click."""
        with self._select_lock:
            return self.selected_limb

    def _select_on_robot(self, limb: str) -> None:
        """Send a selection of ``limb`` unless the robot has (or is about to have) it."""
        with self._select_lock:
            expected = (self._pending_select[0] if self._pending_select is not None
                        else self.server_swing_limb)
            if expected == limb:
                return
            self._pending_select = (limb, time.monotonic())
        self._send(protocol.SelectSwingLimb(id=self._next_id(), limb=limb))  # type: ignore[arg-type]

    def send_for_limb(self, command: Any) -> str:
        """Send a command for ``command.limb``, selecting that limb first if the robot has
        another one as its swing limb (both go out in order on the one socket)."""
        self._select_on_robot(str(command.limb))
        return self._send(command)

    def _on_limb_button(self, event: viser.GuiEvent) -> None:
        label = str(event.target.value)
        limb = next(name for name, text in LIMB_LABELS.items() if text == label)
        self.set_selected(limb)
        self._select_on_robot(limb)
        self._on_select(limb)

    def _on_cluster_change(self, on_cluster: Callable[[int], None]) -> None:
        value = str(self.clusters.value)
        if value.startswith("#"):
            on_cluster(int(value[1:].split(" ", 1)[0]) - 1)

    def set_clusters(self, labels: tuple[str, ...]) -> None:
        """Options of the cluster dropdown ('#1 ...', '#2 ...')."""
        self.clusters.options = ("(none)", *labels) if labels else ("(none)",)

    # -------------------------------------------------------------- commands
    def _on_stop(self, _event: viser.GuiEvent) -> None:
        with self._jog_lock:
            self._jog_active = False
        self._send(protocol.Stop(id=self._next_id()))

    def _on_grip(self, _event: viser.GuiEvent) -> None:
        self.grip_limb(self.limb_now())

    def _on_release(self, _event: viser.GuiEvent) -> None:
        self.release_limb(self.limb_now())

    def grip_limb(self, limb: str) -> str:
        """Close ``limb``'s gripper (the limb fixed by the caller, at the click)."""
        return self.send_for_limb(protocol.Grip(id=self._next_id(), limb=limb))  # type: ignore[arg-type]

    def _on_pull_test(self, _event: viser.GuiEvent) -> None:
        self.pull_test_limb(self.limb_now())

    def pull_test_limb(self, limb: str) -> str:
        """Ask for a pull test of ``limb``'s closed grip."""
        return self.send_for_limb(protocol.PullTest(id=self._next_id(), limb=limb))  # type: ignore[arg-type]

    def release_limb(self, limb: str) -> str:
        """Open ``limb``'s gripper; the fewer-grips override applies to this release only."""
        override = bool(self.override.value)
        if override:
            self.override.value = False  # type: ignore[misc]
        return self.send_for_limb(protocol.Release(
            id=self._next_id(), limb=limb, override_min_grips=override))  # type: ignore[arg-type]

    def _on_torque_off(self, event: viser.GuiEvent) -> None:
        if not self.torque_confirm.value:
            if event.client is not None:
                event.client.add_notification(
                    "Torque not cut", "Tick 'I mean it: cut torque' first: without torque "
                    "the limbs go limp (grips stay locked by their worm gears).",
                    color="yellow", auto_close_seconds=6.0)
            return
        self.torque_confirm.value = False  # type: ignore[misc]
        self._send(protocol.TorqueOff(id=self._next_id(), confirm=True))

    def _on_torque_on(self, _event: viser.GuiEvent) -> None:
        self._send(protocol.TorqueOn(id=self._next_id()))

    def _base_callback(self, key: str) -> Callable[[viser.GuiEvent], None]:
        def callback(_event: viser.GuiEvent) -> None:
            step_m = float(np.clip(self.base_step_mm.value / 1000.0, 0.0,
                                   protocol.MAX_BASE_STEP_M * 0.999))
            d = wall_axes(self.t_world_base, self.wall)[key] * step_m
            self._send(protocol.MoveBase(
                id=self._next_id(),
                displacement_world_m=(float(d[0]), float(d[1]), float(d[2])),
            ))
        return callback

    def _jog_callback(self, key: str) -> Callable[[viser.GuiEvent], None]:
        def callback(_event: viser.GuiEvent) -> None:
            v = jog_velocity(wall_axes(self.t_world_base, self.wall)[key],
                             float(self.jog_speed_mm_s.value) / 1000.0)
            limb = self.limb_now()
            with self._jog_lock:
                self._jog_last = time.monotonic()
                self._jog_active = True
                self._jog_limb = limb
            self.send_for_limb(protocol.JogLimb(id=self._next_id(), limb=limb,  # type: ignore[arg-type]
                                                velocity_world_m_s=v))
        return callback

    def _jog_watchdog(self) -> None:
        while not self._closing.wait(0.05):
            with self._jog_lock:
                released = self._jog_active and time.monotonic() - self._jog_last > JOG_RELEASE_S
                if released:
                    self._jog_active = False
                limb = self._jog_limb
            if released:
                self._send(protocol.JogLimb(id=self._next_id(), limb=limb,  # type: ignore[arg-type]
                                            velocity_world_m_s=(0.0, 0.0, 0.0)))

    def close(self) -> None:
        """Stop the jog watchdog."""
        self._closing.set()
        self._watchdog.join(timeout=1.0)
