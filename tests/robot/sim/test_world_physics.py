"""The world's physics: compliant servos share the load, grips slip, the robot falls and sags,
and the servos draw power, seen through the real SDK on the emulated chain where it crosses the
bus."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from graspability import WallFrame
from robot import RobotDescription, load_robot_description
from robot.bus import DynamixelBus
from robot.kinematics import gravity_torques_for_chain, limb_chain
from robot.sim import ClimbingModel, EmulatedChain

_DESCRIPTION = load_robot_description()
_DT = 0.01
_WALL = WallFrame(60.0)


def _enabled() -> dict[int, bool]:
    return {spec.id: True for spec in _DESCRIPTION.motor_specs().values()}


def _settle(model: ClimbingModel, horns: dict[int, float],
            stiffness: dict[int, float] | None = None, ticks: int = 10) -> dict[int, float]:
    loads: dict[int, float] = {}
    for _ in range(ticks):
        loads = model.horn_torques(horns, _enabled(), _DT, stiffness_nm_per_rad=stiffness)
    return loads


def _weak(description: RobotDescription, limb: str | None, force_n: float) -> RobotDescription:
    """The robot with ``limb``'s gripper (every gripper if None) holding only ``force_n``."""
    limbs = tuple(
        each.model_copy(update={"gripper": each.gripper.model_copy(
            update={"holding_force_n": force_n})}) if limb in (None, each.name) else each
        for each in description.limbs
    )
    return description.model_copy(update={"limbs": limbs})


# ---- closed-chain compliance ---------------------------------------------------------------
def test_load_sharing_follows_servo_stiffness() -> None:
    model = ClimbingModel(_DESCRIPTION)
    horns = model.start_horn_positions_rad()
    stiff = {j.id: 48.8 if j.model == "XM540-W270" else 18.9
             for limb in _DESCRIPTION.limbs for j in limb.joints}
    _settle(model, horns, stiff)
    shared = {n: float(np.linalg.norm(f)) for n, f in model.foot_forces_world().items()}
    # limb_1's pitch servos at a tenth of their gain: it gives, the others take its load
    soft = dict(stiff)
    for joint in _DESCRIPTION.limb(1).joints[1:3]:
        soft[joint.id] = stiff[joint.id] / 10.0
    _settle(model, horns, soft)
    after = {n: float(np.linalg.norm(f)) for n, f in model.foot_forces_world().items()}
    assert after["limb_1"] < shared["limb_1"] - 3.0
    assert after["limb_0"] + after["limb_2"] + after["limb_3"] > (
        shared["limb_0"] + shared["limb_2"] + shared["limb_3"] + 3.0)
    total = sum(model.foot_forces_world().values())
    np.testing.assert_allclose(total, -_DESCRIPTION.total_mass_kg * model.gravity_world,
                               atol=1e-3)


def test_a_base_move_the_limbs_do_not_follow_builds_internal_forces() -> None:
    model = ClimbingModel(_DESCRIPTION)
    horns = model.start_horn_positions_rad()
    _settle(model, horns)
    relaxed = sum(float(np.linalg.norm(f)) for f in model.foot_forces_world().values())
    peak_before = max(abs(t) for t in model.joint_torques().values())
    # limb_0 follows a 2 cm up-slope base move, the other three lag behind (still at rest)
    T = model.base_pose_world()
    from robot.kinematics import limb_inverse  # noqa: PLC0415
    foot = model.foot_positions_world()["limb_0"]
    q = limb_inverse(_DESCRIPTION.limb(0),
                     T[:3, :3].T @ (foot - (T[:3, 3] + 0.02 * _WALL.up_slope)), [0, 0, 1])
    specs = _DESCRIPTION.motor_specs()
    for joint, value in zip(_DESCRIPTION.limb(0).joints, q, strict=True):
        horns[joint.id] = specs[joint.name].joint_to_horn(float(value))
    _settle(model, horns)
    squeezed = sum(float(np.linalg.norm(f)) for f in model.foot_forces_world().values())
    total = sum(model.foot_forces_world().values())
    # the weight is the same; the chain now fights itself: more force in the feet, torque peaks
    np.testing.assert_allclose(total, -_DESCRIPTION.total_mass_kg * model.gravity_world,
                               atol=1e-3)
    assert squeezed > relaxed + 20.0
    assert max(abs(t) for t in model.joint_torques().values()) > peak_before + 1.0


# ---- through the real SDK on the emulated chain -------------------------------------------
class _Rig:
    """A climbing model behind the emulated chain, and the real bus on it."""

    def __init__(self, model: ClimbingModel) -> None:
        self.model = model
        self.specs = model.description.motor_specs()
        self.chain = EmulatedChain(self.specs, load_model=model,
                                   initial_positions_tick=model.start_positions_tick())
        self.chain.start()
        self.bus = DynamixelBus(self.chain.device_path, 4_000_000, self.specs,
                                latency_timer_ms=16.0)
        self.bus.connect()
        self.bus.torque_enable()

    def read(self) -> tuple[dict[str, float], dict[str, float]]:
        return (self.bus.sync_read("Present_Position", retries=5),
                self.bus.sync_read("Present_Current", retries=5))

    def wait(self, seconds: float) -> None:
        """Wait ``seconds`` of simulated time (the world may lag the wall clock)."""
        start = self.chain.physics_stats()["sim_time_s"]
        deadline = time.monotonic() + 20.0 * seconds + 5.0
        while self.chain.physics_stats()["sim_time_s"] - start < seconds:
            assert time.monotonic() < deadline, "the simulation stalled"
            time.sleep(0.02)

    def close(self) -> None:
        try:
            self.bus.disconnect()
        finally:
            self.chain.stop()


@pytest.fixture
def rig_factory() -> Iterator[type[_Rig]]:
    rigs: list[_Rig] = []

    class Factory(_Rig):
        def __init__(self, model: ClimbingModel) -> None:
            super().__init__(model)
            rigs.append(self)

    yield Factory
    for rig in rigs:
        rig.close()


def test_standing_supply_power_is_in_the_papers_band(rig_factory: type[_Rig]) -> None:
    rig = rig_factory(ClimbingModel(_DESCRIPTION))
    rig.wait(0.3)
    power = rig.chain.supply_power_w()
    assert set(rig.model.grip_states().values()) == {"gripped"}
    # the paper: 5-30 W (mean 10 W) on four grips, I^2 R + mechanical + standby at 12 V
    assert 5.0 <= power <= 30.0
    # more than the 20 servos' standby alone: the loaded joints draw current
    assert power > 20 * 0.04 * 12.0 + 0.2


def test_a_slipped_foot_moves_and_the_encoders_and_currents_see_it(
    rig_factory: type[_Rig],
) -> None:
    probe = ClimbingModel(_DESCRIPTION)
    probe.horn_torques(probe.start_horn_positions_rad(), _enabled(), _DT)
    standing = float(np.linalg.norm(probe.foot_forces_world()["limb_0"]))
    rig = rig_factory(ClimbingModel(_weak(_DESCRIPTION, "limb_0", standing + 8.0)))
    rig.wait(0.3)
    assert rig.model.grip_states()["limb_0"] == "gripped"
    positions, currents = rig.read()
    foot_before = rig.model.foot_positions_world()["limb_0"]
    # press limb_0 into the rock: its load rises past what the weak grip holds
    goal = positions["limb_0_pitch1"] - 0.06
    rig.bus.sync_write("Goal_Position", {"limb_0_pitch1": goal})
    deadline = time.monotonic() + 20.0
    while rig.model.grip_states()["limb_0"] == "gripped":
        assert time.monotonic() < deadline, "the weak grip never slipped"
        time.sleep(0.02)
    rig.wait(0.3)
    after_positions, after_currents = rig.read()
    assert rig.model.grip_states()["limb_0"] == "slipped"
    foot_after = rig.model.foot_positions_world()["limb_0"]
    assert float(np.linalg.norm(foot_after - foot_before)) > 0.003  # the foot moved
    # the encoders see the chain re-settle, the currents the load move to the other limbs
    moved = [abs(after_positions[n] - positions[n]) for n in _DESCRIPTION.joint_names
             if not n.startswith("limb_0")]
    assert max(moved) > 0.002
    assert abs(after_currents["limb_2_pitch1"] - currents["limb_2_pitch1"]) > 0.02


def test_a_released_foot_rests_on_the_rock_instead_of_sinking_into_it() -> None:
    """On the 60° wall a free limb's weight has a component into the wall: without the rock
    under it the open foot would sag centimetres into it (the encoders would show it)."""
    model = ClimbingModel(_DESCRIPTION)
    horns = model.start_horn_positions_rad()
    _settle(model, horns)
    limb = _DESCRIPTION.limb("limb_0")
    horns[limb.gripper_id] = _DESCRIPTION.gripper.horn_for_closure(0.0)
    _settle(model, horns)
    assert model.grip_states()["limb_0"] == "open" and not model.fallen
    foot = model.foot_positions_world()["limb_0"]
    depth = -float(foot @ _WALL.normal)  # the flat wall's surface is its plane
    assert -1e-3 < depth < 2e-4  # on the surface, pressed there by its weight
    # the joints carry less than the free limb's whole weight: the rock takes a share
    T = model.base_pose_world()
    chain = limb_chain(limb, model.joint_positions()["limb_0"])
    hanging = gravity_torques_for_chain(limb, chain, T[:3, :3].T @ model.gravity_world)
    held = np.array([model.joint_torques()[name] for name in limb.joint_names])
    assert not np.allclose(held, hanging, atol=5e-3)


def test_too_little_support_and_it_falls_onto_the_rope() -> None:
    model = ClimbingModel(_DESCRIPTION)
    horns = model.start_horn_positions_rad()
    _settle(model, horns)
    before = model.base_pose_world()
    torques_before = model.joint_torques()
    for limb in ("limb_0", "limb_1", "limb_3"):
        horns[_DESCRIPTION.limb(limb).gripper_id] = _DESCRIPTION.gripper.horn_for_closure(0.0)
    _settle(model, horns)
    assert model.fallen
    assert set(model.grip_states().values()) <= {"open", "slipped"}
    drop = before[:3, 3] - model.base_pose_world()[:3, 3]
    assert float(drop @ _WALL.up_slope) > 0.1  # slid down the wall onto the rope
    # the limbs now hang from the base: each joint holds only its own limb's weight
    T = model.base_pose_world()
    g_base = T[:3, :3].T @ model.gravity_world
    hanging = model.joint_torques()
    for limb in _DESCRIPTION.limbs:
        chain = limb_chain(limb, model.joint_positions()[limb.name])
        want = gravity_torques_for_chain(limb, chain, g_base)
        got = [hanging[name] for name in limb.joint_names]
        np.testing.assert_allclose(got, want, atol=5e-3)
    assert hanging != torques_before


def test_torque_off_while_hanging_lets_the_limbs_sag(rig_factory: type[_Rig]) -> None:
    # grips too weak for the robot: once the hand lets go (torque on) it falls onto the rope
    rig = rig_factory(ClimbingModel(_weak(_DESCRIPTION, None, 15.0)))
    deadline = time.monotonic() + 60.0
    while not rig.model.fallen:
        assert time.monotonic() < deadline, "never fell"
        time.sleep(0.05)
    rig.wait(0.2)
    held, _ = rig.read()
    rig.wait(0.3)
    still, _ = rig.read()
    assert abs(still["limb_0_pitch1"] - held["limb_0_pitch1"]) < 0.01  # torque on: they hold
    rig.bus.torque_disable(["limb_0_pitch1", "limb_0_pitch2", "limb_0_wrist"])
    rig.wait(1.0)
    sagged, currents = rig.read()
    moved = max(abs(sagged[n] - held[n]) for n in ("limb_0_pitch1", "limb_0_pitch2"))
    assert moved > 0.05  # gravity turns the free joints
    assert abs(currents["limb_0_pitch1"]) < 0.01


def test_present_position_shows_the_deflection_and_the_i_gain_winds_it_out(
    rig_factory: type[_Rig],
) -> None:
    rig = rig_factory(ClimbingModel(_DESCRIPTION))
    rig.wait(0.3)
    goals = rig.bus.sync_read("Goal_Position", retries=5)
    presents = rig.bus.sync_read("Present_Position", retries=5)
    name = max(_DESCRIPTION.joint_names, key=lambda n: abs(presents[n] - goals[n]))
    goal = goals[name]
    deflection = presents[name] - goal
    assert abs(deflection) > 0.003  # P only (factory gains): the load holds the horn off goal
    # more P gain: a stiffer spring (it also draws more of the load), a smaller deflection
    rig.bus.write("Position_P_Gain", name, 3200, retries=5)
    rig.wait(0.3)
    stiffer = rig.bus.read("Present_Position", name, retries=5) - goal
    assert abs(stiffer) < 0.8 * abs(deflection)
    # an integral gain winds the remaining deflection out
    rig.bus.write("Position_I_Gain", name, 2000, retries=5)
    rig.wait(1.5)
    wound = rig.bus.read("Present_Position", name, retries=5) - goal
    assert abs(wound) < 0.7 * abs(stiffer) or abs(wound) <= 0.0016  # down to about a tick
