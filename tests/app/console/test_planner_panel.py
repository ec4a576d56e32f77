"""The planner panel and the truth overlay on a real viser server (no browser): what the
operator reads, what each button sends, what the server's answers draw.

Server messages enter through the link's own parser and dispatcher (``RobotLink._handle`` on
their JSON), commands go to a recorder in place of the socket (the link is never started)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import viser

from app import protocol
from app.console._planner_panel import (
    plan_markdown,
    planner_advice,
    progress_markdown,
    suggestions_markdown,
)
from app.console._robot_link import RobotLink
from app.console._teleop_app import TeleopApp
from app.console._truth_overlay import DISAGREE_AFTER_S, compare_grip

from .test_operator_flow import _map


@pytest.fixture
def viser_server(port: int) -> Iterator[viser.ViserServer]:
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    yield server
    server.stop()


@pytest.fixture
def app(viser_server: viser.ViserServer) -> Iterator[tuple[TeleopApp, list[Any]]]:
    link = RobotLink("ws://127.0.0.1:9/ws", "token-123")
    teleop = TeleopApp(viser_server, link, urdf_text=None, terrain=_map())
    sent: list[Any] = []

    def record(command: Any) -> str:
        sent.append(command)
        return str(command.id)

    link.send = record  # type: ignore[method-assign]
    yield teleop, sent
    teleop.close()


def _receive(app: TeleopApp, message: Any) -> None:
    """As the server's frame would arrive: JSON through the link's parser and dispatch."""
    app.link._handle(protocol.encode(message))


def _telemetry(grips: tuple[str, ...] = ("verified",) * 4, *,
               climb: dict[str, Any] | None = None,
               pull: tuple[str | None, ...] = ("passed",) * 4) -> protocol.Telemetry:
    limbs = [{"limb": f"limb_{i}", "contact": g != "open", "grip": g, "pull_test": pull[i],
              "foot_world_m": (0.05 * i, 0.0, 0.0)} for i, g in enumerate(grips)]
    return protocol.Telemetry.model_validate({
        "seq": 1, "time_s": 0.0, "joints": [], "limbs": limbs, "swing_limb": "limb_0",
        "stability_margin_m": 0.05, "T_world_base": np.eye(4).tolist(), "climb": climb,
    }, strict=False)


def _truth(states: tuple[str, ...] = ("gripped",) * 4, *, fallen: bool = False
           ) -> protocol.SimTruth:
    grips = [{"limb": f"limb_{i}", "state": s, "foot_world_m": (0.05 * i, 0.0, 0.0),
              "load_n": 20.0, "capacity_n": 150.0, "hold": "sound"}
             for i, s in enumerate(states)]
    return protocol.SimTruth.model_validate({
        "seq": 1, "time_s": 0.0, "sim_time_s": 0.0, "sim_lag_s": 0.0, "fallen": fallen,
        "T_world_base": np.eye(4).tolist(), "grips": grips, "supply_power_w": 10.0,
    }, strict=False)


def _option(x: float, score: float) -> dict[str, Any]:
    return {"point_world_m": (x, 0.0, 0.0), "normal_world": (0.0, 0.0, 1.0),
            "graspability_score": score, "progress_m": 0.04, "stability_margin_m": 0.05,
            "stability_after_m": 0.045, "min_torque_margin_nm": 1.5, "rank": 1.0}


def _plan(plan_id: str, *, steps: int = 3, reached: bool = True,
          stopped: str = "") -> protocol.ClimbPlan:
    rows: list[dict[str, Any]] = []
    for n in range(steps):
        if n % 3 == 2:
            rows.append({"kind": "base", "displacement_world_m": (0.02, 0.0, 0.0),
                         "stability_after_m": 0.06, "min_torque_margin_nm": 2.0})
        else:
            rows.append({"kind": "swing", "limb": f"limb_{n}", "point_world_m": (0.1, 0.0, 0.0),
                         "normal_world": (0.0, 0.0, 1.0), "graspability_score": 95.0,
                         "stability_after_m": 0.031, "min_torque_margin_nm": 1.25})
    return protocol.ClimbPlan.model_validate({
        "id": plan_id, "goal_world_m": (0.3, 0.0, 0.0), "steps": rows, "reached": reached,
        "remaining_m": 0.0 if reached else 0.12, "stopped_because": stopped,
    }, strict=False)


# ---------------------------------------------------------------- words


def test_suggestions_plan_and_progress_in_words() -> None:
    answer = protocol.FootholdSuggestions.model_validate(
        {"id": "c1", "limb": "limb_3", "options": [_option(0.1, 96.0), _option(0.2, 91.0)]},
        strict=False)
    text = suggestions_markdown(answer)
    assert "Footholds for limb_3" in text and "| 1 | 96 %" in text and "| 2 | 91 %" in text
    assert "+40 mm" in text and "45 mm" in text and "1.50 N·m" in text
    none = suggestions_markdown(protocol.FootholdSuggestions(
        id="c2", limb="limb_1", reason="no graspable point within reach"))
    assert "No foothold to suggest for limb_1" in none and "no graspable point" in none
    assert "Next:" in none

    plan = plan_markdown(_plan("p", steps=3))
    assert "2 steps and 1 base moves" in plan and "reaches the goal" in plan
    assert "limb_0 steps onto 95 % rock" in plan and "31 mm" in plan and "1.25 N·m" in plan
    assert "base moves 20 mm" in plan and "Climb" in plan
    short = plan_markdown(_plan("p", steps=2, reached=False, stopped="limb_2 has no foothold"))
    assert "stops short (120 mm to go)" in short and "limb_2 has no foothold" in short
    empty = plan_markdown(_plan("p", steps=0, reached=False, stopped="only 2 verified grips"))
    assert empty.startswith("**NO PLAN**: only 2 verified grips") and "Next:" in empty

    assert progress_markdown(None) == "_no climb planned_"
    paused = progress_markdown(protocol.ClimbProgress(
        phase="paused", mode="run", steps_done=2, climbed_m=0.034, remaining_m=0.266,
        pause_reason="limb_1's grip did not hold (pull test failed)"))
    assert "PAUSED" in paused and "2 steps done" in paused and "3.4 cm" in paused
    assert "26.6 cm to go" in paused and "pull test failed" in paused and "Resume" in paused
    running = progress_markdown(protocol.ClimbProgress.model_validate({
        "phase": "running", "mode": "run", "current": {"kind": "swing", "limb": "limb_2"},
        "step_phase": "swing"}, strict=False))
    assert "climbing" in running and "now: swing limb_2 (swing)" in running
    start = progress_markdown(protocol.ClimbProgress(phase="running", climbed_m=-0.0001))
    assert "climbed **0.0 cm**" in start  # not "-0.0 cm" (seen on screen at the start)


def test_planner_refusals_are_not_called_console_bugs() -> None:
    """The planner refuses with ``bad_command`` and its reason; the generic table would say
    'a console bug' for that code."""
    no_plan = planner_advice("execute_plan", "bad_command", "no plan: send plan_climb first")
    assert "Plan climb" in no_plan.next and "console bug" not in no_plan.why
    busy = planner_advice("execute_plan", "bad_command", "already executing (running)")
    assert "Pause" in busy.next or "Abort" in busy.next
    lease = planner_advice("execute_plan", "no_lease", "you are observing")
    assert "take_control" in lease.way_out and lease.title == "Climb refused"


# ---------------------------------------------------------------- planner panel


def test_suggest_take_plan_climb_pause_abort(app: tuple[TeleopApp, list[Any]]) -> None:
    teleop, sent = app
    panel = teleop.planner
    teleop.teleop.set_selected("limb_3")
    panel.up_cm.value = 12.0  # type: ignore[misc]
    panel.suggest()
    ask = sent[-1]
    assert isinstance(ask, protocol.SuggestFootholds) and ask.limb == "limb_3"
    assert ask.up_m == pytest.approx(0.12)
    # A stale answer (another id) draws nothing.
    _receive(teleop, protocol.FootholdSuggestions.model_validate(
        {"id": "old", "limb": "limb_3", "options": [_option(0.0, 99.0)]}, strict=False))
    assert panel.suggestions is None and not panel.take_buttons.visible
    _receive(teleop, protocol.FootholdSuggestions.model_validate(
        {"id": ask.id, "limb": "limb_3", "options": [_option(0.1, 96.0), _option(-0.1, 91.0)]},
        strict=False))
    assert panel.suggestions is not None and panel.take_buttons.visible
    assert "| 1 | 96 %" in panel.suggest_text.content

    # Take #2: the foothold preview is asked for limb_3 at that suggestion's point.
    assert panel.take(1)
    preview = sent[-1]
    assert isinstance(preview, protocol.PreviewFoothold) and preview.limb == "limb_3"
    assert preview.point_world_m == pytest.approx((-0.1, 0.0, 0.0))
    assert not panel.take(5)  # there is no #6

    # A click ray through suggestion #1's marker takes it (not the rock behind it).
    hit = panel.suggestion_hit(np.array([0.1, 0.0, 0.5]), np.array([0.0, 0.0, -1.0]))
    assert hit == 0
    assert panel.suggestion_hit(np.array([0.0, 0.15, 0.5]), np.array([0.0, 0.0, -1.0])) is None

    # A new selection clears the markers.
    teleop._on_select("limb_0")
    assert panel.suggestions is None and not panel.take_buttons.visible

    # Plan: Climb is offered once a plan with steps came back.
    panel.plan_climb()
    request = sent[-1]
    assert isinstance(request, protocol.PlanClimb) and request.up_m == pytest.approx(0.12)
    assert panel.climb_button.disabled
    _receive(teleop, _plan(request.id, steps=3))
    assert not panel.climb_button.disabled
    assert "2 steps and 1 base moves" in panel.plan_text.content
    teleop._render(_telemetry(climb={"phase": "idle", "mode": None}))
    assert not panel.climb_button.disabled and not panel.controls.visible

    panel.climb()
    run = sent[-1]
    assert isinstance(run, protocol.ExecutePlan) and run.mode == "run"
    teleop._render(_telemetry(climb={"phase": "running", "mode": "run", "steps_done": 1,
                                     "climbed_m": 0.02}))
    assert panel.climb_button.disabled and panel.controls.visible
    assert "climbing" in panel.progress_text.content and "2.0 cm" in panel.progress_text.content
    panel.control("pause")
    assert isinstance(sent[-1], protocol.PlanControl) and sent[-1].action == "pause"
    teleop._render(_telemetry(climb={"phase": "paused", "mode": "run",
                                     "pause_reason": "paused by the operator"}))
    assert "PAUSED" in panel.progress_text.content and "paused by the operator" in \
        panel.progress_text.content
    panel.control("abort")
    assert sent[-1].action == "abort"

    # Step by step: each step waits for Confirm next step, offered only then.
    assert not panel.confirm_button.visible
    panel.climb("step")
    assert isinstance(sent[-1], protocol.ExecutePlan) and sent[-1].mode == "step"
    teleop._render(_telemetry(climb={"phase": "waiting_confirmation", "mode": "step"}))
    assert panel.confirm_button.visible and "Confirm next step" in panel.progress_text.content
    panel.control("confirm")
    assert sent[-1].action == "confirm"
    teleop._render(_telemetry(climb={"phase": "running", "mode": "step"}))
    assert not panel.confirm_button.visible

    # A refusal in words, on the panel and the strip.
    _receive(teleop, protocol.Ack(id=run.id, command="execute_plan", accepted=False,
                                  code="bad_command", message="no plan: send plan_climb first"))
    assert "Plan climb" in panel.refusal_text.content
    assert "Plan climb" in teleop.strip.text.content
    assert "console bug" not in teleop.strip.text.content


def test_climb_to_a_point_picked_on_the_map(app: tuple[TeleopApp, list[Any]]) -> None:
    teleop, sent = app
    panel = teleop.planner
    down = np.array([0.0, 0.0, -1.0])
    teleop._on_scene_click(type("Click", (), {"ray_origin": np.array([0.1, 0.0, 0.5]),
                                              "ray_direction": down, "client": None})())
    assert isinstance(sent[-1], protocol.PreviewFoothold)  # unarmed: a click is a foothold
    count = len(sent)
    panel.arm_goal()
    teleop._on_scene_click(type("Click", (), {"ray_origin": np.array([0.1, 0.0, 0.5]),
                                              "ray_direction": down, "client": None})())
    assert len(sent) == count  # the armed click set the goal, it previewed nothing
    assert panel.goal_world is not None and panel.goal_world[0] == pytest.approx(0.1, abs=0.01)
    panel.plan_climb()
    request = sent[-1]
    assert isinstance(request, protocol.PlanClimb) and request.up_m is None
    assert request.goal_world_m == pytest.approx(tuple(panel.goal_world))
    panel.set_goal(None)
    panel.plan_climb()
    assert sent[-1].goal_world_m is None and sent[-1].up_m == pytest.approx(0.3)


def test_an_empty_plan_offers_no_climb(app: tuple[TeleopApp, list[Any]]) -> None:
    teleop, sent = app
    panel = teleop.planner
    panel.plan_climb()
    _receive(teleop, _plan(sent[-1].id, steps=0, reached=False,
                           stopped="only 2 verified grips to stand on"))
    assert panel.climb_button.disabled
    assert "NO PLAN" in panel.plan_text.content and "2 verified grips" in panel.plan_text.content


# ---------------------------------------------------------------- truth overlay


def test_belief_against_truth_grip_by_grip() -> None:
    def row(grip: str, truth: str) -> tuple[str, bool]:
        belief = protocol.LimbTelemetry(limb="limb_0", contact=True, grip=grip)  # type: ignore[arg-type]
        world = protocol.SimGripTruth(limb="limb_0", state=truth,  # type: ignore[arg-type]
                                      foot_world_m=(0.0, 0.0, 0.0))
        c = compare_grip(belief, world, "limb_0")
        return c.verdict, c.danger

    assert row("verified", "gripped") == ("agree", False)
    assert row("verified", "slipped") == ("disagree", True)  # counts on what does not hold
    assert row("verified", "open") == ("disagree", True)
    assert row("open", "gripped") == ("disagree", False)
    assert row("slipped", "slipped") == ("agree", False)
    assert row("slipped", "gripped") == ("disagree", False)
    assert row("unverified", "slipped") == ("pending", False)  # the pull test decides
    assert row("closing", "gripped") == ("pending", False)
    assert compare_grip(None, None, "limb_2").verdict == "pending"


def test_the_overlay_warns_only_when_truth_exists_and_a_mismatch_lasts(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    teleop, _ = app
    overlay = teleop.truth
    teleop._render(_telemetry())
    assert overlay.text is None and not overlay.present  # real hardware: no overlay at all

    _receive(teleop, _truth())
    overlay.update(_telemetry(), now_s=100.0)
    assert overlay.text is not None
    assert "Simulation truth" in overlay.text.content and "BELIEF ≠ TRUTH" not in \
        overlay.text.content
    assert overlay.text.content.count("✔ passed") == 4 and "20 / 150 N" in overlay.text.content

    # limb_2 believed verified, but the world has it slipped: not at once (two streams) ...
    _receive(teleop, _truth(("gripped", "gripped", "slipped", "gripped")))
    overlay.update(_telemetry(), now_s=100.1)
    assert "BELIEF ≠ TRUTH" not in overlay.text.content
    # ... but once it lasts.
    overlay.update(_telemetry(), now_s=100.1 + DISAGREE_AFTER_S + 0.1)
    text = overlay.text.content
    assert "BELIEF ≠ TRUTH (limb_2)" in text and "counts on a verified grip" in text
    assert "SLIPPED" in text and overlay.counts == {"disagree": 1, "danger": 1}
    overlay.update(_telemetry(), now_s=103.0)
    assert overlay.counts["disagree"] == 1  # one lasting disagreement counted once

    # The robot finds out (a slip detected): they agree again and the warning goes.
    slipped = _telemetry(("verified", "verified", "slipped", "verified"))
    overlay.update(slipped, now_s=104.0)
    assert "BELIEF ≠ TRUTH" not in overlay.text.content
    assert "disagreements so far: 1 (1 counting" in overlay.text.content

    _receive(teleop, _truth(fallen=True))
    overlay.update(_telemetry(), now_s=105.0)
    assert "FALLEN" in overlay.text.content
