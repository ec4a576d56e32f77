"""What the operator reads: preview verdicts, limb table, reboot explanation, jog directions."""

from __future__ import annotations

import numpy as np
import pytest

from app import protocol
from app.console._faults_panel import joint_of, reboot_explanation
from app.console._limbs_panel import limbs_markdown
from app.console._teleop_app import preview_markdown
from app.console._teleop_panel import jog_velocity, wall_axes


def _preview(**kw: object) -> protocol.FootholdPreview:
    base: dict[str, object] = dict(id="c1", limb="limb_2", point_world_m=(0.1, 0.2, 0.3),
                                   reachable=True, feasible=True)
    base.update(kw)
    return protocol.FootholdPreview.model_validate(base, strict=False)


def test_preview_feasible_lists_every_margin() -> None:
    text = preview_markdown(_preview(graspability_score=87.4, graspable=True,
                                     stability_margin_m=0.0421, min_torque_margin_nm=3.1,
                                     torque_margins_nm={"limb_1_pitch1": 3.1,
                                                        "limb_0_yaw": 9.0}), None)
    assert "limb_2" in text and "87 %" in text and "(graspable)" in text
    assert "42 mm" in text and "3.10 N·m (limb_1_pitch1)" in text and "FEASIBLE" in text


def test_preview_refused_says_why_and_uses_local_score() -> None:
    text = preview_markdown(_preview(reachable=False, feasible=False, code="unreachable",
                                     message="foot 0.41 m from the shoulder, reach 0.33 m"), 55.0)
    assert "reachable: **no**" in text and "55 %" in text
    # The operator's words first, what to press next, and the robot's figures as detail.
    assert "NOT FEASIBLE**: limb_2's foot cannot get there" in text
    assert "**Next:** pick a foothold nearer the foot" in text
    assert "foot 0.41 m from the shoulder" in text


def test_preview_says_not_graspable_as_loudly_as_feasible() -> None:
    text = preview_markdown(_preview(graspability_score=61.0, graspable=False), None)
    assert text.startswith("### FEASIBLE · NOT GRASPABLE (61 %)")
    assert "FEASIBLE but NOT GRASPABLE" in text
    ok = preview_markdown(_preview(graspability_score=96.0, graspable=True), None)
    assert ok.startswith("### FEASIBLE · GRASPABLE (96 %)")
    # Without the server's verdict, the local map's decides.
    local = preview_markdown(_preview(), 40.0, False)
    assert local.startswith("### FEASIBLE · NOT GRASPABLE (40 %)")


def test_a_closing_limb_preview_offers_grip_not_release() -> None:
    """Issue #10 item 1: 'limb_0 is closing; release it before you swing it' sent the
    operator to Release (refused: not gripping) for minutes; the way out is Grip."""
    text = preview_markdown(_preview(feasible=False, code="limb_gripping",
                                     message="limb_2 is closing; release it before you "
                                             "swing it"), None)
    assert "Grip again" in text


def test_limbs_markdown_marks_swing_limb_and_slip() -> None:
    telemetry = protocol.Telemetry.model_validate({
        "seq": 1, "time_s": 0.0, "joints": [], "stability_margin_m": -0.01,
        "swing_limb": "limb_1",
        "limbs": [{"limb": "limb_0", "contact": True, "grip": "gripped"},
                  {"limb": "limb_1", "contact": False, "grip": "open"},
                  {"limb": "limb_2", "contact": True, "grip": "slipping"}],
    }, strict=False)
    text = limbs_markdown(telemetry)
    assert "**1 rear-left (swing)**" in text and "SLIPPING" in text
    assert "-10 mm" in text and "UNSTABLE" in text


def test_reboot_explanation_and_fault_joint() -> None:
    assert "limb_3's load" in reboot_explanation("limb_3_wrist")
    fault = protocol.FaultReport(source="limb_3_wrist", code="overload", message="x")
    assert joint_of(fault) == "limb_3_wrist"
    assert joint_of(protocol.FaultReport(source="safety", code="s", message="x")) is None


def test_wall_axes_default_and_from_pose() -> None:
    axes = wall_axes(None)
    a = np.deg2rad(60)
    np.testing.assert_allclose(axes["up-slope"], (0, np.cos(a), np.sin(a)))
    np.testing.assert_allclose(axes["away"], (0, -np.sin(a), np.cos(a)))
    np.testing.assert_allclose(np.cross(axes["away"], axes["up-slope"]), axes["left"])
    pose = np.eye(4)
    np.testing.assert_allclose(wall_axes(pose)["right"], (0, -1, 0))


def test_jog_velocity_stays_inside_the_protocol_limit() -> None:
    v = jog_velocity((0, 0, 2), 1.0)
    assert np.linalg.norm(v) < protocol.MAX_JOG_SPEED_M_S
    protocol.JogLimb(id="c1", limb="limb_0", velocity_world_m_s=v)  # validates
    assert jog_velocity((3, 4, 0), 0.01) == pytest.approx((0.006, 0.008, 0.0))
