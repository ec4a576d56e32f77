"""The status strip: the robot's state at a glance, always on screen above the tabs.

Per limb its grip state and contact, the swing limb, the stability margin against its limit
(and what the number means), the motion in progress, the last refusal with what to press
next, and the faults, which stay until the operator acknowledges them. A stuck state (a
gripper that stays closing or opening) offers its way out as a button.

The words live in :data:`GRIP_WORDS`; a grip state the console does not know yet is shown by
its own name, so new states from the robot appear without a console change.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import viser

from app import protocol

from ._limbs_panel import LIMB_LABELS
from ._refusals import WAY_OUT_LABELS, Advice, fault_advice

__all__ = ["GRIP_WORDS", "MIN_STABILITY_MARGIN_M", "STUCK_AFTER_S", "StatusStrip",
           "StripState", "grip_words", "margin_words", "strip_markdown"]

MIN_STABILITY_MARGIN_M = 0.02
"""The robot's default stability limit [m] (``robot.control.safety.SafetyLimits``): commands
that would leave less are refused."""

STUCK_AFTER_S = 6.0
"""A gripper that has read closing or opening this long is offered its way out [s] (a close
or open takes 1–3 s)."""

GRIP_WORDS: dict[str, str] = {
    "open": "⚪ **open**", "closing": "🟠 closing…", "opening": "🟠 opening…",
    "unverified": "🟡 **unverified** (closed, pull test pending)",
    "verified": "🟢 **verified**", "slipped": "🔴 **SLIPPED**",
    "gripped": "🟢 **gripping**", "slipping": "🔴 **SLIPPING**", "unknown": "🟣 unknown",
}
"""Every grip state the protocol has (issue #11's open / closing / unverified / verified /
slipped, and the older gripped / slipping of recordings made before it)."""


def grip_words(grip: str) -> str:
    """A grip state in words with a colour dot; unknown states by their own name."""
    return GRIP_WORDS.get(grip, f"**{grip}**")


def margin_words(margin_m: float | None, limit_m: float = MIN_STABILITY_MARGIN_M) -> str:
    """The stability margin against its limit, and what the number means."""
    if margin_m is None:
        return ("stability margin: **n/a** (fewer than three verified grips: the robot hangs "
                "on what grips)")
    verdict = ("**UNSTABLE**" if margin_m <= 0 else
               "**below the limit**" if margin_m < limit_m else "ok")
    return (f"stability margin **{margin_m * 1000:.0f} mm** (limit {limit_m * 1000:.0f} mm, "
            f"{verdict}): how far the centre of mass could still shift before the weakest "
            f"edge of the grips lets go")


@dataclass
class StripState:
    """What the strip remembers between telemetry frames (guarded by the strip's lock).

    ``faults`` maps (source, code) to the report and whether it is still active; a cleared
    fault stays listed until acknowledged. ``grip_since`` maps a limb to (state, since [s,
    monotonic]). ``refusal`` is the last refusal, None once the operator dismissed it or a
    command was accepted.
    """

    faults: dict[tuple[str, str], tuple[protocol.FaultReport, bool]] = field(
        default_factory=dict)
    grip_since: dict[str, tuple[str, float]] = field(default_factory=dict)
    refusal: Advice | None = None
    refusal_limb: str | None = None
    accepted: str = ""
    step_line: str = ""


def fault_key(fault: protocol.FaultReport) -> tuple[str, str]:
    """What makes two reports the same fault: source and code without its figures ('no
    fresh servo readings for 2.1 s' and '... for 2.3 s' are one fault, listed once)."""
    return fault.source, re.sub(r"\d+(\.\d+)?", "#", fault.code)


def stuck_limbs(state: StripState, now_s: float) -> dict[str, str]:
    """Limbs whose gripper has read closing/opening for :data:`STUCK_AFTER_S` → that state."""
    return {limb: grip for limb, (grip, since) in state.grip_since.items()
            if grip in {"closing", "opening"} and now_s - since >= STUCK_AFTER_S}


PULL_WORDS: dict[str | None, str] = {"passed": "✔ passed", "failed": "✘ **FAILED**", None: "—"}


def pull_test_words(limb: protocol.LimbTelemetry,
                    primitive: protocol.PrimitiveStatus | None) -> str:
    """The limb's pull test: running (its phase and what it measured so far) or its result."""
    if primitive is not None and primitive.name.startswith("pull_test") \
            and primitive.limb == limb.limb:
        detail = f": {primitive.detail}" if primitive.detail else ""
        return f"⏳ running {primitive.progress * 100:.0f} %{detail}"
    return PULL_WORDS.get(limb.pull_test, str(limb.pull_test))


def _robot_lines(telemetry: protocol.Telemetry, state: StripState, now_s: float) -> list[str]:
    """The limbs table, motion, margin, step line, stuck grippers and the robot's event."""
    swing = telemetry.swing_limb
    cells, reasons = [], []
    for limb in telemetry.limbs:
        name = LIMB_LABELS.get(limb.limb, limb.limb)
        if limb.limb == swing:
            name = f"**▶ {name}**"
        cells.append(f"| {name} | {grip_words(limb.grip)} | "
                     f"{pull_test_words(limb, telemetry.primitive)} | "
                     f"{'yes' if limb.contact else 'no'} |")
        if limb.grip_reason and limb.grip not in {"open", "verified", "gripped"}:
            reasons.append(f"{limb.limb}: _{limb.grip_reason}_  ")
    lines = ["| limb | grip | pull test | contact |", "| --- | --- | --- | --- |", *cells, "",
             *reasons]
    if telemetry.primitive is not None:
        p = telemetry.primitive
        detail = f" ({p.detail})" if p.detail else ""
        lines.append(f"moving: **{p.name}** {p.limb or 'base'} {p.progress * 100:.0f} %"
                     f"{detail}  ")
    else:
        lines.append("moving: nothing  ")
    lines.append(margin_words(telemetry.stability_margin_m) + "  ")
    if state.step_line:
        lines.append(state.step_line + "  ")
    for stuck, grip in stuck_limbs(state, now_s).items():
        lines.append(f"⚠ **{stuck}'s gripper has read {grip} for over {STUCK_AFTER_S:.0f} s**: "
                     f"press **Grip again** (closes it) or **Release again** (opens it).  ")
    if telemetry.last_event:
        lines.append(f"robot: _{telemetry.last_event}_  ")
    return lines


def strip_markdown(telemetry: protocol.Telemetry | None, state: StripState,
                   now_s: float) -> str:
    """The strip's text (markdown) from the newest telemetry and what it remembers."""
    lines: list[str] = []
    if telemetry is None:
        lines.append("_waiting for the robot's telemetry_  ")
    else:
        lines.extend(_robot_lines(telemetry, state, now_s))
    if state.refusal is not None:
        lines.append("")
        lines.append("❌ " + state.refusal.markdown())
    elif state.accepted:
        lines.append(f"✔ {state.accepted}  ")
    if state.faults:
        lines.append("")
        lines.append("**Faults** (listed until you press *Acknowledge faults*):")
        for (_, _), (fault, active) in sorted(state.faults.items()):
            advice = fault_advice(fault)
            tag = "" if active else " (cleared)"
            lines.append(f"- 🔴 **{fault.source}**{tag}: {advice.why}. **Next:** {advice.next}")
    return "\n".join(lines)


class StatusStrip:
    """Owns the strip's markdown and its way-out buttons; the app calls ``update`` from its
    render thread and ``show_refusal``/``show_accepted`` from the link's callbacks."""

    def __init__(self, server: viser.ViserServer, *, order: float,
                 on_way_out: Callable[[str, str | None], None]) -> None:
        gui = server.gui
        self._lock = threading.Lock()
        self.state = StripState()
        self._on_way_out = on_way_out
        self._latest: protocol.Telemetry | None = None
        self.text = gui.add_markdown("_waiting for the robot's telemetry_", order=order)
        self.buttons: dict[str, viser.GuiButtonHandle] = {}
        for i, (key, label) in enumerate(WAY_OUT_LABELS.items()):
            if key == "take_control":
                continue  # the app's own Take control button sits above the strip
            button = gui.add_button(label, visible=False, order=order + 0.01 * (i + 1),
                                    color="orange" if "again" in key else None)
            button.on_click(self._way_out_callback(key))
            self.buttons[key] = button
        self.acknowledge = gui.add_button("Acknowledge faults", visible=False,
                                          order=order + 0.09, icon=viser.Icon.CHECK)
        self.acknowledge.on_click(lambda _e: self.acknowledge_faults())
        self._limb_for: dict[str, str | None] = {}
        self._last_text = ""

    def _way_out_callback(self, key: str) -> Callable[[viser.GuiEvent], None]:
        def callback(_event: viser.GuiEvent) -> None:
            with self._lock:
                limb = self._limb_for.get(key)
            self._on_way_out(key, limb)
        return callback

    # ------------------------------------------------------------------ inputs
    def show_refusal(self, advice: Advice, limb: str | None) -> None:
        """Show ``advice`` until the next accepted command."""
        with self._lock:
            self.state.refusal, self.state.refusal_limb = advice, limb
            self.state.accepted = ""
        self.refresh()

    def show_accepted(self, text: str) -> None:
        """An accepted command clears the last refusal and says what is happening."""
        with self._lock:
            self.state.refusal, self.state.refusal_limb = None, None
            self.state.accepted = text
        self.refresh()

    def set_step_line(self, text: str) -> None:
        """The step in progress ('step 2: limb_1 moving, 30 mm to go')."""
        with self._lock:
            self.state.step_line = text
        self.refresh()

    def acknowledge_faults(self) -> None:
        """Forget the cleared faults; the active ones stay listed."""
        with self._lock:
            self.state.faults = {k: v for k, v in self.state.faults.items() if v[1]}
        self.refresh()

    def update(self, telemetry: protocol.Telemetry, now_s: float | None = None) -> None:
        """Take a telemetry frame: grip timers, faults (sticky), then redraw if changed."""
        now = time.monotonic() if now_s is None else now_s
        with self._lock:
            self._latest = telemetry
            for limb in telemetry.limbs:
                old = self.state.grip_since.get(limb.limb)
                if old is None or old[0] != limb.grip:
                    self.state.grip_since[limb.limb] = (limb.grip, now)
            active = {fault_key(f): f for f in telemetry.faults}
            faults = {k: (v[0], k in active) for k, v in self.state.faults.items()}
            faults.update({k: (f, True) for k, f in active.items()})
            self.state.faults = faults
        self.refresh(now)

    def refresh(self, now_s: float | None = None) -> None:
        """Redraw the text and the buttons (nothing sent when nothing changed)."""
        now = time.monotonic() if now_s is None else now_s
        with self._lock:
            text = strip_markdown(self._latest, self.state, now)
            stuck = stuck_limbs(self.state, now)
            offered: dict[str, str | None] = {}
            if self.state.refusal is not None:
                for key in self.state.refusal.way_out:
                    offered[key] = self.state.refusal_limb
            for limb in stuck:
                offered.setdefault("grip_again", limb)
                offered.setdefault("release_again", limb)
            self._limb_for = offered
            has_faults = bool(self.state.faults)
        if text != self._last_text:
            self.text.content = text
            self._last_text = text
        for key, button in self.buttons.items():
            visible = key in offered
            label = WAY_OUT_LABELS[key] + (f" ({offered[key]})" if offered.get(key) else "")
            if button.visible != visible:
                button.visible = visible
            if visible and button.label != label:
                button.label = label
        if self.acknowledge.visible != has_faults:
            self.acknowledge.visible = has_faults
