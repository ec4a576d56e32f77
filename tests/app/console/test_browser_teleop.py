"""The console against a real server on the emulated chain, in headless Chromium: select a
limb, release it, click a foothold on the map, read the preview, confirm, watch the limb
reach it, grip; a refusal as a notification; stop. Then the recorded session plays back."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.console._cli_console import ConsoleSession
from app.console._demo import SimServer
from app.console._picking import nearest_point
from app.console._teleop_panel import wall_axes

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _state(console: ConsoleSession) -> str:
    t = console.app.latest
    if t is None:
        return "no telemetry"
    return f"seq {t.seq} t {t.time_s:.1f} s grips {[g.grip for g in t.limbs]} {t.primitive}"


def test_click_a_foothold_step_grip_refusal_stop_then_play_it_back(  # noqa: PLR0917
    start_sim: Any, helpers: Any, open_page: Any, port: int, artifacts: Path, tmp_path: Path,
    run_cli: Any, screen_of: Any, another_port: Any,
) -> None:
    sim: SimServer = start_sim()
    _wait, _grip_of, console_with_acks = helpers
    console, acks = console_with_acks(sim, port)
    try:
        page = open_page(console.url)
        page.wait_text("You control the robot", 30)
        page.tab("Map")
        page.wait_text("candidates", 90)  # the scored map is on screen
        page.tab("Step")
        _wait(lambda: console.app.latest is not None and _grip_of(console, "limb_0") == "verified",
              30, "limb_0 gripping at start")

        # A refusal in plain words: gripping a limb that already grips.
        page.click_button("Grip limb_0")
        page.wait_text("Grip refused (limb_0)", 10)  # on the status strip, no tab switch
        page.wait_text("already grips the rock", 5)

        page.click_button("0 front-left")
        page.click_button("Release")
        _wait(lambda: _grip_of(console, "limb_0") == "open", 120, "limb_0 open", acks + [
            _state(console)])
        page.tab("Limbs")
        page.wait_text("open", 10)
        page.tab("Step")

        # Click the map where the graspable point nearest 4 cm up-slope of the foot is drawn.
        telemetry = console.app.latest
        assert telemetry is not None
        foot = np.array(next(t.foot_world_m for t in telemetry.limbs if t.limb == "limb_0"))
        terrain = console.app.terrain.terrain
        assert terrain is not None and terrain.graspable.any()
        target = foot + wall_axes(np.asarray(telemetry.T_world_base))["up-slope"] * 0.04
        graspable = terrain.points[terrain.graspable]
        point = graspable[nearest_point(graspable, target)]
        camera = next(iter(console.server.get_clients().values())).camera
        fx, fy = screen_of(camera, point)
        # What a click there takes: a graspable marker the ray passes through wins.
        picked = console.app.terrain.pick(np.asarray(camera.position),
                                          point - np.asarray(camera.position))
        assert picked is not None
        point = picked
        t0 = time.monotonic()
        page.click_canvas(fx, fy)
        page.wait_text("Foothold for limb_0", 10)
        click_to_preview_s = time.monotonic() - t0
        page.wait_text("reachable: yes", 5)
        page.wait_text("(graspable)", 5)
        page.wait_text("FEASIBLE", 5)
        assert "predicted stability margin" in page.text()
        assert "smallest joint torque margin" in page.text()
        page.settle(1.0)
        page.screenshot(artifacts / "teleop_preview.png")

        page.click_button("Confirm step")
        page.wait_text("step 1:", 10)
        for _ in range(3):  # a swing that settles short (a busy host) is resumed, as offered
            page.page.wait_for_function(
                "() => ['reached the foothold', 'press Resume step']"
                ".some(t => document.body.innerText.includes(t))", timeout=120_000, polling=100)
            if "reached the foothold" in page.text():
                break
            page.click_button("Resume step")
            time.sleep(1.0)
        page.wait_text("reached the foothold", 60)
        reached = console.app.latest
        assert reached is not None
        foot_now = np.array(next(t.foot_world_m for t in reached.limbs if t.limb == "limb_0"))
        assert np.linalg.norm(foot_now - point) < 0.015

        page.click_button("Grip limb_0")
        _wait(lambda: _grip_of(console, "limb_0") == "verified", 60, "limb_0 gripped again",
              acks)
        page.tab("Limbs")
        page.wait_text("verified", 10)
        page.settle(1.0)
        page.screenshot(artifacts / "teleop_step.png")
        page.tab("Plots")
        page.settle(1.5)
        page.screenshot(artifacts / "teleop_plots.png")

        page.click_button("STOP")
        page.wait_text("Stopped", 10)
        print(f"click-to-preview in the browser: {click_to_preview_s * 1000:.0f} ms")
    finally:
        console.close()
    sim.stop()

    sessions = sorted((tmp_path / "recordings").glob("*.mcap"))
    assert sessions, "the server recorded no session"
    cli = run_cli("play", str(sessions[-1]), "--port", str(another_port()))
    url = cli.wait_for(r"play: (http://127\.0\.0\.1:\d+)", 60).group(1)
    play = open_page(url)
    play.wait_text("Playback:", 30)
    play.fill_number("Time (s)", "10000")
    play.wait_text("set_foothold limb_0", 20)
    play.wait_text("REFUSED", 5)
    play.settle(1.5)
    play.screenshot(artifacts / "playback.png")
    play.click_button("Play")
    play.wait_text("Pause", 5)
