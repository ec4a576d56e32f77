"""The state estimator: each tick, the base pose, every foot and every grip from the servos.

It combines the rigid fit of the anchored feet (:class:`BasePoseEstimator`; a foot is anchored
once its grip is verified) with one grip belief per limb (:class:`GripBelief`: closure angle
and current, then the pull test's verdict) and slip and fall detection
(:class:`SlipDetector`: measured joint loads, foot drift, base jumps), and the stability margin
of the verified grips. It is plain code: the control loop calls :meth:`StateEstimator.update`
with the latest readings. Nothing here reads the simulated world: only servo readings.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control._estimator import BasePoseEstimator
from robot.control._grip_belief import (
    CLOSED_STATES,
    COUNTED_STATES,
    Bite,
    GripBelief,
    GripIntent,
    GripState,
    GripThresholds,
)
from robot.control._prediction import StancePredictor
from robot.control._primitives import ServoReading
from robot.control._pull_test import PullOutcome
from robot.control._settings import ControlSettings
from robot.control._slip import Slip, SlipDetector
from robot.control.commands import LIMB_NAMES
from robot.kinematics import LimbChain, gravity_torques_for_chain, limb_chain

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """One tick's estimate: pose, feet [m, W], grips, drifts [m], margin [m], and news.

    ``alerts`` maps a limb whose grip slipped to the operator's words; ``slips`` are the new
    ones this tick (the loop freezes on them); ``loads_nm`` each closed limb's measured load
    (joint torques less its own weight's, norm) [N·m].
    """

    T_world_base: FloatArray
    feet_world: dict[str, FloatArray]
    grip: dict[str, GripState]
    contact: dict[str, bool]
    drift_m: dict[str, float]
    stability_margin_m: float
    events: tuple[str, ...] = field(default=())
    bite: dict[str, Bite | None] = field(default_factory=dict)
    pull_test: dict[str, str | None] = field(default_factory=dict)
    reason: dict[str, str] = field(default_factory=dict)
    alerts: dict[str, str] = field(default_factory=dict)
    slips: tuple[str, ...] = field(default=())
    loads_nm: dict[str, float] = field(default_factory=dict)

    @property
    def gripping(self) -> tuple[str, ...]:
        """Limbs whose grips are verified: the only ones counted on."""
        return tuple(limb for limb in LIMB_NAMES if self.grip[limb] in COUNTED_STATES)


class StateEstimator:
    """Base pose, grip states, slips and stability from the servo readings (module docstring).

    Parameters
    ----------
    description, settings : the robot and the controller's thresholds.
    predictor : computes the stability margin of the verified grips.
    T_world_base : where the robot starts (4, 4).
    open_target_rad : where a release opens the gripper to [rad, worm-wheel side].
    grip_current_a, bite_current_a : gripper currents [A] that end a close (a firm bite), and
        that show the spines met rock at all (a weak bite).
    """

    def __init__(
        self,
        description: RobotDescription,
        settings: ControlSettings,
        predictor: StancePredictor,
        T_world_base: FloatArray,
        *,
        open_target_rad: float,
        grip_current_a: float,
        bite_current_a: float,
    ) -> None:
        self.description = description
        self.settings = settings
        self.predictor = predictor
        self.pose = BasePoseEstimator(T_world_base, settings.slip_threshold_m)
        self._initial_T = np.asarray(T_world_base, dtype=float).copy()
        gripper = description.gripper
        thresholds = GripThresholds(
            open_rad=open_target_rad, closed_rad=gripper.closed_joint_rad,
            tolerance_rad=settings.gripper_tolerance_rad, stop_current_a=grip_current_a,
            bite_current_a=bite_current_a,
        )
        self.beliefs = {limb: GripBelief(limb, thresholds) for limb in LIMB_NAMES}
        self.slips = SlipDetector(settings.slip)
        self.alerts: dict[str, str] = {}
        self._candidates: dict[str, FloatArray] = {}
        self._applied: dict[str, int] = {}
        self._gravity = np.asarray(settings.gravity_world, dtype=float)
        self._last_stamp = 0.0

    @property
    def grip(self) -> dict[str, GripState]:
        """Each limb's grip state now."""
        return {limb: belief.state for limb, belief in self.beliefs.items()}

    def _joint_angles(self, measured: Mapping[str, ServoReading]) -> dict[str, FloatArray]:
        """Each limb's (4,) measured joint angles [rad]."""
        return {
            limb.name: np.array([measured[j].position_rad for j in limb.joint_names])
            for limb in self.description.limbs
        }

    def _chains(self, q_by_limb: Mapping[str, FloatArray]) -> dict[str, LimbChain]:
        """Every limb's FK, once per update (feet, margin, loads and CoM)."""
        return {limb.name: limb_chain(limb, q_by_limb[limb.name])
                for limb in self.description.limbs}

    def start(self, measured: Mapping[str, ServoReading], now_s: float = 0.0) -> Estimate:
        """First estimate: closed grippers are unverified until their start-up pull tests, but
        their feet fix the base at the pose the robot was placed in (a grip that then fails
        its pull test is let go of)."""
        chains = self._chains(self._joint_angles(measured))
        placed = {}
        for limb in LIMB_NAMES:
            state = self.beliefs[limb].start(measured[f"{limb}_gripper"].position_rad)
            if state in CLOSED_STATES:
                placed[limb] = chains[limb].foot_in_base
        self.pose.reset(self._initial_T, placed)
        return self.update(measured, dict.fromkeys(LIMB_NAMES), now_s=now_s)

    def _world(self, point_base: FloatArray) -> FloatArray:
        T = self.pose.T_world_base
        return np.asarray(T[:3, :3] @ point_base + T[:3, 3])

    def update(  # noqa: PLR0912 - one pass over the limbs, each step named below
        self,
        measured: Mapping[str, ServoReading],
        intents: Mapping[str, GripIntent],
        *,
        now_s: float = 0.0,
        pull_results: Mapping[str, PullOutcome] | None = None,
        busy: Collection[str] = (),
    ) -> Estimate:
        """Fit the base to the anchored feet, step every grip, look for slips.

        ``pull_results`` are the latest finished pull test per limb; ``busy`` the limbs whose
        loads change on purpose now (a pull test, a swing).
        """
        q_by_limb = self._joint_angles(measured)
        chains = self._chains(q_by_limb)
        feet_base = {limb: chain.foot_in_base for limb, chain in chains.items()}
        fit = self.pose.update(feet_base)
        events: list[str] = []
        slips: list[str] = []
        for limb in LIMB_NAMES:
            belief = self.beliefs[limb]
            previous = belief.state
            reading = measured[f"{limb}_gripper"]
            belief.update(intents.get(limb), reading.position_rad, reading.current_a)
            outcome = (pull_results or {}).get(limb)
            if outcome is not None and self._applied.get(limb) != outcome.serial:
                self._applied[limb] = outcome.serial
                belief.pull_result(outcome.passed, outcome.reason)
                if not outcome.passed:
                    events.append(f"{limb} pull test failed: {outcome.reason}")
            self._follow(limb, previous, belief, feet_base, events)
        anchors = self.pose.anchors
        drift = dict(fit.drift_m)
        for limb, where in self._candidates.items():
            drift[limb] = float(np.linalg.norm(self._world(feet_base[limb]) - where))
        loads = self._loads(measured, chains)
        counted = [limb for limb in LIMB_NAMES if self.beliefs[limb].state in COUNTED_STATES]
        exempt = set(busy) | {limb for limb in LIMB_NAMES if limb not in counted}
        stamp = max((r.stamp_s for r in measured.values()), default=0.0)
        fresh = stamp == 0.0 or stamp > self._last_stamp  # only new readings are evidence
        self._last_stamp = max(self._last_stamp, stamp)
        found = self.slips.update(now_s, {k: loads[k] for k in counted if k in loads}, drift,
                                  self.pose.T_world_base[:3, 3], exempt) if fresh else []
        for slip in found:
            message = self._slip_words(slip, counted)
            slips.append(message)
            events.append(message)
            logger.warning(message)
            if slip.limb is not None:
                self.beliefs[slip.limb].slipped(message)
                self.alerts[slip.limb] = message
                self.pose.forget(slip.limb)
                self._candidates.pop(slip.limb, None)
            else:
                self.alerts["base"] = message
        gripping = [limb for limb in LIMB_NAMES if self.beliefs[limb].state in COUNTED_STATES]
        margin = self.predictor.margin_m(self.pose.T_world_base, q_by_limb, gripping,
                                         chains=chains)
        grip = self.grip
        return Estimate(
            T_world_base=self.pose.T_world_base,
            feet_world=fit.feet_world,
            grip=grip,
            contact={limb: grip[limb] in CLOSED_STATES for limb in LIMB_NAMES},
            drift_m={k: v for k, v in drift.items() if k in anchors or k in self._candidates},
            stability_margin_m=margin if math.isfinite(margin) else math.nan,
            events=tuple(events),
            bite={limb: b.bite for limb, b in self.beliefs.items()},
            pull_test={limb: b.pull_test for limb, b in self.beliefs.items()},
            reason={limb: b.reason for limb, b in self.beliefs.items()},
            alerts=dict(self.alerts),
            slips=tuple(slips),
            loads_nm=loads,
        )

    def _follow(
        self,
        limb: str,
        previous: GripState,
        belief: GripBelief,
        feet_base: Mapping[str, FloatArray],
        events: list[str],
    ) -> None:
        """Anchors, candidates and alerts follow a grip's change of state."""
        state = belief.state
        if state == previous:
            return
        if state == "verified":
            self._candidates.pop(limb, None)
            if limb not in self.pose.anchors:  # a placed foot keeps its start anchor
                self.pose.anchor(limb, feet_base[limb])
            self.alerts.pop(limb, None)
        elif state == "unverified":
            self._candidates[limb] = self._world(feet_base[limb])
        else:
            self.pose.forget(limb)
            self._candidates.pop(limb, None)
            self.slips.forget(limb)
        if state in ("open", "closing"):
            self.alerts.pop(limb, None)
        if state == "slipped" and previous == "closing":
            events.append(f"{limb} {belief.reason}")
            logger.warning(events[-1])

    def _loads(
        self, measured: Mapping[str, ServoReading], chains: Mapping[str, LimbChain]
    ) -> dict[str, float]:
        """Each limb's load [N·m]: norm of its measured joint torques less its own weight's."""
        g_base = self.pose.T_world_base[:3, :3].T @ self._gravity
        loads = {}
        for limb in self.description.limbs:
            own = gravity_torques_for_chain(limb, chains[limb.name], g_base)
            tau = np.array([measured[j].torque_nm for j in limb.joint_names])
            loads[limb.name] = float(np.linalg.norm(tau - own))
        return loads

    @staticmethod
    def _slip_words(slip: Slip, counted: list[str]) -> str:
        """What happened and what the operator can do, in words."""
        if slip.limb is None:
            return (
                f"the base moved {1000 * slip.jump_m:.0f} mm at once: a fall or a slip; holding "
                "every grip closed with torque on: check the grips and the rope before any move"
            )
        others = [name for name in counted if name != slip.limb]
        what = []
        if slip.drift_m > 0.002:
            what.append(f"its foot moved {1000 * slip.drift_m:.0f} mm")
        if slip.peak_nm - slip.load_nm > 0.0:
            what.append(f"its joints unloaded ({slip.load_nm:.1f} of {slip.peak_nm:.1f} N·m)")
        held = (
            f"the other {len(others)} ({', '.join(others)}) hold" if len(others) >= 3
            else f"only {', '.join(others) or 'no grip'} hold: release nothing"
        )
        return (
            f"{slip.limb}'s grip slipped: {' and '.join(what) or 'it let go'}; {held}; "
            f"holding: re-grip {slip.limb} (release it, place it on other rock and grip) "
            "or secure the robot"
        )
