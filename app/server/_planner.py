"""Supervised climbing on the server: suggestions, plans and their execution, step or run.

The executor carries out the last plan's goal with the same commands an operator would send,
each through ``RobotSystem.submit`` and its checks (:class:`app.climb.StepRunner`), replanning
from the estimate before every step. ``step`` mode waits for one ``confirm`` before each step;
``run`` mode goes on by itself. Either pauses on a refusal, a fault, a slip (a grip that did
not hold), a lost heartbeat or STOP, says why in the telemetry (:class:`~app.protocol.
ClimbProgress`), and goes on only when the operator says ``resume``; ``abort`` stops the robot.
The executor runs in its own thread (planning a step takes 0.1-0.5 s, too long for the event
loop); the hub calls it from the loop and only reads a snapshot of its progress.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app import protocol
from app.climb import StepRunner
from app.climb._planner_process import PlannerProcess
from robot.control import CommandResult, RobotState
from robot.control import commands as robot_commands
from robot.planner import (
    ClimbGoal,
    ClimbPlanner,
    PlanStep,
    Stance,
    remember,
    stance_of,
    state_from_robot,
    up_slope,
)

__all__ = ["PlanExecutor"]

logger = logging.getLogger(__name__)

POLL_S = 0.02
DEFAULT_UP_M = 0.3


def _step_message(step: PlanStep) -> protocol.PlannedStep:
    def finite(value: float | None) -> float | None:
        return None if value is None or not math.isfinite(value) else float(value)

    return protocol.PlannedStep(
        kind=step.kind, limb=step.limb,  # type: ignore[arg-type]
        point_world_m=step.point_world, normal_world=step.normal_world,
        displacement_world_m=step.displacement_world,
        stability_margin_m=finite(step.stability_margin_m),
        stability_after_m=finite(step.stability_after_m),
        min_torque_margin_nm=finite(step.min_torque_margin_nm),
        graspability_score=finite(step.graspability), duration_s=float(step.duration_s),
        why=step.why,
    )


class PlanExecutor:
    """Plans and supervised execution for one server (see the module docstring).

    ``state`` returns the robot's latest snapshot; ``submit`` hands a robot command to its
    checks (the hub counts and records it); ``planner`` is built on the scored wall.
    """

    def __init__(self, planner: ClimbPlanner | PlannerProcess | None,
                 state: Callable[[], RobotState],
                 submit: Callable[[robot_commands.Command], CommandResult]) -> None:
        self.planner = planner
        self._state = state
        self._submit = submit
        self._lock = threading.Lock()
        self._goal: ClimbGoal | None = None
        self._mode: str | None = None
        self._phase: protocol.ClimbPhase = "idle"
        self._runner: StepRunner | None = None
        self._pause_reason = ""
        self._steps_done = 0
        self._visited: list[Stance] = []
        """The stances this execution planned from (the planner's loop guard)."""
        self._actions = 0
        self._start_T: np.ndarray | None = None
        self._confirmed = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="plan-executor", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """End the executor's thread and the planner's process (the robot keeps what it
        holds)."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        if isinstance(self.planner, PlannerProcess):
            self.planner.close()

    # ---- requests (blocking: the hub runs them off the event loop) ------------------------
    def _goal_for(self, goal_world_m: Any, up_m: float | None) -> tuple[ClimbGoal, RobotState]:
        state = self._state()
        if goal_world_m is not None and up_m is not None:
            raise ValueError("give goal_world_m or up_m, not both")
        if goal_world_m is not None:
            return ClimbGoal(tuple(float(v) for v in goal_world_m)), state  # type: ignore[arg-type]
        return ClimbGoal.up_by(state.T_world_base, up_m or DEFAULT_UP_M), state

    def suggest(self, message: protocol.SuggestFootholds) -> protocol.FootholdSuggestions:
        """The best footholds for a limb now."""
        if self.planner is None:
            return protocol.FootholdSuggestions(id=message.id, limb=message.limb,
                                                reason="no scored terrain: nothing to plan on")
        goal, state = self._goal_for(message.goal_world_m, message.up_m)
        found = self.planner.suggest(state_from_robot(state), message.limb, goal,
                                     count=message.count)
        return protocol.FootholdSuggestions(
            id=message.id, limb=message.limb, reason=found.reason,
            options=tuple(protocol.SuggestedFoothold(
                point_world_m=o.point_world, normal_world=o.normal_world,
                graspability_score=o.graspability, progress_m=o.progress_m,
                stability_margin_m=o.stability_margin_m, stability_after_m=o.stability_after_m,
                min_torque_margin_nm=o.min_torque_margin_nm, rank=o.rank)
                for o in found.options))

    def plan(self, message: protocol.PlanClimb) -> protocol.ClimbPlan:
        """A plan towards the goal; the goal becomes the one ``execute`` carries out."""
        goal, state = self._goal_for(message.goal_world_m, message.up_m)
        if self.planner is None:
            return protocol.ClimbPlan(id=message.id, goal_world_m=goal.point_world,
                                      stopped_because="no scored terrain: nothing to plan on")
        plan = self.planner.plan(state_from_robot(state), goal, max_steps=message.max_steps)
        with self._lock:
            if self._phase in ("running", "waiting_confirmation"):
                logger.info("a new plan while executing: the executor pauses")
                self._pause_locked("a new plan was asked for")
            self._goal = goal
            self._phase = "idle" if self._phase not in ("paused",) else "paused"
        return protocol.ClimbPlan(
            id=message.id, goal_world_m=goal.point_world,
            steps=tuple(_step_message(step) for step in plan.steps), reached=plan.reached,
            remaining_m=plan.remaining_m, stopped_because=plan.stopped_because)

    # ---- supervision (quick: called on the event loop) ------------------------------------
    def execute(self, mode: str) -> tuple[bool, str]:
        """Start executing the last plan's goal in ``mode`` (``step`` or ``run``)."""
        with self._lock:
            if self._goal is None or self.planner is None:
                return False, "no plan: send plan_climb first"
            if self._phase in ("running", "waiting_confirmation"):
                return False, f"already executing ({self._phase})"
            self._mode = mode
            self._actions += 1
            self._steps_done = 0
            self._visited = []
            self._start_T = np.asarray(self._state().T_world_base, dtype=float).copy()
            self._runner = None
            self._pause_reason = ""
            self._phase = "waiting_confirmation" if mode == "step" else "running"
            self._confirmed = False
        return True, f"executing the plan in {mode} mode"

    def control(self, action: str) -> tuple[bool, str]:
        """``confirm``, ``pause``, ``resume`` or ``abort`` (see the module docstring)."""
        with self._lock:
            if action == "abort":
                if self._goal is None:
                    return False, "nothing to abort"
                self._submit(robot_commands.Stop())
                self._phase, self._runner, self._goal = "aborted", None, None
                self._actions += 1
                return True, "aborted: the robot stops and holds"
            if action == "pause":
                if self._phase not in ("running", "waiting_confirmation"):
                    return False, f"nothing to pause ({self._phase})"
                self._pause_locked("paused by the operator")
                self._actions += 1
                return True, "paused"
            if action == "resume":
                if self._phase != "paused":
                    return False, f"not paused ({self._phase})"
                self._actions += 1
                self._pause_reason = ""
                self._phase = "waiting_confirmation" if self._mode == "step" else "running"
                return True, "resumed"
            # confirm
            if self._phase != "waiting_confirmation":
                return False, f"no step is waiting for confirmation ({self._phase})"
            self._actions += 1
            self._confirmed = True
            self._phase = "running"
            return True, "step confirmed"

    def pause(self, reason: str) -> None:
        """Pause on STOP or a lost heartbeat (the hub has already stopped the robot)."""
        with self._lock:
            if self._phase in ("running", "waiting_confirmation"):
                self._pause_locked(reason)

    def _pause_locked(self, reason: str) -> None:
        if self._runner is not None:
            self._submit(robot_commands.Stop())
        self._runner = None
        self._phase = "paused"
        self._pause_reason = reason
        logger.warning("climb paused: %s", reason)

    def progress(self) -> protocol.ClimbProgress | None:
        """The execution's state for the telemetry (None before any plan)."""
        with self._lock:
            if self._goal is None and self._phase == "idle":
                return None
            climbed = 0.0
            remaining = None
            try:
                T = np.asarray(self._state().T_world_base, dtype=float)
                if self._start_T is not None:
                    climbed = float((T[:3, 3] - self._start_T[:3, 3]) @ up_slope(self._start_T))
                if self._goal is not None:
                    remaining = self._goal.remaining_m(T)
            except RuntimeError:
                pass
            runner = self._runner
            return protocol.ClimbProgress(
                phase=self._phase, mode=self._mode,  # type: ignore[arg-type]
                steps_done=self._steps_done, climbed_m=climbed, remaining_m=remaining,
                current=None if runner is None else _step_message(runner.step),
                step_phase="" if runner is None else runner.phase,
                pause_reason=self._pause_reason, operator_actions=self._actions)

    # ---- the executor's thread ------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self._tick()
            except Exception as exc:  # keep supervising; pause and say why
                logger.exception("plan executor failed")
                with self._lock:
                    self._pause_locked(f"the executor failed: {type(exc).__name__}: {exc}")

    def _tick(self) -> None:
        with self._lock:
            if self._phase != "running" or self._goal is None or self.planner is None:
                return
            runner, goal = self._runner, self._goal
        state = self._state()
        if runner is None:
            estimate = state_from_robot(state)
            with self._lock:
                remember(self._visited, stance_of(self.planner.description, estimate))
                visited = tuple(self._visited)
            decision = self.planner.next_step(estimate, goal, (), visited)
            with self._lock:
                if self._phase != "running":
                    return  # paused while planning
                if decision.reached:
                    self._phase = "done"
                    self._pause_reason = "goal reached"
                    return
                if decision.step is None:
                    self._pause_locked(decision.reason)
                    return
                self._runner = StepRunner(decision.step)
            return
        with self._lock:
            if self._phase != "running" or self._runner is not runner:
                return
            status = runner.poll(self._state(), self._submit, time.monotonic())
            if status.outcome == "running":
                return
            self._runner = None
            if status.outcome == "done":
                self._steps_done += 1
                if self._mode == "step":
                    self._phase = "waiting_confirmation"
                return
            self._pause_locked(status.reason)
