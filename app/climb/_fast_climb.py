"""A headless climb: plan and climb, replanning after every step (``--fast`` and ``--sim``).

The loop an unattended "run" would do: plan the next step from the robot's estimate, carry
it out through the robot's own checks (:class:`~app.climb._runner.StepRunner`), and stop at
the goal or at the first thing that would pause a supervised run (a refusal, a fault, a slip,
a fall) or when the planner says no step is possible (its words become ``stopped_because``).
"""

from __future__ import annotations

import logging
import time
from typing import Any, Protocol

from app.climb._fast import FastRobot
from app.climb._report import ClimbReport
from app.climb._runner import StepRunner, min_joint_torque_margin_nm
from robot._description import RobotDescription
from robot.control import CommandResult, RobotState
from robot.errors import RobotError
from robot.planner import (
    ClimbGoal,
    ClimbPlanner,
    PlannerState,
    Stance,
    remember,
    stance_of,
    state_from_robot,
    up_slope,
)
from robot.sim import ClimbingModel

logger = logging.getLogger(__name__)

POLL_S = 0.02
"""Simulated time [s] between two looks at the robot while a step runs."""


class ClimbingRobot(Protocol):
    """What the climb loop drives: ``FastRobot`` (virtual time) or a real-time adapter."""

    @property
    def now_s(self) -> float:
        """Seconds of (simulated or real) time so far."""

    def submit(self, command: object) -> CommandResult:
        """Check and start a command (the robot's own checks)."""

    def state(self) -> RobotState:
        """The latest estimate."""

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` of (simulated or real) time pass."""


START_SHIFTS_M: tuple[tuple[float, float], ...] = (
    (0.0, 0.0), (0.1, 0.0), (-0.1, 0.0), (0.0, 0.05), (0.2, 0.0), (-0.2, 0.0), (0.1, 0.05),
    (-0.1, 0.05), (0.0, 0.1),
)
"""Shifts [m] (along x, up-slope) of a synthetic wall's start tried in order until every foot
of the start stance is on a hold (the way an operator puts the robot down on the field)."""


def start_state(world: ClimbingModel) -> PlannerState:
    """The stance the world put the robot down in, as the planner would see it once the
    start-up pull tests verified every grip (the hand-placed pose; for choosing the start)."""
    positions: dict[str, float] = {}
    for limb in world.description.limbs:
        positions.update(zip(limb.joint_names,
                             world.start_joint_positions()[limb.name].tolist(), strict=True))
        positions[limb.gripper_name] = world.description.gripper.closed_joint_rad
    return PlannerState(world.base_pose_world(), positions,
                        {limb.name: "verified" for limb in world.description.limbs})


def placeable_start(
    description: RobotDescription, terrain: Any, start_on_wall_m: tuple[float, float],
    *, incline_deg: float = 60.0, planner: ClimbPlanner | None = None, up_m: float = 0.3,
) -> tuple[float, float]:
    """The first start near ``start_on_wall_m`` [m] (:data:`START_SHIFTS_M`) where the world
    can place the robot on holds and, with ``planner``, where it has a first step towards
    ``up_m`` (a start stance whose every release would overload a hold is put down elsewhere,
    as an operator would); ``RobotError`` (the first refusal's words) when none."""
    first: RobotError | None = None
    for ds, dt in START_SHIFTS_M:
        start = (start_on_wall_m[0] + ds, start_on_wall_m[1] + dt)
        try:
            world = ClimbingModel(description, terrain=terrain, incline_deg=incline_deg,
                                  start_on_wall_m=start)
        except RobotError as exc:
            first = first or exc
            continue
        if planner is not None:
            state = start_state(world)
            decision = planner.next_step(state, ClimbGoal.up_by(state.T_world_base, up_m))
            if decision.step is None and not decision.reached:
                first = first or RobotError(f"at {start}: {decision.reason}")
                continue
        return start
    assert first is not None
    raise first


def climb_fast(
    description: RobotDescription,
    terrain: Any,
    *,
    up_m: float,
    start_on_wall_m: tuple[float, float] = (0.0, 0.0),
    incline_deg: float = 60.0,
    max_steps: int = 2000,
    max_sim_s: float = 36_000.0,
    planner: ClimbPlanner | None = None,
) -> ClimbReport:
    """Climb ``up_m`` [m] up the slope on ``terrain`` from ``start_on_wall_m``, in virtual
    time (see the module docstring)."""
    started = time.perf_counter()
    world = ClimbingModel(description, terrain=terrain, incline_deg=incline_deg,
                          start_on_wall_m=start_on_wall_m)
    robot = FastRobot(description, world, terrain=terrain)
    robot.advance(0.2)  # the loop settles and the hand lets go
    _settle(robot)
    return climb(robot, world, planner or ClimbPlanner(description, terrain), up_m=up_m,
                 max_steps=max_steps, max_sim_s=max_sim_s, started=started)


def _settle(robot: FastRobot, limit_s: float = 120.0) -> None:
    """Wait for the start-up pull tests: the hand-placed grips count once verified."""
    waited = 0.0
    while waited < limit_s:
        state = robot.state()
        if all(limb.grip not in ("unverified", "closing") for limb in state.limbs.values()) \
                and state.primitive is None:
            return
        robot.advance(0.2)
        waited += 0.2


def climb(
    robot: ClimbingRobot,
    world: ClimbingModel,
    planner: ClimbPlanner,
    *,
    up_m: float,
    max_steps: int = 2000,
    max_sim_s: float = 36_000.0,
    started: float | None = None,
    resumes: int = 5,
) -> ClimbReport:
    """The climb loop on any :class:`ClimbingRobot`; ``world`` is read for the truth only
    (how far the base really rose, whether it fell), never by the planner.

    A grip that fails (its pull test, or a slip) would pause a supervised run; here the
    operator's answer is played: resume, up to ``resumes`` times (each an operator action),
    and the planner re-grips elsewhere (never again within a few cm of where it failed).
    """
    started = time.perf_counter() if started is None else started
    sim_start = robot.now_s
    start_true = world.base_pose_world()
    up_true = up_slope(start_true)
    goal = ClimbGoal.up_by(robot.state().T_world_base, up_m)
    report = ClimbReport(goal_m=float(up_m))
    failed_at: list[tuple[float, float, float]] = []
    visited: list[Stance] = []  # the loop guard: every stance the climb planned from

    def climbed() -> float:
        return float((world.base_pose_world()[:3, 3] - start_true[:3, 3]) @ up_true)

    while True:
        state = robot.state()
        report.see_margins(state.stability_margin_m, min_joint_torque_margin_nm(state))
        if world.fallen:
            report.falls += 1
            report.stopped_because = "the robot fell"
            break
        if report.steps + report.base_moves >= max_steps or robot.now_s - sim_start > max_sim_s:
            report.stopped_because = "step or time limit reached"
            break
        estimate = state_from_robot(state)
        remember(visited, stance_of(planner.description, estimate))
        decision = planner.next_step(estimate, goal, tuple(failed_at), visited)
        if decision.reached:
            report.reached = True
            report.stopped_because = "goal reached"
            break
        if decision.step is None:
            report.stopped_because = decision.reason
            break
        runner = StepRunner(decision.step)
        while True:
            status = runner.poll(robot.state(), robot.submit, robot.now_s)
            if status.outcome != "running":
                break
            robot.advance(POLL_S)
            state = robot.state()
            report.see_margins(state.stability_margin_m, min_joint_torque_margin_nm(state))
            if world.fallen:
                break
        if world.fallen:
            continue
        if status.outcome == "done":
            if decision.step.kind == "swing":
                report.steps += 1
            else:
                report.base_moves += 1
            continue
        report.refusals += status.outcome == "refused"
        report.faults += status.outcome == "fault"
        report.slips += status.outcome == "slip"
        if status.outcome == "slip" and resumes > 0 and decision.step.point_world is not None:
            resumes -= 1
            report.operator_actions += 1  # the operator looks and says resume
            failed_at.append(decision.step.point_world)
            logger.info("resumed after: %s", status.reason)
            continue
        report.stopped_because = status.reason
        break
    report.climbed_m = climbed()
    report.sim_seconds = robot.now_s - sim_start
    report.wall_seconds = time.perf_counter() - started
    logger.info("climb ended: %s", report.stopped_because)
    return report
