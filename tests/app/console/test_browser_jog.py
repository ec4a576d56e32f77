"""Hold-to-move in headless Chromium against a real server on the emulated chain: the swing
foot moves while a jog button is held and stops when it is let go (nothing keeps it moving)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.console._cli_console import ConsoleSession
from app.console._demo import SimServer
from app.console._teleop_panel import wall_axes

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _foot_and_away(console: ConsoleSession) -> tuple[np.ndarray, np.ndarray]:
    telemetry = console.app.latest
    assert telemetry is not None
    foot = np.array(next(t.foot_world_m for t in telemetry.limbs if t.limb == "limb_0"))
    return foot, wall_axes(np.asarray(telemetry.T_world_base))["away"]


def test_a_held_jog_button_moves_the_foot_and_letting_go_stops_it(
    start_sim: Any, helpers: Any, open_page: Any, port: int, artifacts: Path
) -> None:
    sim: SimServer = start_sim(LIMBERO_FLAT_WALL="true")
    _wait, _grip_of, console_with_acks = helpers
    console, acks = console_with_acks(sim, port)
    try:
        page = open_page(console.url)
        page.wait_text("You control the robot", 30)
        _wait(lambda: _grip_of(console, "limb_0") == "verified", 30, "limb_0 gripping at start")
        page.click_button("0 front-left")
        page.click_button("Release")
        _wait(lambda: _grip_of(console, "limb_0") == "open", 120, "limb_0 open")
        time.sleep(1.0)  # the release primitive has finished; the foot rests
        page.tab("Jog")
        start, away = _foot_and_away(console)

        button = page.page.get_by_role("button", name="Jog away from the wall").first
        button.hover()
        page.page.mouse.down()
        time.sleep(2.0)
        held, _ = _foot_and_away(console)
        page.page.mouse.up()
        released_at = time.monotonic()

        lifted_mm = 1000 * float((held - start) @ away)
        jogs = [a for a in acks if a[0] == "jog_limb"]
        assert jogs and all(ok for _, ok, _ in jogs), jogs
        assert len(jogs) >= 3, f"a held button renews the jog: {jogs}"
        # 10 mm/s for about 2 s (less the time the first renewals take to arrive)
        assert 5.0 < lifted_mm < 30.0, (lifted_mm, jogs)

        time.sleep(max(0.0, released_at + 0.8 - time.monotonic()))
        stopped, _ = _foot_and_away(console)
        time.sleep(1.0)
        later, _ = _foot_and_away(console)
        assert np.linalg.norm(later - stopped) < 0.001, "the foot kept moving after letting go"
        assert float((stopped - start) @ away) * 1000 >= lifted_mm - 0.5
        page.screenshot(artifacts / "teleop_jog.png")
    finally:
        console.close()
