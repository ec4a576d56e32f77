"""The planner's stiffness-aware load prediction against the simulated world's settled chain.

The planner predicts grip loads from the robot's own model only (goals, encoders, the base
estimate, the compliance it configured); the world (robot.sim) settles its own compliant
chain. Here the two are compared: the prediction must match the world within
``TOLERANCE_N`` (2 N, against loads of 20-50 N; seen: within 0.6 N), where the least-norm
statics the planner used before miss by several times that.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.climb._fast import FastRobot
from app.climb._fast_climb import _settle
from robot import RobotDescription
from robot.control._high_level import joint_compliance_rad_per_nm
from robot.control.commands import LIMB_NAMES, Release, SelectSwingLimb
from robot.planner import PlannerState, state_from_robot
from robot.planner._capacity import GripCapacityMap
from robot.planner._chain_load import ChainLoadModel, GripLoads
from robot.planner._checks import StepChecks
from robot.sim import ClimbingModel
from robot.statics import solve_stance
from tests.robot.planner.conftest import flat_terrain

TOLERANCE_N = 2.0
"""How close [N] a predicted grip load must be to the world's."""


@pytest.fixture
def robot(description: RobotDescription) -> FastRobot:
    """The robot standing on the simulated flat wall, its start-up pull tests done."""
    world = ClimbingModel(description, terrain=None)
    fast = FastRobot(description, world)
    fast.advance(0.2)
    _settle(fast)
    assert all(limb.grip == "verified" for limb in fast.state().limbs.values())
    return fast


def _model(description: RobotDescription, robot: FastRobot) -> ChainLoadModel:
    return ChainLoadModel(description, joint_compliance_rad_per_nm(description),
                          robot.settings.gravity_world)


def _predict(description: RobotDescription, robot: FastRobot, stance: list[str]) -> GripLoads:
    state = state_from_robot(robot.state())
    model = _model(description, robot)
    q = state.q_by_limb(description)
    anchors = model.feet_world(state.T_world_base, q, stance)
    return model.settle(state.T_world_base, state.goals_by_limb(description), anchors, q)


def _world_loads(robot: FastRobot) -> dict[str, float]:
    world: ClimbingModel = robot.world
    return {limb: float(np.linalg.norm(force))
            for limb, force in world.foot_forces_world().items()}


def test_the_standing_stance_is_shared_as_the_world_shares_it(
    description: RobotDescription, robot: FastRobot,
) -> None:
    predicted = _predict(description, robot, list(LIMB_NAMES))
    truth = _world_loads(robot)
    assert predicted.converged
    assert set(truth) == set(LIMB_NAMES)
    for limb in LIMB_NAMES:
        assert abs(predicted.load_n(limb) - truth[limb]) < TOLERANCE_N, (limb, predicted, truth)
    # the loads carry the robot's weight, nothing more, nothing less
    weight = description.total_mass_kg * 9.81
    total = sum(predicted.foot_forces.values())
    assert abs(float(np.linalg.norm(total)) - weight) < 0.02 * weight


@pytest.mark.parametrize("limb", ["limb_0", "limb_2"])
def test_a_release_is_predicted_before_it_happens(
    description: RobotDescription, robot: FastRobot, limb: str,
) -> None:
    stance = [name for name in LIMB_NAMES if name != limb]
    before = state_from_robot(robot.state())
    predicted = _predict(description, robot, stance)
    # what the old check computed: least-norm statics of the same stance
    least_norm = solve_stance(
        description, before.T_world_base,
        {n: f for n, (f, _) in _model(description, robot).feet_world(
            before.T_world_base, before.q_by_limb(description), stance).items()},
        robot.settings.gravity_world, joint_positions=before.q_by_limb(description))
    assert robot.submit(SelectSwingLimb(limb)).accepted
    assert robot.submit(Release(limb)).accepted
    for _ in range(100):  # the gripper opens in a few seconds of simulated time
        robot.advance(0.2)
        if robot.state().limbs[limb].grip == "open":
            break
    assert robot.state().limbs[limb].grip == "open"
    robot.advance(1.0)  # the chain settles on the three grips left
    truth = _world_loads(robot)
    assert set(truth) == set(stance)
    errors = [abs(predicted.load_n(n) - truth[n]) for n in stance]
    old_errors = [abs(float(np.linalg.norm(least_norm.foot_forces_world[n])) - truth[n])
                  for n in stance]
    assert max(errors) < TOLERANCE_N, (predicted, truth)
    assert max(old_errors) > 2 * TOLERANCE_N  # why the planner needs the stiffness model


def test_the_release_check_refuses_a_load_past_the_margin_and_says_it(
    description: RobotDescription, robot: FastRobot,
) -> None:
    state: PlannerState = state_from_robot(robot.state())
    terrain = flat_terrain()
    normal = GripCapacityMap(description, terrain)
    strict = GripCapacityMap(description, terrain, load_margin=0.75)
    assert StepChecks(description, capacity=normal).release_overload(state, "limb_0") == ""
    why = StepChecks(description, capacity=strict).release_overload(state, "limb_0")
    predicted = _predict(description, robot, ["limb_1", "limb_2", "limb_3"])
    worst = max(("limb_1", "limb_2", "limb_3"), key=predicted.load_n)
    assert why.startswith(f"{worst}'s hold") and "once limb_0 lets go" in why
    assert f"{predicted.load_n(worst):.0f} N" in why and "75 % below" in why


def test_a_bad_margin_is_refused(description: RobotDescription) -> None:
    with pytest.raises(ValueError, match="load_margin"):
        GripCapacityMap(description, flat_terrain(), load_margin=1.0)
