"""The truth overlay (simulation only): each grip as the robot believes it beside the world's
truth, with a warning whenever the two disagree.

The robot's belief (telemetry: open / closing / unverified / verified / slipped and the pull
test) is all a real operator has. In simulation the server also sends the world's truth on a
channel of its own (:class:`app.protocol.SimTruth`); this overlay sets the two side by side so
an operator, a test or a recording can see where the robot's picture of its grips is wrong.
A real robot sends no truth, and the overlay never appears: nothing is drawn until the first
truth frame arrives.

Belief is a claim only in some states: ``verified`` claims a hold, ``open`` and ``slipped``
claim none; ``closing``, ``opening`` and ``unverified`` claim nothing yet (the pull test will
decide), so a truth of "slipped" under them is *pending*, shown but not a disagreement. The
world's truth and the robot's telemetry come on two streams at two rates, so a mismatch must
last :data:`DISAGREE_AFTER_S` before it is warned about (a grip closing is not a conflict).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import viser

from app import protocol

from ._limbs_panel import LIMB_LABELS
from ._status_strip import grip_words

__all__ = ["DISAGREE_AFTER_S", "Comparison", "TruthOverlay", "belief_claim", "compare_grip",
           "truth_markdown"]

DISAGREE_AFTER_S = 1.0
"""How long belief and truth must disagree before the overlay warns [s] (two streams, two
rates: a change reaches one before the other)."""

HOLDING_BELIEF = frozenset({"verified", "gripped"})
"""Belief states that claim the grip holds (``gripped``: pre-#11 recordings)."""
EMPTY_BELIEF = frozenset({"open", "slipped", "slipping"})
"""Belief states that claim the grip holds nothing."""

TRUTH_WORDS: dict[str, str] = {
    "gripped": "🟢 holds", "open": "⚪ open", "slipped": "🔴 **SLIPPED**",
}


def belief_claim(grip: str) -> str:
    """What a belief state claims: ``holds``, ``empty`` or ``undecided``."""
    if grip in HOLDING_BELIEF:
        return "holds"
    if grip in EMPTY_BELIEF:
        return "empty"
    return "undecided"


@dataclass(frozen=True)
class Comparison:
    """One limb's belief against the world's truth.

    ``verdict`` is ``agree``, ``pending`` (the belief claims nothing yet) or ``disagree``;
    ``danger`` marks a belief that counts on a grip the world has not got."""

    limb: str
    belief: str
    pull_test: str | None
    truth: str | None
    verdict: str
    danger: bool
    detail: str = ""


def compare_grip(belief: protocol.LimbTelemetry | None,
                 truth: protocol.SimGripTruth | None, limb: str) -> Comparison:
    """Compare one limb's belief with its truth (either may be missing)."""
    grip = belief.grip if belief is not None else "unknown"
    pull = belief.pull_test if belief is not None else None
    state = truth.state if truth is not None else None
    detail = ""
    if truth is not None and truth.load_n is not None and truth.capacity_n:
        detail = f"{truth.load_n:.0f} / {truth.capacity_n:.0f} N"
    if truth is not None and truth.hold not in (None, "sound"):
        detail += f"{', ' if detail else ''}{truth.hold} rock"
    if state is None or belief is None:
        return Comparison(limb, grip, pull, state, "pending", False, detail)
    claim = belief_claim(grip)
    if claim == "undecided":
        return Comparison(limb, grip, pull, state, "pending", False, detail)
    holds = state == "gripped"
    if claim == "holds" and not holds:
        return Comparison(limb, grip, pull, state, "disagree", True, detail)
    if claim == "empty" and holds:
        return Comparison(limb, grip, pull, state, "disagree", False, detail)
    return Comparison(limb, grip, pull, state, "agree", False, detail)


def truth_markdown(rows: list[Comparison], warned: set[str], truth: protocol.SimTruth,
                   counts: dict[str, int]) -> str:
    """The overlay's text: a warning line per lasting disagreement, then belief beside truth
    for every limb, the world's events and the disagreement counts so far."""
    lines: list[str] = []
    if truth.fallen:
        lines.append("⚠️ **TRUTH: THE ROBOT HAS FALLEN** onto its safety rope (simulation).  ")
    for row in rows:
        if row.limb not in warned:
            continue
        if row.danger:
            lines.append(f"⚠️ **BELIEF ≠ TRUTH ({row.limb})**: the robot counts on a "
                         f"{row.belief} grip the world says is {row.truth}.  ")
        else:
            lines.append(f"⚠️ **BELIEF ≠ TRUTH ({row.limb})**: the robot believes "
                         f"{row.belief}, the world says {row.truth}.  ")
    lines += ["**Simulation truth** (the real robot cannot see this):", "",
              "| limb | belief | pull test | truth | load | |",
              "| --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        mark = {"agree": "✔", "pending": "…"}.get(row.verdict, "⚠️ **DISAGREE**")
        if row.verdict == "disagree" and row.limb not in warned:
            mark = "…"  # not yet lasting
        pull = {"passed": "✔ passed", "failed": "✘ failed"}.get(row.pull_test or "", "—")
        truth_word = TRUTH_WORDS.get(row.truth or "", row.truth or "—")
        lines.append(f"| {LIMB_LABELS.get(row.limb, row.limb)} | {grip_words(row.belief)} | "
                     f"{pull} | {truth_word} | {row.detail or '—'} | {mark} |")
    lines.append("")
    lines.append(f"disagreements so far: {counts.get('disagree', 0)} "
                 f"({counts.get('danger', 0)} counting on a grip that does not hold)  ")
    if truth.sim_lag_s > 0.5:
        lines.append(f"world {truth.sim_lag_s:.1f} s behind the clock (a busy host)  ")
    return "\n".join(lines)


class TruthOverlay:
    """Owns the overlay's markdown (made on the first truth frame, so absent on hardware) and
    the disagreement timers; fed by the link (truth) and the render loop (belief)."""

    def __init__(self, server: viser.ViserServer, *, order: float) -> None:
        self._server = server
        self._order = order
        self._lock = threading.Lock()
        self.text: viser.GuiMarkdownHandle | None = None
        self.truth: protocol.SimTruth | None = None
        self._since: dict[str, float] = {}
        self.warned: set[str] = set()
        """Limbs whose belief and truth have disagreed for :data:`DISAGREE_AFTER_S`."""
        self.counts: dict[str, int] = {"disagree": 0, "danger": 0}
        """How many disagreements were warned about since the console started."""
        self.rows: list[Comparison] = []
        self._last = ""

    @property
    def present(self) -> bool:
        """Whether a truth channel exists (simulation): the overlay is shown."""
        return self.truth is not None

    def on_truth(self, truth: protocol.SimTruth) -> None:
        """Keep the newest truth frame (on the link's dispatch thread)."""
        with self._lock:
            self.truth = truth

    def update(self, telemetry: protocol.Telemetry, now_s: float | None = None) -> None:
        """Compare the newest belief with the newest truth and redraw (render thread)."""
        now = time.monotonic() if now_s is None else now_s
        with self._lock:
            truth = self.truth
        if truth is None:
            return
        beliefs = {t.limb: t for t in telemetry.limbs}
        truths = {g.limb: g for g in truth.grips}
        rows = [compare_grip(beliefs.get(limb), truths.get(limb), limb)
                for limb in protocol.LIMB_NAMES]
        for row in rows:
            if row.verdict != "disagree":
                self._since.pop(row.limb, None)
                self.warned.discard(row.limb)
                continue
            since = self._since.setdefault(row.limb, now)
            if now - since >= DISAGREE_AFTER_S and row.limb not in self.warned:
                self.warned.add(row.limb)
                self.counts["disagree"] += 1
                self.counts["danger"] += int(row.danger)
        self.rows = rows
        text = truth_markdown(rows, self.warned, truth, self.counts)
        if self.text is None:
            self.text = self._server.gui.add_markdown(text, order=self._order)
            self._last = text
        elif text != self._last:
            self.text.content = text
            self._last = text
