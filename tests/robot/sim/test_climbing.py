"""The climbing world: grips hold only on the rock, gravity loads the joints, feet stay put."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from graspability import (
    GraspabilityLookup,
    MatchingSettings,
    WallFrame,
    assess,
    load_gripper,
    synthetic_scan_origin,
    synthetic_test_field,
)
from robot import ConfigError, RobotDescription, load_robot_description
from robot.bus import DynamixelBus
from robot.kinematics import (
    foot_torques_for_chain,
    gravity_torques_for_chain,
    limb_chain,
    limb_forward,
    limb_inverse,
)
from robot.sim import ClimbingModel, EmulatedChain

_DESCRIPTION = load_robot_description()
_DT = 0.01  # longer than statics_period_s: every call re-solves


@pytest.fixture(scope="module")
def description() -> RobotDescription:
    return _DESCRIPTION


@dataclass(frozen=True)
class _ScoredWall:
    """A scored terrain as graspability.assess returns it (only the fields the model reads)."""

    points_input: np.ndarray
    score: np.ndarray


def _scored_wall(bad_centre_wall: tuple[float, float], bad_radius_m: float) -> _ScoredWall:
    """Points every 5 mm on the 60 deg wall, score 100 except 0 inside one disc."""
    x_axis, up, _ = wall_axes(60.0)
    grid = np.arange(-0.6, 0.6, 0.005)
    xs, ss = np.meshgrid(grid, grid)
    pts = xs.reshape(-1, 1) * x_axis + ss.reshape(-1, 1) * up
    bad = np.hypot(xs.ravel() - bad_centre_wall[0], ss.ravel() - bad_centre_wall[1]) < bad_radius_m
    return _ScoredWall(pts.astype(np.float32), np.where(bad, 0, 100).astype(np.int32))


def wall_axes(incline_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    wall = WallFrame(incline_deg)
    return wall.x_axis, wall.up_slope, wall.normal


def _horns(model: ClimbingModel) -> dict[int, float]:
    return model.start_horn_positions_rad()


def _enabled() -> dict[int, bool]:
    return {spec.id: True for spec in _DESCRIPTION.motor_specs().values()}


def _set_joint(horns: dict[int, float], name: str, q_rad: float) -> None:
    spec = _DESCRIPTION.motor_specs()[name]
    horns[spec.id] = spec.joint_to_horn(q_rad)


def _set_gripper(horns: dict[int, float], limb: str, closure: float) -> None:
    horns[_DESCRIPTION.limb(limb).gripper_id] = _DESCRIPTION.gripper.horn_for_closure(closure)


def _settle(model: ClimbingModel, horns: dict[int, float], enabled: dict[int, bool] | None = None,
            ticks: int = 10) -> dict[int, float]:
    """Call the model for a few ticks: a big change settles over several (quasi-statics)."""
    loads: dict[int, float] = {}
    for _ in range(ticks):
        loads = model.horn_torques(horns, enabled or _enabled(), _DT)
    return loads


def _q(model: ClimbingModel, limb: str) -> np.ndarray:
    return model.start_joint_positions()[limb]


def test_starts_placed_on_the_wall_all_gripped(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    _, up, n = wall_axes(60.0)
    T = model.base_pose_world()
    # placed flat on the wall, then settled on its compliant servos (a milliradian of sag)
    np.testing.assert_allclose(T[:3, 2], n, atol=2e-3)
    np.testing.assert_allclose(T[:3, 0], up, atol=2e-3)
    for foot in model.foot_positions_world().values():
        assert float(foot @ n) == pytest.approx(0.0, abs=1e-9)
    assert model.grip_states() == {f"limb_{i}": "gripped" for i in range(4)}
    assert not model.fallen
    # the nominal stance is the homing pose: a fresh emulator's centre ticks match it
    np.testing.assert_allclose(list(model.start_positions_tick().values()), 2048.0, atol=1e-3)


def test_loads_balance_gravity_through_the_reducers(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    loads = model.horn_torques(_horns(model), _enabled(), _DT)
    total = sum(model.foot_forces_world().values())
    np.testing.assert_allclose(total, -description.total_mass_kg * model.gravity_world, atol=1e-3)
    # every joint holds what its foot's force and moment and its limb's weight ask (J^T f)
    T = model.base_pose_world()
    g_base = T[:3, :3].T @ model.gravity_world
    forces, moments = model.foot_forces_world(), model.foot_moments_world()
    specs = description.motor_specs()
    for limb in description.limbs:
        chain = limb_chain(limb, model.joint_positions()[limb.name])
        tau = gravity_torques_for_chain(limb, chain, g_base) + foot_torques_for_chain(
            chain, -(T[:3, :3].T @ forces[limb.name]), -(T[:3, :3].T @ moments[limb.name])
        )
        for joint, want in zip(limb.joints, tau, strict=True):
            held = specs[joint.name].horn_torque_to_joint(-loads[joint.id])
            assert held == pytest.approx(float(want), abs=0.02)
    assert abs(loads[specs["limb_1_pitch1"].id]) > 0.05  # gravity really loads the pitch joints


def test_opening_a_gripper_frees_that_foot_and_the_others_carry_the_weight(
    description: RobotDescription,
) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    model.horn_torques(horns, _enabled(), _DT)
    base_before = model.base_pose_world()
    _set_gripper(horns, "limb_0", 0.0)
    model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_0"] == "open"
    forces = model.foot_forces_world()
    assert set(forces) == {"limb_1", "limb_2", "limb_3"}
    np.testing.assert_allclose(
        sum(forces.values()), -description.total_mass_kg * model.gravity_world, atol=1e-6
    )
    # lift the free limb: its foot moves with the base, the base stays where the grips hold it
    q = _q(model, "limb_0")
    foot_before = model.foot_positions_world()["limb_0"]
    _set_joint(horns, "limb_0_pitch1", float(q[1]) + 0.3)
    model.horn_torques(horns, _enabled(), _DT)
    # the base barely moves (the three compliant stance limbs re-share the load)
    np.testing.assert_allclose(model.base_pose_world(), base_before, atol=0.02)
    foot_after = model.foot_positions_world()["limb_0"]
    _, _, n = wall_axes(60.0)
    assert float((foot_after - foot_before) @ n) > 0.03


def test_stance_limbs_move_the_base(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    model.horn_torques(horns, _enabled(), _DT)
    before = model.base_pose_world()
    # the same small change on all four limbs: a symmetric push straight out of the wall
    for limb in description.limbs:
        q = _q(model, limb.name)
        new_q = q.copy()
        new_q[1] -= 0.05
        new_q[3] += 0.05  # keep the palm parallel
        for joint, value in zip(limb.joints, new_q, strict=True):
            _set_joint(horns, joint.name, float(value))
        expected_lift = (
            limb_forward(limb, q).foot_in_base[2] - limb_forward(limb, new_q).foot_in_base[2]
        )
    _settle(model, horns)
    after = model.base_pose_world()
    np.testing.assert_allclose(after[:3, :3], before[:3, :3], atol=1e-3)
    moved = after[:3, 3] - before[:3, 3]
    # the kinematic lift, less the servos' deflection under the changed load (about 1 mm)
    np.testing.assert_allclose(moved, expected_lift * before[:3, 2], atol=2e-3)
    assert expected_lift > 0.005
    for name, foot in model.foot_positions_world().items():
        assert model.grip_states()[name] == "gripped"
        assert float(foot @ wall_axes(60.0)[2]) == pytest.approx(0.0, abs=1e-9)  # feet stay


def test_one_limb_alone_squeezes_the_closed_chain(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    model.horn_torques(horns, _enabled(), _DT)
    relaxed = np.linalg.norm(model.foot_forces_world()["limb_0"])
    q = _q(model, "limb_0")
    _set_joint(horns, "limb_0_pitch1", float(q[1]) - 0.02)
    model.horn_torques(horns, _enabled(), _DT)
    squeezed = np.linalg.norm(model.foot_forces_world()["limb_0"])
    assert squeezed > relaxed + 5.0
    assert model.grip_states()["limb_0"] == "gripped"
    # a big misfit saturates the servo (it yields at its stall torque, and would overload)
    _set_joint(horns, "limb_0_pitch1", float(q[1]) - 0.3)
    _settle(model, horns)
    limit = description.stall_torque_joint_nm("limb_0_pitch1")
    assert abs(model.joint_torques()["limb_0_pitch1"]) == pytest.approx(limit, rel=1e-6)
    assert np.linalg.norm(model.foot_forces_world()["limb_0"]) > squeezed + 50.0
    assert not model.fallen


def test_regrip_needs_contact(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    _set_gripper(horns, "limb_3", 0.0)
    model.horn_torques(horns, _enabled(), _DT)
    # closing again where the palm still touches the wall grips
    _set_gripper(horns, "limb_3", 1.0)
    model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_3"] == "gripped"
    # open, lift the foot 3 cm off the wall and close: nothing to hold
    _set_gripper(horns, "limb_3", 0.0)
    model.horn_torques(horns, _enabled(), _DT)
    q = _q(model, "limb_3")
    _set_joint(horns, "limb_3_pitch1", float(q[1]) + 0.2)
    model.horn_torques(horns, _enabled(), _DT)
    _set_gripper(horns, "limb_3", 1.0)
    model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_3"] == "slipped"
    assert "limb_3" not in model.foot_forces_world()


def test_half_closed_gripper_does_not_hold(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    _set_gripper(horns, "limb_1", 0.0)
    model.horn_torques(horns, _enabled(), _DT)
    _set_gripper(horns, "limb_1", description.gripper.grip_closed_fraction - 0.05)
    model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_1"] == "open"


def test_grips_hold_only_on_graspable_terrain(description: RobotDescription) -> None:
    # the robot stands on graspable rock; one ungraspable patch lies up-slope of limb_0's foot
    model = ClimbingModel(description, terrain=_scored_wall((0.0, 0.0), 0.0))
    foot0 = model.foot_positions_world()["limb_0"]
    x_axis, up, _ = wall_axes(60.0)
    bad = (float(foot0 @ x_axis), float(foot0 @ up) + 0.04)
    model = ClimbingModel(description, terrain=_scored_wall(bad, 0.03))
    horns = _horns(model)
    _set_gripper(horns, "limb_0", 0.0)
    model.horn_torques(horns, _enabled(), _DT)
    # slide the free foot 4 cm up-slope (base x) on the surface by IK, then close
    T = model.base_pose_world()
    target_base = T[:3, :3].T @ (foot0 + 0.04 * up - T[:3, 3])
    q = limb_inverse(description.limb(0), target_base, [0.0, 0.0, 1.0])
    for joint, value in zip(description.limb(0).joints, q, strict=True):
        _set_joint(horns, joint.name, float(value))
    model.horn_torques(horns, _enabled(), _DT)
    _set_gripper(horns, "limb_0", 1.0)
    model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_0"] == "slipped"
    # back to the graspable start spot: it holds
    _set_gripper(horns, "limb_0", 0.0)
    model.horn_torques(horns, _enabled(), _DT)
    for joint, value in zip(description.limb(0).joints, _q(model, "limb_0"), strict=True):
        _set_joint(horns, joint.name, float(value))
    model.horn_torques(horns, _enabled(), _DT)
    _set_gripper(horns, "limb_0", 1.0)
    model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_0"] == "gripped"


def test_overloaded_grips_slip_until_it_falls(description: RobotDescription) -> None:
    weak_grip = description.gripper.model_copy(update={"holding_force_n": 20.0})
    weak = description.model_copy(
        update={
            "limbs": tuple(
                limb.model_copy(update={"gripper": weak_grip}) for limb in description.limbs
            )
        }
    )
    model = ClimbingModel(weak)
    # the 95 N robot cannot hang on four 20 N grips: they let go one after another
    _settle(model, _horns(model))
    assert model.fallen
    assert set(model.grip_states().values()) == {"slipped"}
    assert model.foot_forces_world() == {}


def test_one_grip_cannot_hold_the_moment(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    for limb in ("limb_0", "limb_1", "limb_2"):
        _set_gripper(horns, limb, 0.0)
    _settle(model, horns)
    assert model.fallen and model.grip_states()["limb_3"] == "slipped"


def test_two_diagonal_grips_hold(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    for limb in ("limb_1", "limb_3"):
        _set_gripper(horns, limb, 0.0)
    loads = model.horn_torques(horns, _enabled(), _DT)
    assert not model.fallen and loads
    assert set(model.foot_forces_world()) == {"limb_0", "limb_2"}


def test_gripper_feels_the_bite_only_while_closing_on_rock(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    gid = description.limb(2).gripper_id
    grip = description.gripper
    closing = 1.0 if grip.closed_horn_rad > grip.open_horn_rad else -1.0
    # a gripper standing still needs no current: its worm self-locks against the cables
    _set_gripper(horns, "limb_2", 0.95)
    model.horn_torques(horns, _enabled(), _DT)
    assert model.horn_torques(horns, _enabled(), _DT)[gid] == 0.0
    # closing further into the rock, the spines resist (against the closing direction)
    _set_gripper(horns, "limb_2", 0.97)
    load = model.horn_torques(horns, _enabled(), _DT)[gid]
    assert load * closing < 0.0
    # and nothing once it stops again, or opens
    assert model.horn_torques(horns, _enabled(), _DT)[gid] == 0.0
    _set_gripper(horns, "limb_2", 0.96)
    assert model.horn_torques(horns, _enabled(), _DT)[gid] == 0.0
    # with torque off the horn feels nothing even while it moves
    off = _enabled()
    off[gid] = False
    _set_gripper(horns, "limb_2", 0.99)
    assert model.horn_torques(horns, off, _DT)[gid] == 0.0
    assert model.grip_states()["limb_2"] == "gripped"


def test_switching_torque_on_servo_by_servo_does_not_drop_it(
    description: RobotDescription,
) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    enabled = {i: False for i in _enabled()}
    model.horn_torques(horns, enabled, _DT)
    for limb in description.limbs:  # the bus enables one servo after another
        for joint in limb.joints:
            enabled[joint.id] = True
            model.horn_torques(horns, enabled, _DT)
            assert set(model.grip_states().values()) == {"gripped"}
    # now held by the grips alone: a limp limb hands its load on, one grip cannot hold it all
    for limb in ("limb_1", "limb_2", "limb_3"):
        enabled[description.limb(limb).joints[1].id] = False
    _settle(model, horns, enabled)
    assert model.grip_states()["limb_0"] == "slipped"
    assert model.fallen  # nothing carries it: it hangs on its safety rope


def test_thread_safe_under_concurrent_reads(description: RobotDescription) -> None:
    model = ClimbingModel(description, statics_period_s=0.0)
    horns = _horns(model)
    errors: list[BaseException] = []
    stop = threading.Event()

    def physics() -> None:
        k = 0
        try:
            while not stop.is_set():
                h = dict(horns)
                _set_joint(h, "limb_0_yaw", 0.01 * math.sin(k * 0.05))
                model.horn_torques(h, _enabled(), _DT)
                k += 1
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    thread = threading.Thread(target=physics)
    thread.start()
    deadline = time.monotonic() + 0.5
    reads = 0
    while time.monotonic() < deadline:
        T = model.base_pose_world()
        assert T.shape == (4, 4) and np.isfinite(T).all()
        assert len(model.foot_positions_world()) == 4
        model.grip_states()
        reads += 1
    stop.set()
    thread.join(timeout=5)
    assert not errors and reads > 10


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"incline_deg": 0.0}, "incline_deg"),
        ({"incline_deg": 120.0}, "incline_deg"),
        ({"grasp_threshold": 150}, "grasp_threshold"),
        ({"terrain": object()}, r"missing \['points_input', 'score'\]"),
        (
            {"start_on_wall_m": (5.0, 5.0), "terrain": _scored_wall((0.0, 0.0), 0.0)},
            "no terrain under",
        ),
    ],
)
def test_bad_arguments_are_refused(
    description: RobotDescription, kwargs: dict[str, object], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        ClimbingModel(description, **kwargs)  # type: ignore[arg-type]


def test_gravity_currents_reach_the_bus_through_the_real_sdk(
    description: RobotDescription,
) -> None:
    """ClimbingModel behind the emulated chain on a pty, read by DynamixelBus (dynamixel-sdk)."""
    model = ClimbingModel(description)
    specs = description.motor_specs()
    chain = EmulatedChain(
        specs, load_model=model, initial_positions_tick=model.start_positions_tick()
    )
    chain.start()
    try:
        # the SDK's 16 ms latency budget: the machine is shared, see tests/robot/bus/conftest.py
        bus = DynamixelBus(chain.device_path, 4_000_000, specs, latency_timer_ms=16.0)
        bus.connect()
        try:
            bus.torque_enable()
            time.sleep(0.3)
            currents = bus.sync_read("Present_Current")
            positions = bus.sync_read("Present_Position")
        finally:
            bus.disconnect()
    finally:
        chain.stop()
    assert model.grip_states() == {f"limb_{i}": "gripped" for i in range(4)}
    truth_q = model.joint_positions()
    truth_tau = model.joint_torques()
    deflected = 0
    for limb in description.limbs:
        start_q = model.start_joint_positions()[limb.name]
        for k, joint in enumerate(limb.joints):
            # Present Position is the horn: the motor's position plus the spring's deflection
            assert positions[joint.name] == pytest.approx(float(truth_q[limb.name][k]),
                                                          abs=0.004)
            deflected += abs(float(truth_q[limb.name][k] - start_q[k])) > 0.002
    assert deflected >= 4  # the loaded joints visibly give under the robot's weight
    for name in ("limb_0_pitch1", "limb_1_pitch2", "limb_2_pitch2", "limb_3_pitch1"):
        joint = description.joint(name)
        kt = description.servo_model(joint.model).torque_per_amp_nm
        want_a = truth_tau[name] / (joint.reduction * joint.efficiency * kt)
        assert abs(want_a) > 0.02
        # 2.69 mA per count; positive current pushes the joint positive
        assert currents[name] == pytest.approx(want_a, abs=0.01 + 0.05 * abs(want_a))


def test_a_limp_limb_hands_its_load_to_the_others(description: RobotDescription) -> None:
    model = ClimbingModel(description)
    horns = _horns(model)
    model.horn_torques(horns, _enabled(), _DT)  # all torque on: the hand has let go
    enabled = _enabled()
    enabled[description.joint("limb_1_pitch1").id] = False  # e.g. an overloaded servo cut torque
    loads = _settle(model, horns, enabled)
    assert model.grip_states()["limb_1"] == "gripped"  # the worm-geared grip still holds
    forces = model.foot_forces_world()
    np.testing.assert_allclose(forces["limb_1"], 0.0)
    np.testing.assert_allclose(
        sum(forces.values()), -description.total_mass_kg * model.gravity_world, atol=1e-3
    )
    # the limp limb's joints carry nothing; the three others hold the robot
    for joint in description.limb(1).joints:
        assert loads[joint.id] == 0.0
    assert abs(loads[description.joint("limb_2_pitch1").id]) > 0.05
    # torque back on: limb_1 carries its share again
    _settle(model, horns)
    assert np.linalg.norm(model.foot_forces_world()["limb_1"]) > 10.0


@pytest.fixture(scope="module")
def scored_field() -> object:
    """The built-in synthetic test field scored by the real graspability engine."""
    return assess(
        synthetic_test_field(seed=0),
        load_gripper("limbero"),
        MatchingSettings(),
        viewpoint=synthetic_scan_origin(),
    )


@pytest.mark.slow
@pytest.mark.parametrize("start", [(-0.06, -0.02), (0.18, -0.02), (-0.24, -0.08)])
def test_regrip_on_the_scored_synthetic_field_follows_the_scores(
    description: RobotDescription, scored_field: object, start: tuple[float, float]
) -> None:
    threshold = MatchingSettings().graspability_threshold_percent
    model = ClimbingModel(
        description, terrain=scored_field, grasp_threshold=threshold, start_on_wall_m=start
    )
    points = np.asarray(scored_field.points_input, dtype=float)  # type: ignore[attr-defined]
    score = np.asarray(scored_field.score)  # type: ignore[attr-defined]
    horns = _horns(model)
    model.horn_torques(horns, _enabled(), _DT)
    assert set(model.grip_states().values()) == {"gripped"}  # placed by hand
    radius = description.gripper.grasp_search_radius_m
    for limb in description.limbs:
        _set_gripper(horns, limb.name, 0.0)
        model.horn_torques(horns, _enabled(), _DT)
        # where the palm is when it closes (released, the compliant limb springs a little)
        foot = model.foot_positions_world()[limb.name]
        near = np.linalg.norm(points - foot, axis=1) <= radius
        best = float(score[near].max()) if near.any() else -1.0
        _set_gripper(horns, limb.name, 1.0)
        model.horn_torques(horns, _enabled(), _DT)
        state = model.grip_states()[limb.name]
        if best < 50.0:  # below 50 a grip never holds
            assert state == "slipped"
            break  # keep enough grips to hold the robot for the next limb
        if best >= threshold and state != "gripped":
            # graspable rock holds unless the palm left it: released, the compliant limb springs
            # back off the rock, or the grip let go under load
            lookup = GraspabilityLookup(scored_field, radius, threshold_percent=threshold)
            gap = float(model.wall.height(foot)) - lookup.height_under(foot)
            loaded = any(e.startswith(f"{limb.name} slipped") for e in model.events)
            assert loaded or gap > description.gripper.contact_tolerance_m - 0.002, (gap, state)
            break
