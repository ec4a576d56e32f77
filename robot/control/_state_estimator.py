"""The state estimator: each tick, the base pose, every foot and every grip from the servos.

It combines the rigid fit of the gripping feet (:class:`BasePoseEstimator`) with the grip
state machine (:func:`classify_grip`) fed by the gripper servos and the last grip commands,
and the stability margin of the firm grips. It is plain code: the control loop calls
:meth:`StateEstimator.update` with the latest readings.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control._estimator import (
    HOLDING_STATES,
    BasePoseEstimator,
    GripIntent,
    GripState,
    classify_grip,
)
from robot.control._prediction import StancePredictor
from robot.control._primitives import ServoReading
from robot.control._settings import ControlSettings
from robot.control.commands import LIMB_NAMES
from robot.kinematics import LimbChain, limb_chain

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """One tick's estimate: pose, feet [m, W], grips, drifts [m], margin [m], and news."""

    T_world_base: FloatArray
    feet_world: dict[str, FloatArray]
    grip: dict[str, GripState]
    contact: dict[str, bool]
    drift_m: dict[str, float]
    stability_margin_m: float
    events: tuple[str, ...] = field(default=())

    @property
    def gripping(self) -> tuple[str, ...]:
        """Limbs that hold firmly."""
        return tuple(limb for limb in LIMB_NAMES if self.grip[limb] == "gripped")


class StateEstimator:
    """Base pose, grip states and stability from the servo readings (see the module docstring).

    Parameters
    ----------
    description, settings : the robot and the controller's thresholds.
    predictor : computes the stability margin of the firm grips.
    T_world_base : where the robot starts (4, 4).
    open_target_rad : where a release opens the gripper to [rad, worm-wheel side].
    grip_current_a, bite_current_a : gripper currents [A] that end a close, and that show the
        spines met rock.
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
        self.closed_rad = gripper.closed_joint_rad
        self.open_rad = gripper.open_joint_rad
        self.open_target_rad = open_target_rad
        self.grip_current_a = grip_current_a
        self.bite_current_a = bite_current_a
        self.grip: dict[str, GripState] = {}
        self._bitten: dict[str, bool] = dict.fromkeys(LIMB_NAMES, True)

    def _joint_angles(self, measured: Mapping[str, ServoReading]) -> dict[str, FloatArray]:
        """Each limb's (4,) measured joint angles [rad]."""
        return {
            limb.name: np.array([measured[j].position_rad for j in limb.joint_names])
            for limb in self.description.limbs
        }

    def _chains(self, q_by_limb: Mapping[str, FloatArray]) -> dict[str, LimbChain]:
        """Every limb's FK, once per update (feet, margin and CoM)."""
        return {limb.name: limb_chain(limb, q_by_limb[limb.name])
                for limb in self.description.limbs}

    def _feet_base(self, measured: Mapping[str, ServoReading]) -> dict[str, FloatArray]:
        chains = self._chains(self._joint_angles(measured))
        return {limb: chain.foot_in_base for limb, chain in chains.items()}

    def start(self, measured: Mapping[str, ServoReading]) -> Estimate:
        """First estimate: grips from the gripper positions; closed ones anchored at the start."""
        feet_base = self._feet_base(measured)
        for limb in LIMB_NAMES:
            reading = measured[f"{limb}_gripper"]
            self.grip[limb] = classify_grip(
                "open", None, reading.position_rad, reading.current_a,
                open_rad=self.open_rad, closed_rad=self.closed_rad,
                tolerance_rad=self.settings.gripper_tolerance_rad,
                grip_current_a=self.grip_current_a, drifting=False,
            )
        holding = {limb: feet_base[limb] for limb in LIMB_NAMES
                   if self.grip[limb] in HOLDING_STATES}
        self.pose.reset(self._initial_T, holding)
        return self.update(measured, dict.fromkeys(LIMB_NAMES))

    def update(
        self, measured: Mapping[str, ServoReading], intents: Mapping[str, GripIntent]
    ) -> Estimate:
        """Fit the base to the anchored feet, then step every limb's grip state."""
        q_by_limb = self._joint_angles(measured)
        chains = self._chains(q_by_limb)
        feet_base = {limb: chain.foot_in_base for limb, chain in chains.items()}
        fit = self.pose.update(feet_base)
        events: list[str] = []
        for limb in LIMB_NAMES:
            reading = measured[f"{limb}_gripper"]
            previous = self.grip[limb]
            intent = intents.get(limb)
            if intent != "close" or previous == "open":
                self._bitten[limb] = intent is None  # start-up grips are taken as holding
            if abs(reading.current_a) >= self.bite_current_a:
                self._bitten[limb] = True
            drift = fit.drift_m.get(limb, 0.0)
            state = classify_grip(
                previous, intent, reading.position_rad, reading.current_a,
                open_rad=self.open_target_rad, closed_rad=self.closed_rad,
                tolerance_rad=self.settings.gripper_tolerance_rad,
                grip_current_a=self.grip_current_a,
                drifting=drift > self.settings.slip_threshold_m,
                bitten=self._bitten[limb],
            )
            anchored = limb in self.pose.anchors
            if state == "gripped" and not anchored:
                self.pose.anchor(limb, feet_base[limb])
            elif state not in HOLDING_STATES and anchored:
                self.pose.forget(limb)
            if state == "slipping" and previous != "slipping":
                if self._bitten[limb]:
                    logger.warning("%s is slipping (%.1f mm)", limb, 1000 * drift)
                    events.append(f"{limb} is slipping ({1000 * drift:.0f} mm)")
                else:
                    events.append(f"{limb} closed on nothing: no grip")
                    logger.warning(events[-1])
            self.grip[limb] = state
        anchors = self.pose.anchors
        gripping = [limb for limb in LIMB_NAMES if self.grip[limb] == "gripped"]
        margin = self.predictor.margin_m(self.pose.T_world_base, q_by_limb, gripping,
                                         chains=chains)
        return Estimate(
            T_world_base=self.pose.T_world_base,
            feet_world=fit.feet_world,
            grip=dict(self.grip),
            contact={limb: self.grip[limb] in HOLDING_STATES and limb in anchors
                     for limb in LIMB_NAMES},
            drift_m=fit.drift_m,
            stability_margin_m=margin if math.isfinite(margin) else math.nan,
            events=tuple(events),
        )
