"""The console apps on a real viser server (no browser): what the handlers do with real
protocol messages, and playback at the cursor."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser

from app import protocol
from app.console._playback_app import PlaybackApp
from app.console._robot_link import RobotLink
from app.console._session import load_session
from app.console._teleop_app import TeleopApp
from app.console._terrain_map import TerrainMap


@pytest.fixture
def viser_server(port: int) -> Iterator[viser.ViserServer]:
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    yield server
    server.stop()


def _plane_map() -> TerrainMap:
    xs, ys = np.meshgrid(np.linspace(-0.2, 0.2, 81), np.linspace(-0.2, 0.2, 81))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1).astype(np.float32)
    score = np.where(np.hypot(pts[:, 0] - 0.1, pts[:, 1]) < 0.02, 95.0, 30.0)
    return TerrainMap(scan_points=pts, points=pts, score_percent=score, graspable=score > 90,
                      clusters=np.array([[0.1, 0.0, 0.0]], np.float32), voxel_size_m=0.005)


@pytest.fixture
def teleop(viser_server: viser.ViserServer) -> Iterator[TeleopApp]:
    # Never started: every command comes back as a 'not connected' refusal.
    link = RobotLink("ws://127.0.0.1:9/ws", "token-123")
    app = TeleopApp(viser_server, link, urdf_text=None, terrain=_plane_map())
    yield app
    app.close()


def test_click_ray_becomes_a_preview_request(teleop: TeleopApp) -> None:
    point = teleop.terrain.pick((0.05, 0.05, 1.0), (0.0, 0.0, -1.0))
    assert point is not None
    np.testing.assert_allclose(point, (0.05, 0.05, 0.0), atol=1e-6)
    teleop.request_preview(point)
    # Not connected: refused at once, in words, and nothing can be confirmed.
    assert "PREVIEW REFUSED" in teleop.teleop.preview.content
    assert "not connected" in teleop.teleop.preview.content
    assert teleop.teleop.confirm.disabled


def test_only_the_current_preview_enables_confirm(teleop: TeleopApp) -> None:
    teleop.request_preview((0.1, 0.0, 0.0))
    current = teleop._preview_id
    assert current is not None
    stale = protocol.FootholdPreview(id="old", limb="limb_0", point_world_m=(0, 0, 0),
                                     reachable=True, feasible=True)
    teleop._on_preview(stale)
    assert teleop.teleop.confirm.disabled
    fresh = protocol.FootholdPreview(id=current, limb="limb_0", point_world_m=(0.1, 0, 0),
                                     reachable=True, feasible=True, stability_margin_m=0.05)
    teleop._on_preview(fresh)
    assert not teleop.teleop.confirm.disabled
    assert "95 %" in teleop.teleop.preview.content  # the local map's score at the point
    assert "50 mm" in teleop.teleop.preview.content


def test_infeasible_preview_keeps_confirm_off_and_confirm_refuses(teleop: TeleopApp) -> None:
    teleop.request_preview((0.0, 0.0, 0.0))
    bad = protocol.FootholdPreview(id=teleop._preview_id or "", limb="limb_0",
                                   point_world_m=(0, 0, 0), reachable=False, feasible=False,
                                   code="unreachable", message="out of reach by 4 cm")
    teleop._on_preview(bad)
    assert teleop.teleop.confirm.disabled
    assert "out of reach by 4 cm" in teleop.teleop.preview.content
    teleop.confirm_step()  # no feasible preview: nothing is sent
    assert not teleop._steps


def test_cluster_pick_previews_the_scan_point_at_the_cluster(teleop: TeleopApp) -> None:
    assert teleop.teleop.clusters.options[1].startswith("#1 · 95 %")
    teleop.pick_cluster(0)
    assert teleop._target is not None
    np.testing.assert_allclose(teleop._target[1], (0.1, 0.0, 0.0), atol=1e-6)
    teleop.pick_cluster(5)  # no such cluster: ignored
    np.testing.assert_allclose(teleop._target[1], (0.1, 0.0, 0.0), atol=1e-6)


def test_accepted_step_is_numbered_on_the_map(teleop: TeleopApp) -> None:
    teleop._steps["c9"] = ("limb_1", (0.1, 0.0, 0.0), np.array([0.0, 0.0, 1.0]))
    teleop._on_ack(protocol.Ack(id="c9", command="set_foothold", accepted=True), "set_foothold")
    assert [s.number for s in teleop.footholds.steps] == [1]
    assert "step 1: limb_1" in teleop.teleop.preview.content


def test_playback_renders_the_cursor(viser_server: viser.ViserServer, tmp_path: Path) -> None:
    from app.server._recorder import SessionRecorder  # noqa: PLC0415

    path = tmp_path / "s.mcap"
    rec = SessionRecorder(path, flush_interval_s=0.1)
    rec.start()
    t0 = 1_700_000_000_000_000_000
    for k in range(21):
        rec.log("/telemetry", protocol.Telemetry(
            seq=k, time_s=0.1 * k, power_total_w=5.0 + k, joints=(),
            limbs=(protocol.LimbTelemetry(limb="limb_0", contact=True,
                                          grip="gripped" if k < 10 else "open"),),
        ), log_time_ns=t0 + k * 100_000_000)
    rec.log("/client/command", {"client": "a", "message": protocol.Release(
        id="c1", limb="limb_0").model_dump(mode="json")}, log_time_ns=t0 + 950_000_000)
    rec.stop()
    app = PlaybackApp(viser_server, load_session(path))
    try:
        app.seek(0.5)
        assert "gripping" in app.limbs.table.content
        assert "no events yet" in app.events.content
        app.seek(1.5)
        assert "| open |" in app.limbs.table.content and "release limb_0" in app.events.content
        assert app.timeline.clock.content.startswith("1.50 / 2.00")
        app.seek(99.0)
        assert app.cursor_s == pytest.approx(2.0)
        app.seek(0.0)
        app.set_playing(True)
        time.sleep(0.6)
        app.set_playing(False)
        assert 0.3 < app.cursor_s < 1.5
    finally:
        app.close()


def test_jog_hold_renews_and_release_sends_zero(viser_server: viser.ViserServer) -> None:
    from app.console._teleop_panel import TeleopPanel  # noqa: PLC0415

    sent: list[object] = []
    ids = iter(range(1000))

    def send(command: object) -> str:
        sent.append(command)
        return "x"

    panel = TeleopPanel(viser_server, send, lambda: f"c{next(ids)}", on_confirm=lambda: None,
                        on_cancel=lambda: None, on_cluster=lambda _i: None,
                        on_select=lambda _l: None, on_step_up=lambda _d: None)
    try:
        hold = panel._jog_callback("up-slope")
        for _ in range(3):  # what viser's on_hold does at 5 Hz while the button is down
            hold(None)  # type: ignore[arg-type]
            time.sleep(0.1)
        jogs = [c for c in sent if isinstance(c, protocol.JogLimb)]
        assert len(jogs) == 3 and all(np.linalg.norm(j.velocity_world_m_s) > 0 for j in jogs)
        time.sleep(0.6)  # released: the watchdog sends one zero velocity, then nothing
        jogs = [c for c in sent if isinstance(c, protocol.JogLimb)]
        assert len(jogs) == 4 and jogs[-1].velocity_world_m_s == (0.0, 0.0, 0.0)
        panel._on_stop(None)  # type: ignore[arg-type]
        assert isinstance(sent[-1], protocol.Stop)
    finally:
        panel.close()


def test_faults_panel_offers_a_reboot_that_says_what_it_does(
    viser_server: viser.ViserServer,
) -> None:
    from app.console._faults_panel import FaultsPanel  # noqa: PLC0415

    asked: list[str] = []
    panel = FaultsPanel(viser_server, on_reboot=asked.append)
    assert not panel.reboot.visible
    overload = protocol.FaultReport(source="limb_1_pitch2", code="overload",
                                    message="overload: the servo turned its torque off")
    panel.update((overload, protocol.FaultReport(source="safety", code="stability",
                                                 message="margin below 20 mm")))
    assert panel.reboot.visible and panel.reboot.label == "Reboot limb_1_pitch2"
    assert "limb_1's load" in panel.explain.content
    assert "margin below 20 mm" in panel.listing.content
    assert panel.joint.options == ("limb_1_pitch2",)  # the safety fault names no servo
    panel._on_click(None)  # type: ignore[arg-type]
    assert asked == ["limb_1_pitch2"]
    panel.update(())
    assert not panel.reboot.visible and panel.listing.content == "no faults"
    watch_only = FaultsPanel(viser_server)  # playback: shows, never reboots
    watch_only.update((overload,))
    assert not watch_only.reboot.visible and "limb_1_pitch2" in watch_only.listing.content
