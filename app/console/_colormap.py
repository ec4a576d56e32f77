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


def legend_html(*, graspable_threshold: float | None = None) -> str:
    """An HTML colour bar with tick labels for the GUI panel (viser ``add_html``)."""
    stops = ", ".join(f"rgb{c} {s:.0f}%" for s, c in SCORE_STOPS)
    def shift(s: float) -> str:
        return "0" if s <= 0 else ("-100%" if s >= 100 else "-50%")

    ticks = "".join(
        f'<span style="position:absolute;left:{s:.0f}%;transform:translateX({shift(s)})">'
        f"{s:.0f}</span>"
        for s, _ in SCORE_STOPS
    )
    note = ""
    if graspable_threshold is not None:
        note = (
            f'<div style="margin-top:14px"><span style="color:rgb{GRASPABLE_RGB}">◆</span> '
            f"graspable cluster (score ≥ {graspable_threshold:.0f} %)</div>"
        )
    return (
        '<div style="font-size:0.8em;padding:0 4px">'
        "<div>graspability score (%)</div>"
        f'<div style="height:12px;border-radius:3px;background:linear-gradient(90deg, {stops})">'
        "</div>"
        f'<div style="position:relative;height:1.2em">{ticks}</div>'
        f"{note}</div>"
    )
