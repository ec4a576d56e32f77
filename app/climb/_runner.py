"""One plan step carried out as an operator would: the same commands, in the same order.

A swing is select, release, (wait until open), set the foothold, (wait for the swing),
grip, (wait until the grip is verified: it pull-tests itself); a base move is one
``MoveBase`` and its wait. Each command goes through the robot's own checks (``submit``), so
a refusal here is the refusal the operator would get. :class:`StepRunner` is a small state
machine polled with the latest :class:`robot.control.RobotState`; it works the same against
the real ``RobotSystem`` (the server's executor) and the virtual-time ``FastRobot``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from robot.control import CommandResult, RobotState
from robot.control.commands import (
    Command,
    Grip,
    MoveBase,
    Release,
    SelectSwingLimb,
    SetFoothold,
)
from robot.planner import PlanStep

Outcome = Literal["running", "done", "refused", "fault", "slip", "timeout"]
PHASE_TIMEOUT_S = 30.0
"""Longest wait [s] for one phase (a gripper to open or close, a swing, a base move)."""


@dataclass(frozen=True)
class RunnerStatus:
    """Where the step is: ``outcome`` (``running`` until done or failed), its phase, why."""

    outcome: Outcome
    phase: str
    reason: str = ""
    refusal: CommandResult | None = None


class StepRunner:
    """Carries out one :class:`~robot.planner.PlanStep` (module docstring).

    ``poll(state, submit, now_s)`` submits the next command when its turn comes and returns
    the status; call it after every new state until the outcome is not ``running``.
    """

    def __init__(self, step: PlanStep) -> None:
        self.step = step
        self._phase = 0
        self._since_s: float | None = None
        self.commands_sent = 0
        if step.kind == "swing":
            assert step.limb and step.point_world and step.normal_world
            limb = step.limb
            self._plan: list[tuple[str, Command | None]] = [
                ("select", SelectSwingLimb(limb)),
                ("release", Release(limb)),
                ("opening", None),
                ("swing", SetFoothold(limb, step.point_world, step.normal_world)),
                ("swinging", None),
                ("grip", Grip(limb)),
                ("closing", None),
            ]
        else:
            assert step.displacement_world is not None
            self._plan = [("move_base", MoveBase(step.displacement_world)), ("moving", None)]

    @property
    def phase(self) -> str:
        """The phase now (``done`` at the end)."""
        return self._plan[self._phase][0] if self._phase < len(self._plan) else "done"

    def poll(
        self, state: RobotState, submit: Callable[[Command], CommandResult], now_s: float
    ) -> RunnerStatus:
        """Advance as far as ``state`` allows; submit at most one command per call."""
        if state.faults:
            names = ", ".join(f"{n} ({', '.join(f)})" for n, f in sorted(state.faults.items()))
            return RunnerStatus("fault", self.phase, f"fault on {names}")
        lost = sorted(name for name, limb_state in state.limbs.items()
                      if limb_state.grip == "slipped" and name != self.step.limb)
        if lost:  # a grip that carries the robot let go: nothing else happens until it is seen to
            return RunnerStatus("slip", self.phase, f"{', '.join(lost)} lost the grip during "
                                f"the {self.phase} ({state.last_event or 'a slip'})")
        while self._phase < len(self._plan):
            name, command = self._plan[self._phase]
            if command is not None:
                result = submit(command)
                self.commands_sent += 1
                if not result.accepted:
                    return RunnerStatus("refused", name, f"{name} refused: {result.message}",
                                        result)
                self._phase += 1
                self._since_s = now_s
                return RunnerStatus("running", self.phase)
            waited = self._wait(name, state)
            if waited is None:
                if self._since_s is not None and now_s - self._since_s > PHASE_TIMEOUT_S:
                    return RunnerStatus("timeout", name,
                                        f"{name} did not finish within {PHASE_TIMEOUT_S:.0f} s")
                return RunnerStatus("running", name)
            if waited.outcome != "done":
                return waited
            self._phase += 1
            self._since_s = now_s
        return RunnerStatus("done", "done")

    def _wait(self, phase: str, state: RobotState) -> RunnerStatus | None:
        """None while ``phase`` is still going, else its outcome."""
        if state.primitive is not None:
            return None
        limb = self.step.limb
        if phase == "opening":
            assert limb is not None
            return RunnerStatus("done", phase) if state.limbs[limb].grip == "open" else None
        if phase == "swinging":
            return RunnerStatus("done", phase)
        if phase == "closing":  # the grip closes, then pull-tests itself
            assert limb is not None
            grip = state.limbs[limb].grip
            if grip == "verified":
                return RunnerStatus("done", phase)
            if grip == "slipped":
                return RunnerStatus("slip", phase, f"{limb}'s grip does not hold "
                                    f"({state.last_event or 'no bite or a failed pull test'})")
            return None
        # the base move: every grip must still hold at its end
        loose = [name for name, limb_state in sorted(state.limbs.items())
                 if limb_state.grip != "verified"]
        if loose:
            return RunnerStatus("slip", phase, f"{', '.join(loose)} lost the grip while the "
                                "base moved")
        return RunnerStatus("done", phase)


def min_joint_torque_margin_nm(state: RobotState) -> float:
    """The smallest measured torque margin [N·m] of the limb joints (grippers excluded)."""
    margins = [joint.torque_margin_nm for name, joint in state.joints.items()
               if not name.endswith("_gripper")]
    return min(margins) if margins else math.nan
