"""The wire protocol: valid messages round-trip, every kind of bad input gets its refusal code."""

from __future__ import annotations

import json
import math

import pytest

from app import protocol as p
from robot.control import GRIP_STATES


def _foothold(**overrides: object) -> str:
    message: dict[str, object] = {
        "type": "set_foothold",
        "id": "c-1",
        "limb": "limb_2",
        "point_world_m": [0.1, -0.2, 0.3],
        "normal_world": [0.0, -math.sin(math.radians(60)), math.cos(math.radians(60))],
    }
    message.update(overrides)
    return json.dumps(message)


def test_names_follow_the_architecture_contract() -> None:
    assert len(p.JOINT_NAMES) == 20
    assert p.JOINT_NAMES[:5] == (
        "limb_0_yaw", "limb_0_pitch1", "limb_0_pitch2", "limb_0_wrist", "limb_0_gripper"
    )
    assert p.LIMB_NAMES == ("limb_0", "limb_1", "limb_2", "limb_3")


def test_valid_foothold_parses_and_normal_is_renormalised() -> None:
    message = p.parse_client_message(_foothold(normal_world=[0.0, 0.0, 1.0009]))
    assert isinstance(message, p.SetFoothold)
    assert message.limb == "limb_2"
    assert message.normal_world == pytest.approx((0.0, 0.0, 1.0))


@pytest.mark.parametrize(
    ("raw", "code"),
    [
        ("not json", p.RefusalCode.MALFORMED),
        ("[1, 2]", p.RefusalCode.MALFORMED),
        ('{"id": "x"}', p.RefusalCode.MALFORMED),
        ('{"type": "fly", "id": "x"}', p.RefusalCode.UNKNOWN_TYPE),
        (_foothold(limb="limb_4"), p.RefusalCode.INVALID_VALUE),
        (_foothold(normal_world=[0.0, 0.0, 0.5]), p.RefusalCode.INVALID_VALUE),
        (_foothold(normal_world=[0.0, 0.0, 0.0]), p.RefusalCode.INVALID_VALUE),
        (_foothold(point_world_m=[0.0, 0.0, 1e6]), p.RefusalCode.INVALID_VALUE),
        (_foothold(point_world_m=[0.0, "0", 0.0]), p.RefusalCode.INVALID_VALUE),
        (_foothold(point_world_m=[0.0, 0.0]), p.RefusalCode.INVALID_VALUE),
        (_foothold(extra=1), p.RefusalCode.INVALID_VALUE),
        (_foothold(id=""), p.RefusalCode.INVALID_VALUE),
        ('{"type": "set_foothold", "id": "c", "limb": "limb_0", "point_world_m": [0, 0, NaN],'
         ' "normal_world": [0, 0, 1]}', p.RefusalCode.INVALID_VALUE),
        ('{"type": "jog_limb", "id": "j", "limb": "limb_0", "velocity_world_m_s": [0.04, 0.04, 0]}',
         p.RefusalCode.INVALID_VALUE),
        ('{"type": "jog_limb", "id": "j", "limb": "limb_0", "velocity_world_m_s": [1, 0, 0]}',
         p.RefusalCode.INVALID_VALUE),
        ('{"type": "move_base", "id": "m", "displacement_world_m": [0.08, 0.08, 0]}',
         p.RefusalCode.INVALID_VALUE),
        ('{"type": "move_base", "id": "m", "displacement_world_m": [0.01, 0, 0], "duration_s": 0}',
         p.RefusalCode.INVALID_VALUE),
        ('{"type": "torque_off", "id": "t", "confirm": false}', p.RefusalCode.INVALID_VALUE),
        ('{"type": "torque_off", "id": "t"}', p.RefusalCode.INVALID_VALUE),
        ('{"type": "release", "id": "r", "limb": "limb_0", "override_min_grips": "yes"}',
         p.RefusalCode.INVALID_VALUE),
        ('{"type": "reboot_joint", "id": "r", "joint": "limb_0_elbow"}',
         p.RefusalCode.INVALID_VALUE),
        ('{"type": "stop"}', p.RefusalCode.INVALID_VALUE),
        ('{"type": "hello", "version": "1"}', p.RefusalCode.INVALID_VALUE),
        ("x" * 20_000, p.RefusalCode.MALFORMED),
    ],
)
def test_bad_messages_get_their_code(raw: str, code: p.RefusalCode) -> None:
    with pytest.raises(p.ProtocolError) as caught:
        p.parse_client_message(raw)
    assert caught.value.code is code
    assert str(caught.value)


def test_refusal_keeps_the_id_when_it_can_be_read() -> None:
    with pytest.raises(p.ProtocolError) as caught:
        p.parse_client_message(_foothold(id="keep-me", limb="limb_9"))
    assert caught.value.message_id == "keep-me"
    assert caught.value.message_type == "set_foothold"
    assert "limb" in str(caught.value)


def test_every_command_type_round_trips() -> None:
    commands: list[p.Hello | p.Command] = [
        p.Hello(version=p.PROTOCOL_VERSION, token="t", observe=True),
        p.TakeControl(id="a", token="t"),
        p.SelectSwingLimb(id="b", limb="limb_1"),
        p.SetFoothold(id="c", limb="limb_0", point_world_m=(0, 0, 0), normal_world=(0, 0, 1)),
        p.PreviewFoothold(id="d", limb="limb_3", point_world_m=(1, 2, 3), normal_world=(1, 0, 0)),
        p.JogLimb(id="e", limb="limb_2", velocity_world_m_s=(0.01, 0.0, -0.01)),
        p.MoveBase(id="f", displacement_world_m=(0.05, 0, 0)),
        p.Grip(id="g", limb="limb_0"),
        p.Release(id="h", limb="limb_0", override_min_grips=True),
        p.Stop(id="i"),
        p.TorqueOff(id="j", confirm=True),
        p.TorqueOn(id="j2"),
        p.RebootJoint(id="k", joint="limb_3_gripper"),
        p.Heartbeat(id="l"),
        p.PullTest(id="m", limb="limb_2"),
        # planner (#12)
        p.SuggestFootholds(id="m2", limb="limb_2", up_m=0.2, count=2),
        p.PlanClimb(id="n", goal_world_m=(0.0, 0.5, 0.8), max_steps=12),
        p.ExecutePlan(id="o", mode="step"),
        p.PlanControl(id="q", action="resume"),
    ]
    assert {c.type for c in commands} == p.CLIENT_TYPES
    for command in commands:
        assert p.parse_client_message(p.encode(command)) == command


def test_server_messages_round_trip() -> None:
    telemetry = p.Telemetry(
        seq=3,
        time_s=0.06,
        joints=(p.JointTelemetry(name="limb_0_yaw", position_rad=0.1, velocity_rad_s=0.0,
                                 current_a=0.2, torque_nm=1.5, torque_margin_nm=20.0),),
        faults=(p.FaultReport(source="limb_0_pitch1", code="overload", message="overload"),),
        T_world_base=((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0.1), (0, 0, 0, 1)),
        limbs=(p.LimbTelemetry(limb="limb_0", contact=True, grip="verified", bite="firm",
                               pull_test="passed", grip_reason="pull test passed"),),
        primitive=p.PrimitiveStatus(name="swing", limb="limb_0", progress=0.5),
    )
    messages = [
        telemetry,
        p.Welcome(session_id="s", role="observer", telemetry_rate_hz=50.0),
        p.HelloRefused(code="wrong_version", message="no"),
        p.LeaseState(role="controller", controlled=True),
        p.Ack(id="x", command="stop", accepted=True),
        p.FootholdPreview(id="d", limb="limb_0", point_world_m=(0, 0, 0), reachable=False,
                          feasible=False, code="unreachable", message="too far"),
    ]
    for message in messages:
        assert p.parse_server_message(p.encode(message)) == message


def test_planner_messages_are_bounded_and_round_trip() -> None:
    """Planner requests (#12): goals and step counts are bounded before any work is done."""
    for raw in ('{"type":"plan_climb","id":"a","up_m":50}',
                '{"type":"plan_climb","id":"a","max_steps":1000}',
                '{"type":"suggest_footholds","id":"a","limb":"limb_9"}',
                '{"type":"execute_plan","id":"a","mode":"fly"}',
                '{"type":"plan_control","id":"a","action":"skip"}'):
        with pytest.raises(p.ProtocolError) as caught:
            p.parse_client_message(raw)
        assert caught.value.code is p.RefusalCode.INVALID_VALUE
    plan = p.ClimbPlan(id="a", goal_world_m=(0.0, 0.1, 0.2), steps=(
        p.PlannedStep(kind="swing", limb="limb_1", point_world_m=(0.1, 0.2, 0.3),
                      normal_world=(0.0, 0.0, 1.0), stability_margin_m=0.3),
        p.PlannedStep(kind="base", displacement_world_m=(0.0, 0.05, 0.0))),
        stopped_because="step limit (2) reached")
    assert p.parse_server_message(p.encode(plan)) == plan
    telemetry = p.Telemetry(seq=1, time_s=0.0, joints=(), climb=p.ClimbProgress(
        phase="paused", mode="run", pause_reason="STOP from the operator"))
    assert p.parse_server_message(p.encode(telemetry)) == telemetry



def test_grip_states_are_robot_controls_vocabulary() -> None:
    assert tuple(p.GRIP_STATES) == tuple(GRIP_STATES)
    assert set(p.GRIP_STATES) <= set(p.GripState.__args__)  # type: ignore[attr-defined]
    # a closed grip is either waiting for its pull test or verified by one; nothing else holds
    assert {"unverified", "verified", "slipped"} <= set(p.GRIP_STATES)
    assert "gripped" not in p.GRIP_STATES
