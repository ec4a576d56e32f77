"""The high-level controller without a bus: checks, primitives and perfect servo tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot.control import commands as cmd
from robot.control._high_level import BusRequest, ControlView, HighLevelController
from robot.control._primitives import ServoReading
from robot.control._sag import free_limb_sag_offset
from robot.control._settings import ControlSettings
from robot.control._task_space import point_base_to_world
from robot.control.safety import SafetyLimits
from robot.kinematics import limb_forward
from robot.sim._compliance import (
    DEFAULT_P_GAIN,
    ClosedChain,
    JointSprings,
    horn_stiffness_nm_per_rad,
)

LIMBS = cmd.LIMB_NAMES


def wall_pose(incline_deg: float = 60.0, standoff_m: float = 0.1714) -> np.ndarray:
    """``T_world_base`` of a base on the wall: x up-slope, z out of the wall (architecture.md)."""
    a = math.radians(incline_deg)
    x = np.array([0.0, math.cos(a), math.sin(a)])
    z = np.array([0.0, -math.sin(a), math.cos(a)])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = standoff_m * z
    return T


T_WALL = wall_pose()


def _v(vector) -> tuple[float, float, float]:
    """A 3-vector as the tuple the commands store."""
    x, y, z = (float(c) for c in vector)
    return (x, y, z)


def _positions(description, gripper_rad=0.0):
    positions: dict[str, float] = {}
    for limb in description.limbs:
        nominal = limb.nominal_stance.as_array().tolist()
        positions.update(zip(limb.joint_names, nominal, strict=True))
        positions[limb.gripper_name] = gripper_rad
    return positions


def _springs(description, spec, q_motor):
    """The world's servo springs of one limb about ``q_motor`` (robot/sim/_compliance.py)."""
    stiffness, limits = [], []
    for joint in spec.joints:
        stall = description.servo_model(joint.model).stall_torque_nm
        horn = horn_stiffness_nm_per_rad(stall, DEFAULT_P_GAIN)
        stiffness.append(horn * joint.reduction ** 2 * joint.efficiency)
        limits.append(stall * joint.reduction * joint.efficiency)
    return JointSprings(np.asarray(q_motor, dtype=float), np.array(stiffness), np.array(limits))


def _view(description, positions, grip=None, now_s=0.0, **kwargs):
    grip = grip or dict.fromkeys(LIMBS, "verified")
    return ControlView(now_s, dict(positions), T_WALL, grip, **kwargs)


def _sag_like_the_world(description, positions, limb):
    """Make ``limb`` hang from its goals in ``positions`` as the simulated world's compliant
    servos hold a free limb under its own weight (the controller's goals carry the offset
    that cancels the sag, ``robot/control/_sag.py``)."""
    spec = description.limb(limb)
    world = ClosedChain(description, np.array(ControlSettings().gravity_world))
    goals = np.array([positions[j] for j in spec.joint_names])
    sagged, _, _ = world.swing_angles(spec, _springs(description, spec, goals), T_WALL[:3, :3])
    positions.update(zip(spec.joint_names, sagged.tolist(), strict=True))


def _run(controller, positions, t0, t1, dt=0.01, *, free=None):
    """Servos that reach every goal at once; the ``free`` limb's sag as the world's."""
    t = t0
    while t <= t1:
        measured = {n: ServoReading(q) for n, q in positions.items()}
        positions.update(controller.step(t, measured))
        if free is not None:
            _sag_like_the_world(description=controller.description, positions=positions,
                                limb=free)
        t += dt
    return t


def _foot_world(description, positions, limb, T=T_WALL):
    spec = description.limb(limb)
    q = [positions[j] for j in spec.joint_names]
    return point_base_to_world(T, limb_forward(spec, q).foot_in_base)


@pytest.fixture
def hlc(description):
    return HighLevelController(description, ControlSettings())


def test_release_needs_selection_then_respects_the_grip_rules(description, hlc):
    positions = _positions(description)
    view = _view(description, positions)
    assert hlc.submit(cmd.Release("limb_0"), view).code == "limb_not_selected"
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    result = hlc.submit(cmd.Release("limb_0"), view)
    assert result.accepted, result.message
    assert hlc.intent["limb_0"] == "open" and "limb_0" in hlc.grippers


def test_release_refused_with_three_grips_unless_overridden(description, hlc):
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    view = _view(description, positions, grip=grip)
    hlc.submit(cmd.SelectSwingLimb("limb_1"), view)
    refused = hlc.submit(cmd.Release("limb_1"), view)
    assert refused.code == "too_few_grips" and "unless you override" in refused.message
    assert "limb_1" not in hlc.grippers and hlc.intent["limb_1"] is None  # nothing changed
    # the override lifts the count rule only, never the stability check: two grips are refused
    overridden = hlc.submit(cmd.Release("limb_1", override=True), view)
    assert overridden.code == "stability" and "without limb_1" in overridden.message
    assert "limb_1" not in hlc.grippers


def test_release_refused_when_the_margin_left_is_too_small(description):
    strict = HighLevelController(
        description, ControlSettings(safety=SafetyLimits(min_stability_margin_m=0.6))
    )
    view = _view(description, _positions(description))
    strict.submit(cmd.SelectSwingLimb("limb_2"), view)
    result = strict.submit(cmd.Release("limb_2"), view)
    assert result.code == "stability" and "without limb_2" in result.message


def test_swing_reaches_the_foothold(description, hlc):
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    start = _foot_world(description, positions, "limb_0")
    up_slope = T_WALL[:3, 0]
    target = start + 0.04 * up_slope
    normal = T_WALL[:3, 2]
    view = _view(description, positions, grip)
    swing = cmd.SetFoothold("limb_0", _v(target), _v(normal))
    assert hlc.submit(swing, view).code == "limb_not_selected"
    hlc.submit(cmd.SelectSwingLimb("limb_0"), view)
    result = hlc.submit(swing, view)
    assert result.accepted, result.message
    assert hlc.submit(cmd.MoveBase((0, 0.01, 0)), view).code == "busy"
    peak_lift = 0.0
    t = 0.0
    while hlc.motion is not None and t < 20:
        measured = {n: ServoReading(q) for n, q in positions.items()}
        positions.update(hlc.step(t, measured))
        _sag_like_the_world(description, positions, "limb_0")
        foot = _foot_world(description, positions, "limb_0")
        peak_lift = max(peak_lift, float((foot - start) @ normal))
        t += 0.01
    assert hlc.motion is None and t < 20
    assert np.linalg.norm(_foot_world(description, positions, "limb_0") - target) < 1e-4
    assert peak_lift == pytest.approx(ControlSettings().swing_clearance_m, abs=2e-3)
    # the stance limbs did not move
    for limb in ("limb_1", "limb_2", "limb_3"):
        q = [positions[j] for j in description.limb(limb).joint_names]
        assert np.allclose(q, description.limb(limb).nominal_stance.as_array())


def test_swing_to_an_unreachable_foothold_is_refused_and_nothing_moves(description, hlc):
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    view = _view(description, positions, grip)
    hlc.submit(cmd.SelectSwingLimb("limb_0"), view)
    far = _foot_world(description, positions, "limb_0") + 0.5 * T_WALL[:3, 0]
    result = hlc.submit(cmd.SetFoothold("limb_0", _v(far), _v(T_WALL[:3, 2])), view)
    assert result.code in {"unreachable", "joint_limit"} and "limb_0" in result.message
    assert hlc.motion is None


def test_a_gripping_limb_cannot_swing_or_jog(description, hlc):
    view = _view(description, _positions(description))
    hlc.submit(cmd.SelectSwingLimb("limb_3"), view)
    foot = _foot_world(description, _positions(description), "limb_3")
    assert hlc.submit(cmd.SetFoothold("limb_3", _v(foot), (0, 0, 1)), view).code == "limb_gripping"
    assert hlc.submit(cmd.JogLimb("limb_3", (0, 0.01, 0)), view).code == "limb_gripping"


def test_jog_moves_the_foot_in_world_and_expires(description, hlc):
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    view = _view(description, positions, grip)
    hlc.submit(cmd.SelectSwingLimb("limb_0"), view)
    assert hlc.submit(cmd.JogLimb("limb_0", (0.0, 0.0, 0.2)), view).code == "too_fast"
    start = _foot_world(description, positions, "limb_0")
    assert hlc.submit(cmd.JogLimb("limb_0", (0.0, 0.0, 0.02)), view).accepted
    _run(hlc, positions, 0.0, 1.0, free="limb_0")
    moved = _foot_world(description, positions, "limb_0") - start
    assert hlc.motion is None  # expired
    assert moved == pytest.approx([0.0, 0.0, 0.02 * 0.5], abs=3e-4)


def test_move_base_keeps_the_feet_fixed_in_the_world(description, hlc):
    positions = _positions(description)
    before = {limb: _foot_world(description, positions, limb) for limb in LIMBS}
    view = _view(description, positions)
    displacement = 0.02 * T_WALL[:3, 0]
    result = hlc.submit(cmd.MoveBase(_v(displacement)), view)
    assert result.accepted, result.message
    _run(hlc, positions, 0.0, 30.0, dt=0.05)
    assert hlc.motion is None
    T_after = T_WALL.copy()
    T_after[:3, 3] += displacement
    for limb in LIMBS:
        after = _foot_world(description, positions, limb, T_after)
        assert np.linalg.norm(after - before[limb]) < 1e-6


def test_a_base_move_starts_from_the_held_goals_and_moves_them_by_the_path(description, hlc):
    """Loaded stance servos stand off their goals (here 35 mrad, as the yaws on the 60° wall):
    the move must not take that standoff out of the goals at its first tick, or the chain's
    load sharing jumps; at its end every goal has moved by the path's change only."""
    positions = _positions(description)
    standoff = {name: (0.035 if name.endswith("_yaw") else 0.005) * (-1) ** i
                for i, name in enumerate(positions) if not name.endswith("_gripper")}
    hlc.step(0.0, {n: ServoReading(q) for n, q in positions.items()})
    hlc.goals.update({name: positions[name] + s for name, s in standoff.items()})
    held = dict(hlc.goals)
    view = _view(description, positions)
    displacement = 0.02 * T_WALL[:3, 0]
    assert hlc.submit(cmd.MoveBase(_v(displacement)), view).accepted
    first = hlc.step(0.0, {n: ServoReading(q) for n, q in positions.items()})
    for name, offset in standoff.items():
        assert first[name] == pytest.approx(held[name], abs=1e-9), name
    path = hlc.motion.segments[-1][1]
    final = dict(zip(hlc.motion.servos, path.goal.tolist(), strict=True))
    start = dict(zip(hlc.motion.servos, path.start.tolist(), strict=True))
    for name in standoff:  # the move changes each goal by what the path changes, no more
        assert hlc.motion.goal[name] - held[name] == pytest.approx(final[name] - start[name],
                                                                    abs=1e-9), name


def test_move_base_needs_all_four_grips(description, hlc):
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_2": "slipped"}
    view = _view(description, _positions(description), grip)
    result = hlc.submit(cmd.MoveBase((0, 0.01, 0)), view)
    assert result.code == "too_few_grips" and "limb_2 slipped" in result.message


def test_stop_freezes_a_swing_where_it_is(description, hlc):
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    view = _view(description, positions, grip)
    hlc.submit(cmd.SelectSwingLimb("limb_0"), view)
    target = _foot_world(description, positions, "limb_0") + 0.04 * T_WALL[:3, 0]
    assert hlc.submit(cmd.SetFoothold("limb_0", _v(target), _v(T_WALL[:3, 2])), view).accepted
    _run(hlc, positions, 0.0, 0.5)
    frozen = dict(positions)
    assert hlc.submit(cmd.Stop(), view).accepted
    _run(hlc, positions, 0.5, 2.0)
    assert positions == pytest.approx(frozen)
    assert hlc.motion is None


def test_torque_off_needs_confirmation(description, hlc):
    view = _view(description, _positions(description))
    assert hlc.submit(cmd.TorqueOff(), view).code == "not_confirmed"
    assert hlc.bus_requests == []
    assert hlc.submit(cmd.TorqueOff(confirm=True, held_by_person=True), view).accepted
    assert hlc.bus_requests == [BusRequest("torque_off")]


def test_faults_stop_motion_commands_and_reboot_needs_the_others_gripping(description, hlc):
    positions = _positions(description)
    faults = {"limb_1_pitch1": ("overload",)}
    view = _view(description, positions, faults=faults)
    assert hlc.submit(cmd.MoveBase((0, 0.01, 0)), view).code == "fault"
    assert hlc.submit(cmd.RebootJoint("limb_1_pitch1"), view).accepted
    assert hlc.bus_requests == [BusRequest("reboot", "limb_1_pitch1")]
    # the faulted limb swings (open) and only limb_0 and limb_3 (the front pair) grip: they do
    # not carry the robot, limb_2 must grip first (docs/architecture.md, "Ways back")
    loose = {**dict.fromkeys(LIMBS, "verified"), "limb_1": "open", "limb_2": "open"}
    refused = hlc.submit(cmd.RebootJoint("limb_1_pitch1"), _view(description, positions, loose,
                                                                  faults=faults))
    assert refused.code == "too_few_grips" and "grip limb_2 first" in refused.message
    assert hlc.submit(cmd.RebootJoint("limb_1_gripper"), view).code == "bad_command"


def test_grip_closes_until_the_current_threshold(description, hlc):
    positions = _positions(description, gripper_rad=-1.2)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    view = _view(description, positions, grip)
    assert hlc.submit(cmd.Grip("limb_0"), view).accepted
    assert hlc.submit(cmd.Grip("limb_0"), view).accepted  # restarting a close is harmless
    measured = {n: ServoReading(q) for n, q in positions.items()}
    hlc.step(0.0, measured)
    goal = hlc.step(1.0, measured)["limb_0_gripper"]
    assert goal > -1.2  # closing (towards 0)
    measured["limb_0_gripper"] = ServoReading(-0.9, hlc.grip_current_a + 0.1)
    held = hlc.step(1.1, measured)["limb_0_gripper"]
    assert held == pytest.approx(-0.9) and "limb_0" not in hlc.grippers


def test_stop_during_a_release_closes_the_gripper_again(description, hlc):
    positions = _positions(description)
    view = _view(description, positions)
    hlc.submit(cmd.SelectSwingLimb("limb_2"), view)
    assert hlc.submit(cmd.Release("limb_2"), view).accepted
    _run(hlc, positions, 0.0, 0.5)
    opened = positions["limb_2_gripper"]
    assert opened < -0.05  # it was opening
    assert hlc.submit(cmd.Stop(), _view(description, positions, now_s=0.5)).accepted
    assert hlc.intent["limb_2"] == "close" and hlc.grippers["limb_2"].name == "grip"
    _run(hlc, positions, 0.5, 10.0)
    assert positions["limb_2_gripper"] == pytest.approx(0.0, abs=0.02)


def test_a_foothold_facing_away_from_the_robot_is_refused(description, hlc):
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    view = _view(description, positions, grip)
    hlc.submit(cmd.SelectSwingLimb("limb_0"), view)
    target = _foot_world(description, positions, "limb_0") + 0.02 * T_WALL[:3, 0]
    result = hlc.submit(cmd.SetFoothold("limb_0", _v(target), _v(-T_WALL[:3, 2])), view)
    assert result.code == "unreachable" and "faces away" in result.message
    assert hlc.motion is None


def test_only_verified_grips_count_for_a_release(description, hlc):
    """A grip waiting for its pull test (or one that failed it) is not support: releasing a
    verified one would leave too little verified support, and is refused with the reason."""
    positions = _positions(description)
    for not_counted in ("unverified", "slipped"):
        grip = {**dict.fromkeys(LIMBS, "verified"), "limb_1": not_counted}
        view = _view(description, positions, grip=grip)
        hlc.submit(cmd.SelectSwingLimb("limb_0"), view)
        refused = hlc.submit(cmd.Release("limb_0"), view)
        assert refused.code == "too_few_grips", refused.message
        assert "limb_2, limb_3" in refused.message and "limb_0" not in hlc.grippers
    # with all four verified the same release goes ahead
    view = _view(description, positions)
    assert hlc.submit(cmd.Release("limb_0"), view).accepted


def test_the_base_moves_only_on_four_verified_grips(description, hlc):
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_3": "unverified"}
    refused = hlc.submit(cmd.MoveBase((0.0, 0.01, 0.0)), _view(description, positions, grip=grip))
    assert refused.code == "too_few_grips" and "limb_3 unverified" in refused.message


def test_a_pull_test_runs_after_a_grip_and_makes_it_verified(description):
    """The pull test primitive loads the limb, and its verdict goes to the estimator's input."""
    hlc = HighLevelController(description, ControlSettings())
    positions = _positions(description)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_2": "unverified"}
    view = _view(description, positions, grip=grip)
    assert hlc.submit(cmd.PullTest("limb_2"), view).accepted
    assert hlc.motion is not None and hlc.motion.name == "pull_test"
    assert hlc.submit(cmd.PullTest("limb_1"), view).code == "busy"
    # a grip that is open cannot be pull-tested
    open_view = _view(description, positions, grip={**grip, "limb_2": "open"})
    assert HighLevelController(description, ControlSettings()).submit(
        cmd.PullTest("limb_2"), open_view).code == "limb_not_gripping"
    # with perfect (stiff, unloaded) servos the foot follows its goal with no load: no hold
    t = 0.0
    while hlc.motion is not None and t < 5.0:
        measured = {n: ServoReading(q, 0.0, 0.0, t) for n, q in positions.items()}
        positions.update(hlc.step(t, measured))
        t += 0.01
    outcome = hlc.pull_results["limb_2"]
    assert not outcome.passed and "no hold" in outcome.reason
    # the foot is back where it was: the goals returned to the start
    nominal = description.limb("limb_2").nominal_stance.as_array()
    q = np.array([positions[j] for j in description.limb("limb_2").joint_names])
    assert np.allclose(q, nominal, atol=1e-6)


def test_a_grip_queues_its_pull_test_by_itself(description):
    hlc = HighLevelController(description, ControlSettings())
    positions = _positions(description, gripper_rad=-1.2566)
    grip = {**dict.fromkeys(LIMBS, "verified"), "limb_0": "open"}
    assert hlc.submit(cmd.Grip("limb_0"), _view(description, positions, grip=grip)).accepted
    t = 0.0
    while "limb_0" in hlc.grippers and t < 20.0:
        measured = {n: ServoReading(q) for n, q in positions.items()}
        positions.update(hlc.step(t, measured))
        t += 0.05
    assert hlc.pull_queue == ["limb_0"]
    hlc.after_estimate(_view(description, positions, now_s=t,
                             grip={**grip, "limb_0": "unverified"}))
    assert hlc.motion is not None and hlc.motion.name == "pull_test"
    assert hlc.motion.limb == "limb_0" and hlc.pull_queue == []


def test_a_release_hands_the_limbs_load_to_the_others_before_its_gripper_opens(description,
                                                                              hlc):
    """The stance's goals stand off the angles by the load; the gripper holds still while
    the limb's goals move to its angles plus what carries its own weight, then it opens."""
    positions = _positions(description)
    measured = {n: ServoReading(q) for n, q in positions.items()}
    hlc.step(0.0, measured)
    names = description.limb("limb_0").joint_names
    standoff = np.array([0.035, -0.02, 0.015, -0.01])
    hlc.goals.update({n: positions[n] + d for n, d in zip(names, standoff, strict=True)})
    view = _view(description, positions)
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    assert hlc.submit(cmd.Release("limb_0"), view).accepted
    unload_s = hlc.settings.release_unload_s
    gripper_start = positions["limb_0_gripper"]
    halfway = hlc.step(0.5 * unload_s, measured)
    assert hlc.primitive.phase == "unloading"
    assert halfway["limb_0_gripper"] == pytest.approx(gripper_start)  # not opening yet
    q = np.array([positions[n] for n in names])
    gravity_base = T_WALL[:3, :3].T @ np.asarray(hlc.settings.gravity_world)
    relaxed = q + free_limb_sag_offset(description, "limb_0", hlc.compliance_rad_per_nm,
                                       gravity_base)(q)
    held = q + standoff
    mid = np.array([halfway[n] for n in names])
    assert np.all(np.abs(mid - 0.5 * (held + relaxed)) < 1e-9)  # smoothstep's middle
    after = hlc.step(unload_s + 0.2, measured)
    assert np.allclose([after[n] for n in names], relaxed, atol=1e-9)
    assert hlc.primitive.phase == "release"
    assert after["limb_0_gripper"] != pytest.approx(gripper_start)  # opening now
    # the other limbs' goals are untouched
    for n in description.limb("limb_1").joint_names:
        assert after[n] == pytest.approx(positions[n])


def test_a_stop_while_the_limb_hands_over_its_load_keeps_the_grip_as_it_was(description, hlc):
    """Stopped before its gripper moved, a release ends without a close: a close judged
    from a gripper that cannot close further would read 'closed on nothing'."""
    positions = _positions(description)
    measured = {n: ServoReading(q) for n, q in positions.items()}
    hlc.step(0.0, measured)
    view = _view(description, positions)
    intent = hlc.intent["limb_0"]
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    assert hlc.submit(cmd.Release("limb_0"), view).accepted
    hlc.step(0.1, measured)
    assert hlc.primitive.phase == "unloading" and hlc.intent["limb_0"] == intent
    assert hlc.submit(cmd.Stop(), _view(description, positions, now_s=0.1)).accepted
    assert "limb_0" not in hlc.grippers and not hlc.unloading
    assert hlc.intent["limb_0"] == intent
    later = hlc.step(1.0, measured)
    assert later["limb_0_gripper"] == pytest.approx(positions["limb_0_gripper"])


def test_no_second_release_while_a_limb_hands_over_its_load(description, hlc):
    """During the hand-over the releasing grip still reads closed and verified: a release of
    another limb then would count it as holding and open two grips at once."""
    positions = _positions(description)
    measured = {n: ServoReading(q) for n, q in positions.items()}
    hlc.step(0.0, measured)
    view = _view(description, positions)
    assert hlc.submit(cmd.SelectSwingLimb("limb_0"), view).accepted
    assert hlc.submit(cmd.Release("limb_0"), view).accepted
    hlc.step(0.1, measured)
    assert hlc.primitive.phase == "unloading"
    assert hlc.submit(cmd.SelectSwingLimb("limb_2"), view).accepted
    refused = hlc.submit(cmd.Release("limb_2", override=True), view)
    assert refused.code == "busy" and "limb_0 is letting go" in refused.message
    assert "limb_2" not in hlc.grippers and hlc.intent["limb_2"] is None
