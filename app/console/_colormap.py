"""Graspability score → colour, and the legend that explains it."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

# Colour stops (score percent, RGB): low scores are dull blue-grey so the eye goes to the
# high-scoring (yellow → red) rock summits, as in the paper's scored map.
SCORE_STOPS: tuple[tuple[float, tuple[int, int, int]], ...] = (
    (0.0, (48, 56, 84)),
    (25.0, (38, 110, 170)),
    (50.0, (40, 170, 140)),
    (75.0, (240, 200, 40)),
    (100.0, (220, 40, 30)),
)
GRASPABLE_RGB: tuple[int, int, int] = (255, 0, 200)


def score_colors(score_percent: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """(N,) scores in percent (clipped to 0..100) → (N, 3) uint8 RGB by linear stops."""
    score = np.clip(np.asarray(score_percent, dtype=np.float64).reshape(-1), 0.0, 100.0)
    xs = np.array([s for s, _ in SCORE_STOPS])
    rgb = np.array([c for _, c in SCORE_STOPS], dtype=np.float64)
    out = np.empty((len(score), 3), dtype=np.float64)
    for channel in range(3):
        out[:, channel] = np.interp(score, xs, rgb[:, channel])
    return np.rint(out).astype(np.uint8)


LEGEND_MARKS: tuple[tuple[str, str], ...] = (
    (f"color:rgb{GRASPABLE_RGB}", "◆ magenta: graspable (a click on it takes that point)"),
    ("color:rgb(0,200,80)", "● green: the foothold under preview is feasible"),
    ("color:rgb(230,30,30)", "● red: it is not feasible"),
    ("color:rgb(160,160,160)", "● grey: it is being checked"),
    ("color:rgb(150,150,150)", "● white, numbered: the steps taken"),
    ("color:rgb(10,10,10)", "● black: where the feet first gripped"),
)
"""The markers on the map, in the one legend (teleop, inspect and the README say the same)."""


def legend_text(*, graspable_threshold: float | None = None) -> str:
    """The legend as plain text (the README's words): colour scale, then the markers."""
    rule = ("" if graspable_threshold is None
            else f" (score ≥ {graspable_threshold:.0f} % and the gripper fits)")
    return ("The colour is the graspability score, dull blue (0 %) → green (50 %) → yellow "
            "(75 %) → red (100 %); a high score alone is not graspable: only the magenta ◆ "
            f"are{rule}. " + "; ".join(text for _, text in LEGEND_MARKS) + ".")


def legend_html(*, graspable_threshold: float | None = None) -> str:
    """An HTML colour bar with tick labels and the markers' meaning (viser ``add_html``)."""
    stops = ", ".join(f"rgb{c} {s:.0f}%" for s, c in SCORE_STOPS)
    def shift(s: float) -> str:
        return "0" if s <= 0 else ("-100%" if s >= 100 else "-50%")

    ticks = "".join(
        f'<span style="position:absolute;left:{s:.0f}%;transform:translateX({shift(s)})">'
        f"{s:.0f}</span>"
        for s, _ in SCORE_STOPS
    )
    rule = ("" if graspable_threshold is None
            else f" (score ≥ {graspable_threshold:.0f} % and the gripper fits)")
    marks = "".join(
        f'<div><span style="{style}">{text[0]}</span>{text[1:]}</div>'
        for style, text in LEGEND_MARKS
    )
    return (
        '<div style="font-size:0.8em;padding:0 4px">'
        "<div>graspability score (%): colour only, not a verdict</div>"
        f'<div style="height:12px;border-radius:3px;background:linear-gradient(90deg, {stops})">'
        "</div>"
        f'<div style="position:relative;height:1.2em">{ticks}</div>'
        f'<div style="margin-top:6px">only the <span style="color:rgb{GRASPABLE_RGB}">◆</span>'
        f" are graspable{rule}</div>{marks}</div>"
    )
