"""Grip capacity from the rock under the palm, and the wall's hidden weak holds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from graspability import WallFrame
from robot import ConfigError, load_robot_description
from robot.kinematics import limb_inverse
from robot.sim import ClimbingModel, WeakHolds

_DESCRIPTION = load_robot_description()
_DT = 0.01
_WALL = WallFrame(60.0)


@dataclass(frozen=True)
class _ScoredWall:
    points_input: np.ndarray
    score: np.ndarray


def _wall_scoring(score_at: object) -> _ScoredWall:
    """Flat points every 5 mm on the 60 deg wall, scored by ``score_at(s, t)``."""
    grid = np.arange(-0.6, 0.6, 0.005)
    s, t = np.meshgrid(grid, grid)
    pts = _WALL.from_wall(np.stack([s.ravel(), t.ravel(), np.zeros(s.size)], axis=1))
    scores = np.vectorize(score_at)(s.ravel(), t.ravel())  # type: ignore[call-overload]
    return _ScoredWall(pts.astype(np.float32), scores.astype(np.int32))


def _enabled() -> dict[int, bool]:
    return {spec.id: True for spec in _DESCRIPTION.motor_specs().values()}


def _regrip(model: ClimbingModel, horns: dict[int, float], limb: str) -> None:
    gid = _DESCRIPTION.limb(limb).gripper_id
    horns[gid] = _DESCRIPTION.gripper.horn_for_closure(0.0)
    model.horn_torques(horns, _enabled(), _DT)
    horns[gid] = _DESCRIPTION.gripper.horn_for_closure(1.0)
    model.horn_torques(horns, _enabled(), _DT)


def _on(score: int) -> tuple[ClimbingModel, dict[int, float]]:
    """A model standing on score-100 rock; limb_0 then steps 4 cm up-slope onto a 3 cm disc
    scoring ``score`` and closes there."""
    probe = ClimbingModel(_DESCRIPTION)
    foot0 = probe.foot_positions_world()["limb_0"]
    s0, t0, _ = _WALL.to_wall(foot0)
    terrain = _wall_scoring(lambda s, t: score if np.hypot(s - s0, t - t0 - 0.04) < 0.03 else 100)
    model = ClimbingModel(_DESCRIPTION, terrain=terrain)
    horns = model.start_horn_positions_rad()
    model.horn_torques(horns, _enabled(), _DT)
    gid = _DESCRIPTION.limb(0).gripper_id
    horns[gid] = _DESCRIPTION.gripper.horn_for_closure(0.0)
    model.horn_torques(horns, _enabled(), _DT)
    T = model.base_pose_world()
    target_base = T[:3, :3].T @ (foot0 + 0.04 * _WALL.up_slope - T[:3, 3])
    q = limb_inverse(_DESCRIPTION.limb(0), target_base, [0.0, 0.0, 1.0])
    specs = _DESCRIPTION.motor_specs()
    for joint, value in zip(_DESCRIPTION.limb(0).joints, q, strict=True):
        horns[specs[joint.name].id] = specs[joint.name].joint_to_horn(float(value))
    model.horn_torques(horns, _enabled(), _DT)
    horns[gid] = _DESCRIPTION.gripper.horn_for_closure(1.0)
    model.horn_torques(horns, _enabled(), _DT)
    return model, horns


@pytest.mark.parametrize("score", [0, 30, 49])
def test_a_grip_on_rock_scoring_below_50_never_holds(score: int) -> None:
    model, _ = _on(score)
    assert model.grip_states()["limb_0"] == "slipped"
    assert "limb_0" not in model.grip_capacities()
    assert "limb_0" not in model.foot_forces_world()


def test_capacity_scales_with_the_score() -> None:
    capacities = {}
    for score in (65, 75, 90, 100):
        model, _ = _on(score)
        assert model.grip_states()["limb_0"] == "gripped"
        capacities[score] = model.grip_capacities()["limb_0"]
    assert capacities[100].force_n == pytest.approx(150.0)  # the paper's best
    assert capacities[100].moment_nm == pytest.approx(10.0)
    assert capacities[75].force_n == pytest.approx(75.0)
    forces = [capacities[s].force_n for s in (65, 75, 90, 100)]
    assert forces == sorted(forces) and forces[0] == pytest.approx(45.0)


def test_a_palm_half_over_a_hollow_holds_less() -> None:
    probe = ClimbingModel(_DESCRIPTION)
    s0, _, _ = _WALL.to_wall(probe.foot_positions_world()["limb_0"])
    grid = np.arange(-0.6, 0.6, 0.005)
    s, t = np.meshgrid(grid, grid)
    h = np.where(s > s0 + 0.0025, -0.03, 0.0)  # a 3 cm step down beside limb_0's palm centre
    pts = _WALL.from_wall(np.stack([s.ravel(), t.ravel(), h.ravel()], axis=1))
    terrain = _ScoredWall(pts.astype(np.float32), np.full(s.size, 100, dtype=np.int32))
    # placed exactly at the nominal spot (no search for a better one)
    model = ClimbingModel(_DESCRIPTION, terrain=terrain, start_search_radius_m=0.0)
    capacity = model.grip_capacities()["limb_0"]
    assert 0.2 < capacity.bearing < 0.8
    assert capacity.force_n == pytest.approx(150.0 * capacity.bearing)


def _brittle_seed(feet: dict[str, np.ndarray], above_n: float) -> tuple[int, float]:
    """A seed whose square under limb_0 is brittle with a break load above ``above_n`` (it
    holds the standing robot) while the other feet stand on sound rock."""
    spots = {name: _WALL.to_wall(foot)[:2] for name, foot in feet.items()}
    for seed in range(5000):
        weak = WeakHolds(seed, 0.3)
        kinds = {name: weak.kind_at(float(s), float(t)) for name, (s, t) in spots.items()}
        kind, value = kinds.pop("limb_0")
        if kind == "brittle" and value > above_n and all(k == "sound" for k, _ in kinds.values()):
            return seed, value
    raise AssertionError("no such seed in 5000")


def test_a_seeded_weak_hold_breaks_at_its_load() -> None:
    probe = ClimbingModel(_DESCRIPTION)
    horns = probe.start_horn_positions_rad()
    probe.horn_torques(horns, _enabled(), _DT)
    standing = float(np.linalg.norm(probe.foot_forces_world()["limb_0"]))
    seed, break_load = _brittle_seed(probe.foot_positions_world(), standing + 3.0)
    # placed by a person who tugs on each foot, the robot starts on sound rock...
    tested = ClimbingModel(_DESCRIPTION, weak_holds=WeakHolds(seed, 0.3))
    assert tested.grip_capacities()["limb_0"].kind == "sound"
    # ...one who does not leaves limb_0 on the brittle hold
    weak = WeakHolds(seed, 0.3, start_tested=False)
    model = ClimbingModel(_DESCRIPTION, weak_holds=weak)
    assert model.grip_capacities()["limb_0"].kind == "brittle"
    model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_0"] == "gripped"  # it holds the standing load
    # squeeze limb_0 step by step against the rock until the load passes the break load
    spec = _DESCRIPTION.motor_specs()["limb_0_pitch1"]
    q0 = model.start_joint_positions()["limb_0"][1]
    peak = 0.0
    for k in range(1, 200):
        if model.grip_states()["limb_0"] != "gripped":
            break
        peak = max(peak, float(np.linalg.norm(model.foot_forces_world()["limb_0"])))
        horns[spec.id] = spec.joint_to_horn(float(q0) - 0.0005 * k)
        model.horn_torques(horns, _enabled(), _DT)
    assert model.grip_states()["limb_0"] == "slipped"
    assert break_load - 5.0 < peak <= break_load  # it held up to its break load, not beyond
    # the rock is broken: gripping there again holds nothing, though the map never changed
    horns[spec.id] = spec.joint_to_horn(float(q0))
    model.horn_torques(horns, _enabled(), _DT)
    _regrip(model, horns, "limb_0")
    assert model.grip_states()["limb_0"] == "slipped"
    # the same spot without weak holds is sound rock
    assert probe.grip_capacities()["limb_0"].kind == "sound"


def test_weak_holds_are_seeded_and_bounded() -> None:
    a, b = WeakHolds(3, 0.3), WeakHolds(3, 0.3)
    spots = [(0.01 * i, 0.013 * i) for i in range(200)]
    assert [a.kind_at(*p) for p in spots] == [b.kind_at(*p) for p in spots]
    weak = sum(a.kind_at(*p)[0] != "sound" for p in spots)
    assert 0 < weak < len(spots)
    assert all(WeakHolds(3, 0.0).kind_at(*p)[0] == "sound" for p in spots)
    for bad in ({"fraction": 1.5}, {"seed": -1}, {"cell_m": 0.0}):
        with pytest.raises(ConfigError):
            WeakHolds(**bad)  # type: ignore[arg-type]


def _poor_disc_around(limb: str, radius_m: float) -> _ScoredWall:
    probe = ClimbingModel(_DESCRIPTION)
    s0, t0, _ = _WALL.to_wall(probe.foot_positions_world()[limb])
    return _wall_scoring(lambda s, t: 40 if np.hypot(s - s0, t - t0) < radius_m else 100)


def test_the_hand_puts_every_start_foot_on_graspable_rock() -> None:
    terrain = _poor_disc_around("limb_2", 0.03)
    model = ClimbingModel(_DESCRIPTION, terrain=terrain)
    radius = _DESCRIPTION.gripper.grasp_search_radius_m
    for name, foot in model.foot_positions_world().items():
        near = np.linalg.norm(terrain.points_input - foot, axis=1) <= radius
        assert near.any() and terrain.score[near].max() >= 90, name
    assert model.grip_capacities()["limb_2"].force_n == pytest.approx(150.0)
    # the foot moved off its nominal spot onto the rock, and the limb's IK reaches it
    probe = ClimbingModel(_DESCRIPTION)
    moved = np.linalg.norm(model.foot_positions_world()["limb_2"]
                           - probe.foot_positions_world()["limb_2"])
    assert 0.015 < moved <= 0.08 + 1e-9


def test_no_graspable_rock_near_a_start_foot_names_the_limb() -> None:
    with pytest.raises(ConfigError, match="limb_2: no graspable rock"):
        ClimbingModel(_DESCRIPTION, terrain=_poor_disc_around("limb_2", 0.2))
