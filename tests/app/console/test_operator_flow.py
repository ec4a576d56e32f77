"""The operator's flow on a real viser server (no browser): the status strip, refusals in
words with a way out, commands that carry their limb, picking what is drawn, the step line.

Commands go to a recorder in place of the socket (the link is never started); everything
else is the console's own code on real protocol messages."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import viser

from app import protocol
from app.console._cluster_choices import cluster_choices, nearest_graspable
from app.console._refusals import advise, fault_advice
from app.console._robot_link import RobotLink
from app.console._status_strip import STUCK_AFTER_S, StripState, strip_markdown
from app.console._teleop_app import STOPPED_AFTER_S, ActiveStep, TeleopApp
from app.console._teleop_panel import wall_axes
from app.console._terrain_map import TerrainMap


@pytest.fixture
def viser_server(port: int) -> Iterator[viser.ViserServer]:
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    yield server
    server.stop()


def _map() -> TerrainMap:
    """A flat patch: a graspable disc at x = +0.1 (score 95) and a high-scoring but not
    graspable disc at x = -0.1 (score 85); one cluster on each (the second scores 0: it
    lies off the rock)."""
    xs, ys = np.meshgrid(np.linspace(-0.2, 0.2, 81), np.linspace(-0.2, 0.2, 81))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1).astype(np.float32)
    score = np.full(len(pts), 30.0)
    score[np.hypot(pts[:, 0] - 0.1, pts[:, 1]) < 0.02] = 95.0
    score[np.hypot(pts[:, 0] + 0.1, pts[:, 1]) < 0.02] = 85.0
    clusters = np.array([[0.1, 0.0, 0.0], [0.0, 0.0, 0.5]], np.float32)
    return TerrainMap(scan_points=pts, points=pts, score_percent=score, graspable=score > 90,
                      clusters=clusters, voxel_size_m=0.005)


def _telemetry(swing: str = "limb_0", grips: tuple[str, ...] = ("open", "gripped", "gripped",
               "gripped"), *, primitive: dict[str, Any] | None = None, faults: tuple = (),
               last_event: str = "", foot0: tuple[float, float, float] = (0.05, 0.0, 0.0),
               margin: float | None = 0.0412) -> protocol.Telemetry:
    limbs = [{"limb": f"limb_{i}", "contact": g == "gripped", "grip": g,
              "foot_world_m": foot0 if i == 0 else (0.0, 0.1 * i, 0.0)}
             for i, g in enumerate(grips)]
    return protocol.Telemetry.model_validate({
        "seq": 1, "time_s": 0.0, "joints": [], "limbs": limbs, "swing_limb": swing,
        "stability_margin_m": margin, "primitive": primitive, "faults": list(faults),
        "last_event": last_event, "T_world_base": np.eye(4).tolist(),
    }, strict=False)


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


# ---------------------------------------------------------------- words


def test_refusals_say_why_and_what_to_press() -> None:
    lease = advise("release", "no_lease", "send take_control with the token to command")
    assert "Take control" in lease.next and "take_control" in lease.way_out
    assert "take_control with the token" not in lease.why  # no wire words in the reason
    stuck = advise("release", "limb_not_gripping", "limb_0 is closing; nothing to release",
                   "limb_0")
    assert stuck.way_out == ("grip_again", "release_again") and "Grip again" in stuck.next
    base = advise("move_base", "too_few_grips", "the base moves only with all four ...")
    assert "all four grippers" in base.why and "Grip" in base.next
    assert advise("set_foothold", "stability", "m").why.startswith("the robot would be")
    stalled = advise("release", "fault", "fault on bus (no fresh servo readings for 3.8 s): "
                     "motion is stopped until it is recovered", "limb_0")
    assert "nothing to reboot" in stalled.next and "reboot that servo" not in stalled.next
    assert advise("x", "something_new", "the robot's words").why == "the robot's words"


def test_a_host_stall_is_not_a_servo_to_reboot() -> None:
    """Issue #10 item 9: 'no fresh servo readings' was reported as 'reboot the servo'."""
    stall = fault_advice(protocol.FaultReport(
        source="bus", code="no fresh servo readings for 2.3 s",
        message="bus: no fresh servo readings for 2.3 s (reboot the servo once ...)"))
    assert "nothing to reboot" in stall.next and "fell behind" in stall.why
    servo = fault_advice(protocol.FaultReport(source="limb_1_wrist", code="overload",
                                              message="x"))
    assert "reboot limb_1_wrist" in servo.next and "limb_1's load" in servo.next
    fall = fault_advice(protocol.FaultReport(source="base", code="fall", message="x"))
    assert "fall" in fall.why and "Grip again" in fall.next
    slip = fault_advice(protocol.FaultReport(source="limb_2", code="grip_slipped",
                                             message="x"))
    assert "Release again (limb_2)" in slip.next


def test_strip_shows_grips_swing_margin_with_its_limit_and_motion() -> None:
    t = _telemetry(primitive={"name": "swing:lift", "limb": "limb_0", "progress": 0.25})
    text = strip_markdown(t, StripState(), 0.0)
    assert "**▶ 0 front-left**" in text and "⚪ **open**" in text and "🟢 **gripping**" in text
    assert "41 mm** (limit 20 mm, ok)" in text and "centre of mass" in text
    assert "swing:lift** limb_0 25 %" in text
    low = strip_markdown(_telemetry(margin=0.011), StripState(), 0.0)
    assert "below the limit" in low
    assert "unknown_new_state" in strip_markdown(
        _telemetry(grips=("open", "gripped", "gripped", "gripped")).model_copy(update={
            "limbs": (protocol.LimbTelemetry.model_construct(
                limb="limb_0", contact=False, grip="unknown_new_state"),)}),
        StripState(), 0.0)


def test_faults_stay_on_the_strip_until_acknowledged(app: tuple[TeleopApp, list[Any]]) -> None:
    teleop, _ = app
    fault = {"source": "limb_2_pitch1", "code": "overload", "message": "overload"}
    teleop.strip.update(_telemetry(faults=(fault,)))
    assert "limb_2_pitch1" in teleop.strip.text.content and teleop.strip.acknowledge.visible
    teleop.strip.update(_telemetry())  # the fault cleared (a reboot): still listed
    assert "limb_2_pitch1** (cleared)" in teleop.strip.text.content
    stall = {"source": "bus", "code": "no fresh servo readings for 2.1 s", "message": "m"}
    teleop.strip.update(_telemetry(faults=(stall,)))
    teleop.strip.update(_telemetry(faults=({**stall, "code": "no fresh servo readings for "
                                                     "2.3 s"},)))
    assert teleop.strip.text.content.count("**bus**") == 1  # one stall, listed once
    teleop.strip.update(_telemetry())
    teleop.strip.acknowledge_faults()
    assert "limb_2_pitch1" not in teleop.strip.text.content
    assert not teleop.strip.acknowledge.visible


def test_a_gripper_stuck_closing_offers_grip_and_release_again(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    teleop, sent = app
    closing = _telemetry(grips=("closing", "gripped", "gripped", "gripped"))
    t0 = time.monotonic()
    teleop.strip.update(closing, t0)
    assert not teleop.strip.buttons["grip_again"].visible
    teleop.strip.update(closing, t0 + STUCK_AFTER_S + 0.5)
    assert teleop.strip.buttons["grip_again"].visible
    assert teleop.strip.buttons["grip_again"].label == "Grip again (limb_0)"
    assert "Grip again" in teleop.strip.text.content
    teleop.teleop.follow_robot_selection("limb_3")  # the selection moved on meanwhile
    teleop.strip._way_out_callback("grip_again")(None)  # type: ignore[arg-type]
    grips = [c for c in sent if isinstance(c, protocol.Grip)]
    assert grips and grips[-1].limb == "limb_0"  # the stuck limb, not the selected one
    # and the robot is told to select limb_0 first, in order
    assert isinstance(sent[-2], protocol.SelectSwingLimb) and sent[-2].limb == "limb_0"


def test_a_refusal_is_on_the_strip_until_a_command_is_accepted(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    teleop, _ = app
    teleop._limb_of["c77"] = "limb_1"
    teleop._on_ack(protocol.Ack(id="c77", command="release", accepted=False, code="stability",
                                message="margin 12 mm < 20 mm without limb_1's grip"),
                   "release")
    text = teleop.strip.text.content
    assert "Release refused (limb_1)" in text and "**Next:**" in text and "12 mm" in text
    teleop._on_ack(protocol.Ack(id="c78", command="grip", accepted=True, message="closing"),
                   "grip")
    assert "refused" not in teleop.strip.text.content and "✔ Grip" in teleop.strip.text.content


# ---------------------------------------------------------------- the limb of a command


def test_stale_telemetry_does_not_undo_the_operators_selection(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    """Issue #10 item 7: Select -> Release sent the release for the previous limb, because
    a telemetry frame from before the selection reset it."""
    teleop, sent = app
    panel = teleop.teleop
    panel.follow_robot_selection("limb_0")
    panel._on_limb_button(type("E", (), {"target": type("T", (), {"value": "2 rear-right"})})())
    panel.follow_robot_selection("limb_0")  # a frame sent before the selection was read
    assert panel.limb_now() == "limb_2"
    panel._on_release(None)  # type: ignore[arg-type]
    release = [c for c in sent if isinstance(c, protocol.Release)][-1]
    assert release.limb == "limb_2"
    assert panel.release.label == "Release limb_2"


def test_a_command_for_another_limb_selects_it_first_and_override_is_once(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    teleop, sent = app
    panel = teleop.teleop
    panel.follow_robot_selection("limb_1")
    panel.override.value = True
    panel.release_limb("limb_3")
    assert [type(c).__name__ for c in sent[-2:]] == ["SelectSwingLimb", "Release"]
    assert sent[-2].limb == "limb_3" and sent[-1].override_min_grips
    assert not panel.override.value  # unticked after one use
    panel.release_limb("limb_3")
    assert isinstance(sent[-1], protocol.Release) and not sent[-1].override_min_grips
    assert not isinstance(sent[-2], protocol.SelectSwingLimb)  # already selected


# ---------------------------------------------------------------- picking what is drawn


def test_a_click_on_a_graspable_marker_takes_the_marker(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    """Issue #10 item 4: a click on a magenta marker took the scan point nearest the camera
    (not graspable); the marker is drawn over the rock, so a ray through it takes it."""
    teleop, _ = app
    marker = teleop.terrain.markers[0]
    # A slanted ray through the marker passes within the pick radius of scan points nearer
    # the camera than the marker's point: the old pick took one of those.
    origin = marker + np.array([0.3, 0.0, 0.3])
    point = teleop.terrain.pick(origin, marker - origin)
    assert point is not None
    np.testing.assert_allclose(point, marker)
    assert teleop.terrain.terrain is not None
    assert teleop.terrain.terrain.score_at(point)[1], "the marker's point is graspable"


def test_up_slope_helper_picks_graspable_points_only(app: tuple[TeleopApp, list[Any]]) -> None:
    teleop, sent = app
    # base x is 'up-slope' with the identity pose; the foot is at x = 0.05.
    teleop._on_telemetry(_telemetry())
    teleop.pick_up_slope(0.04)  # 0.09: inside the graspable disc at 0.1
    previews = [c for c in sent if isinstance(c, protocol.PreviewFoothold)]
    assert previews
    terrain = teleop.terrain.terrain
    assert terrain is not None and terrain.score_at(previews[-1].point_world_m)[1]
    teleop.pick_up_slope(-0.15)  # -0.10: the high-scoring but not graspable disc
    assert len([c for c in sent if isinstance(c, protocol.PreviewFoothold)]) == len(previews)


def test_confirming_a_not_graspable_foothold_takes_a_second_click(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    teleop, sent = app
    message_id = teleop.request_preview((-0.1, 0.0, 0.0))
    assert message_id is not None
    teleop._on_preview(protocol.FootholdPreview(
        id=message_id, limb="limb_0", point_world_m=(-0.1, 0.0, 0.0), reachable=True,
        feasible=True, graspability_score=85.0, graspable=False))
    assert "NOT GRASPABLE" in teleop.teleop.preview.content
    assert teleop.teleop.confirm.label == "Confirm step (NOT graspable)…"
    teleop.confirm_step()
    assert not [c for c in sent if isinstance(c, protocol.SetFoothold)]
    assert teleop.teleop.confirm.label == "Really step onto NOT graspable rock"
    teleop.confirm_step()
    assert [c for c in sent if isinstance(c, protocol.SetFoothold)]


def test_cluster_picker_is_sorted_by_use_in_words_without_zero_entries() -> None:
    terrain = _map()
    foot = np.array([0.05, 0.0, 0.0])
    choices = cluster_choices(terrain, foot, wall_axes(np.eye(4)), "limb_0")
    assert len(choices) == 1  # the cluster off the rock scores 0: not offered
    assert choices[0][1] == ("#1 · 95 % · 50 mm up-slope, 0 mm left of limb_0's foot "
                             "(within a step)")
    far = cluster_choices(terrain, np.array([-0.2, 0.1, 0.0]), wall_axes(np.eye(4)), "limb_1")
    assert "far: " in far[0][1]
    assert nearest_graspable(terrain, (-0.1, 0, 0), max_distance_m=0.03) is None


# ---------------------------------------------------------------- the step line


def _stepping(teleop: TeleopApp) -> ActiveStep:
    active = ActiveStep(1, "limb_0", np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]),
                        time.monotonic())
    teleop._active = teleop._last_step = active
    return active


def test_a_stop_during_the_lift_is_not_called_reached(app: tuple[TeleopApp, list[Any]]) -> None:
    """Issue #10 item 6: 'reached the foothold (7 mm off); press Grip' after STOP in the lift."""
    teleop, sent = app
    _stepping(teleop)
    lifting = _telemetry(primitive={"name": "swing:lift", "limb": "limb_0", "progress": 0.1},
                         foot0=(0.095, 0.0, 0.0))
    teleop._on_telemetry(lifting)
    teleop._show_reach(lifting)
    assert "moving" in teleop.teleop.preview.content
    stopped = _telemetry(foot0=(0.095, 0.0, 0.0), last_event="stopped by the operator")
    teleop._on_telemetry(stopped)
    now = time.monotonic()
    teleop._show_reach(stopped, now_s=now)
    # One frame without the swing is not a stop yet (a running swing between two phases).
    assert "stopped at" not in teleop.teleop.preview.content
    assert not teleop.strip.buttons["resume_step"].visible
    teleop._show_reach(lifting, now_s=now + 0.5)  # ... and there it is again
    teleop._show_reach(stopped, now_s=now + 1.0)
    teleop._show_reach(stopped, now_s=now + 1.0 + STOPPED_AFTER_S - 0.1)
    assert "stopped at" not in teleop.teleop.preview.content
    teleop._show_reach(stopped, now_s=now + 1.0 + STOPPED_AFTER_S + 0.1)
    text = teleop.teleop.preview.content
    assert "reached" not in text and "stopped at 10 % of its swing" in text
    assert "stopped by the operator" in text
    assert teleop.strip.buttons["resume_step"].visible
    teleop.strip._way_out_callback("resume_step")(None)  # type: ignore[arg-type]
    steps = [c for c in sent if isinstance(c, protocol.SetFoothold)]
    assert steps and steps[-1].point_world_m == (0.1, 0.0, 0.0)


def test_a_swing_not_yet_seen_is_not_called_stopped(app: tuple[TeleopApp, list[Any]]) -> None:
    """Issue #10 item 6: 'stopped 106 mm from the foothold' while the swing had not begun."""
    teleop, _ = app
    _stepping(teleop)
    still = _telemetry(foot0=(0.0, 0.0, 0.0))
    teleop._show_reach(still)
    assert "starting its swing" in teleop.teleop.preview.content
    done = _telemetry(primitive={"name": "swing:descend", "limb": "limb_0", "progress": 1.0},
                      foot0=(0.1, 0.0, 0.004))
    teleop._on_telemetry(done)
    arrived = _telemetry(foot0=(0.1, 0.0, 0.004))
    teleop._on_telemetry(arrived)
    teleop._show_reach(arrived)
    assert "reached the foothold** (4 mm off); press **Grip limb_0**" in \
        teleop.teleop.preview.content


# ---------------------------------------------------------------- the camera


def _clearance(camera: np.ndarray, target: np.ndarray, foot: np.ndarray,
               away: np.ndarray) -> float:
    """Smallest distance [m] between the sightline camera→target and the limb's gripper,
    taken as the segment from the foot 0..100 mm out of the wall."""
    ts = np.linspace(0.0, 1.0, 400)[:, None]
    sight = camera + (target - camera) * ts
    grip = foot + away * np.linspace(0.0, 0.10, 50)[:, None]
    return float(np.min(np.linalg.norm(sight[:, None, :] - grip[None, :, :], axis=2)))


def test_the_climbing_view_sees_the_terrain_up_slope_of_a_foot() -> None:
    """Issue #10 item 3: from the old default view (out of the wall and down-slope) the
    terrain 20–110 mm up-slope of a foot was hidden under its own gripper."""
    from app.console._camera import above_behind  # noqa: PLC0415

    axes = wall_axes(None)  # the 60° wall
    foot = np.array([0.1, 0.2, 0.3])
    for ahead_mm in (20, 50, 110):
        target = foot + axes["up-slope"] * ahead_mm / 1000
        camera, _ = above_behind(foot, axes, 0.9)
        assert _clearance(camera, target, foot, axes["away"]) > 0.012, ahead_mm
    # the old view: 0.9 m mostly out of the wall, tilted to look up the wall from below
    old = foot + (axes["away"] * 0.9 + axes["down-slope"] * 0.45) * 0.9
    target = foot + axes["up-slope"] * 0.05
    assert _clearance(old, target, foot, axes["away"]) < 0.012


def test_a_release_stopped_half_way_offers_release_again(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    """Seen in the gait test at load 20: a host stall froze a release, the gripper closed
    again, and the strip still said the release was accepted."""
    teleop, sent = app
    teleop._on_telemetry(_telemetry(grips=("gripped",) * 4))
    teleop._limb_of["c5"] = "limb_0"
    teleop._on_ack(protocol.Ack(id="c5", command="release", accepted=True, message="ok"),
                   "release")
    teleop._watch_release(_telemetry(grips=("opening", "gripped", "gripped", "gripped")))
    assert not teleop.strip.buttons["release_again"].visible
    teleop._watch_release(_telemetry(grips=("gripped",) * 4, last_event=(
        "servo fault on bus (no fresh servo readings for 2.1 s): motion stopped")))
    assert teleop.strip.buttons["release_again"].visible
    assert "did not finish" in teleop.strip.text.content
    teleop.strip._way_out_callback("release_again")(None)  # type: ignore[arg-type]
    assert isinstance(sent[-1], protocol.Release) and sent[-1].limb == "limb_0"


# ---------------------------------------------------------------- grip truth (#11)


def _with_limb0(t: protocol.Telemetry, **fields: Any) -> protocol.Telemetry:
    limbs = list(t.limbs)
    limbs[0] = limbs[0].model_copy(update=fields)
    return t.model_copy(update={"limbs": tuple(limbs)})


def test_the_grip_and_its_pull_test_show_as_a_step_with_its_result(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    teleop, sent = app
    teleop.teleop.pull_test_limb("limb_0")
    assert isinstance(sent[-1], protocol.PullTest) and sent[-1].limb == "limb_0"
    teleop._limb_of["c9"] = "limb_0"
    teleop._on_ack(protocol.Ack(id="c9", command="grip", accepted=True, message="closing"),
                   "grip")
    base = _telemetry(grips=("unverified", "verified", "verified", "verified"))
    testing = _with_limb0(base.model_copy(update={"primitive": protocol.PrimitiveStatus(
        name="pull_test", limb="limb_0", progress=0.5, detail="step 2/4: foot moved 0.3 mm")}),
        grip_reason="closed on rock, firm bite")
    teleop._watch_grip(testing)
    teleop.strip.update(testing)
    text = teleop.strip.text.content
    assert "**pull test** 50 % (step 2/4: foot moved 0.3 mm)" in text
    assert "⏳ running 50 %" in text and "🟡 **unverified**" in text
    passed = _with_limb0(base, grip="verified", pull_test="passed",
                         grip_reason="pull test passed: foot moved 0.4 mm")
    teleop._watch_grip(passed)
    teleop.strip.update(passed)
    assert "limb_0: **verified** (pull test passed: foot moved 0.4 mm)" in \
        teleop.strip.text.content
    assert "✔ passed" in teleop.strip.text.content


def test_a_failed_pull_test_says_slipped_and_offers_release(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    teleop, sent = app
    teleop._limb_of["c9"] = "limb_0"
    teleop._on_ack(protocol.Ack(id="c9", command="grip", accepted=True), "grip")
    slipped = _with_limb0(_telemetry(grips=("slipped", "verified", "verified", "verified")),
                          pull_test="failed", grip_reason="pull test failed: foot moved 6 mm")
    teleop._watch_grip(slipped)
    teleop.strip.update(slipped)
    text = teleop.strip.text.content
    assert "🔴 **SLIPPED**" in text and "✘ **FAILED**" in text
    assert "Grip of limb_0 does not hold" in text and "foot moved 6 mm" in text
    assert teleop.strip.buttons["release_again"].visible


def test_operator_directions_follow_the_wall_frame_of_the_welcome() -> None:
    from graspability import WallFrame  # noqa: PLC0415

    axes = wall_axes(np.eye(4), WallFrame(45.0))
    np.testing.assert_allclose(axes["up-slope"], (0, np.sqrt(0.5), np.sqrt(0.5)))
    np.testing.assert_allclose(axes["away"], (0, -np.sqrt(0.5), np.sqrt(0.5)))
    np.testing.assert_allclose(axes["left"], (-1, 0, 0), atol=1e-12)


def test_a_grip_the_robot_let_go_after_its_failed_pull_test_says_pick_another(
    app: tuple[TeleopApp, list[Any]],
) -> None:
    """Seen in the gait cycle: limb_3's pull test failed ('the foot slid') and the robot
    opened the gripper; the strip said only 'limb_3: open' and the operator waited."""
    teleop, _ = app
    teleop._limb_of["c9"] = "limb_0"
    teleop._on_ack(protocol.Ack(id="c9", command="grip", accepted=True), "grip")
    still_open = _telemetry(grips=("open", "verified", "verified", "verified"))
    teleop._watch_grip(still_open)  # the close has not started yet: keep watching
    assert teleop._grip_watch == "limb_0"
    assert "starting to close" in teleop.strip.state.step_line
    teleop._watch_grip(_with_limb0(still_open, grip="closing"))
    event = "limb_0 pull test failed: the foot slid: foot moved 8.2 mm for a goal of 2.0 mm"
    let_go = _with_limb0(still_open.model_copy(update={"last_event": event}),
                         pull_test="failed")
    teleop._watch_grip(let_go)
    teleop.strip.update(let_go)
    text = teleop.strip.text.content
    assert "Grip of limb_0 did not hold" in text and "foot moved 8.2 mm" in text
    assert "pick another foothold" in text and teleop._grip_watch is None
