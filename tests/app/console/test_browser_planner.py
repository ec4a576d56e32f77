"""The planner panel and the truth overlay in headless Chromium, against the real server on
the emulated chain and the scored synthetic field: suggest footholds for a limb and take one,
plan a climb, run it, pause, resume and abort it, all from buttons that stay on screen; the
simulation's truth beside the robot's belief.

Waits are on what the screen and the robot show, generous (a loaded 2-core host); no time is
asserted. Whether a step of the climb finishes is the benchmark's business (bench/console.py
``--planner``), not this test's: it checks that one click starts a supervised climb and that
the operator can steer it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from app.console._demo import SimServer

pytestmark = [pytest.mark.browser, pytest.mark.slow]

WAIT_S = 180.0


def _climb_phase(console: Any) -> str | None:
    t = console.app.latest
    return None if t is None or t.climb is None else t.climb.phase


def test_suggest_plan_climb_pause_resume_abort_with_the_truth_beside(
    start_sim: Any, helpers: Any, open_page: Any, port: int, artifacts: Path,
) -> None:
    sim: SimServer = start_sim()
    wait, grip_of, console_with_acks = helpers
    console, acks = console_with_acks(sim, port)
    try:
        page = open_page(console.url)
        page.wait_text("You control the robot", 60)
        wait(lambda: console.app.terrain.terrain is not None, WAIT_S, "the scored map")
        wait(lambda: all(grip_of(console, f"limb_{i}") == "verified" for i in range(4)),
             WAIT_S, "four verified grips at start", acks)

        # The world's truth is beside the belief (simulation), and they agree at the start.
        page.wait_text("Simulation truth", 60)
        overlay = console.app.truth
        wait(lambda: overlay.rows and all(r.verdict == "agree" for r in overlay.rows), 60,
             "belief and truth agreeing on the four start grips", overlay.rows)
        assert "BELIEF ≠ TRUTH" not in page.text()

        # Suggestions for the selected limb, drawn and listed; Take #1 previews it.
        page.click_button("Suggest footholds")
        page.wait_text("Footholds for limb_0", WAIT_S)
        suggestions = console.app.planner.suggestions
        assert suggestions is not None and suggestions.options, suggestions
        assert "stability after" in page.text() and "Take #1" in page.text()
        page.click_button("Take #1")
        page.page.wait_for_function(
            "() => ['Foothold for limb_0', 'PREVIEW REFUSED']"
            ".some(t => document.body.innerText.includes(t))", timeout=WAIT_S * 1000)
        target = console.app._target
        assert target is not None and target[0] == "limb_0"
        assert tuple(target[1]) == pytest.approx(suggestions.options[0].point_world_m)

        # A plan 10 cm up, listed with its margins.
        page.fill_number("Climb up (cm)", "10")
        page.click_button("Plan climb")
        page.wait_text("Plan: ", WAIT_S)
        plan = console.app.planner.plan
        assert plan is not None and plan.steps, plan
        assert "stability after" in page.text()
        page.settle(1.0)
        page.screenshot(artifacts / "planner_plan.png")

        # One click climbs; Pause, Resume and Abort steer it.
        page.page.get_by_role("button", name="Climb", exact=True).click()
        wait(lambda: _climb_phase(console) in {"running", "paused", "done"}, 60,
             "the climb to start", acks)
        if _climb_phase(console) == "running":
            page.wait_text("climbing", 30)
        page.click_button("Pause")
        wait(lambda: _climb_phase(console) in {"paused", "done"}, 60, "the pause", acks)
        if _climb_phase(console) == "paused":
            page.wait_text("PAUSED", 30)
            page.click_button("Resume")
            wait(lambda: _climb_phase(console) in {"running", "paused", "done"}
                 and "paused by the operator" not in (console.app.latest.climb.pause_reason
                                                      or ""), 60, "the resume", acks)
        page.settle(1.0)
        page.screenshot(artifacts / "planner_climbing.png")
        page.click_button("Abort")
        page.wait_text("aborted", 60)
        assert _climb_phase(console) == "aborted"
        refused = [a for a in acks if not a[1] and a[0] in {
            "suggest_footholds", "plan_climb", "execute_plan", "plan_control"}]
        assert not refused, refused
    finally:
        console.close()
