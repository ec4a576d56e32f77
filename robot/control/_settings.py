"""The controllers' tuning: speeds, clearances, thresholds and the safety margins."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from robot.control._pull_test import PullTestSettings
from robot.control._slip import SlipSettings
from robot.control.commands import JOG_EXPIRY_S
from robot.control.safety import SafetyLimits


@dataclass(frozen=True)
class ControlSettings:
    """How the robot moves and what it watches for.

    Attributes
    ----------
    joint_speed_fraction : fraction of each servo's no-load speed (at the joint) a path may use.
    joint_acceleration_rad_s2 : joint acceleration limit of every path [rad/s²].
    swing_clearance_m : how far a swinging foot lifts off and approaches along the normals [m].
    path_spacing_m : spacing of the IK samples along a foot path [m].
    gripper_speed_fraction : fraction of the gripper servo's no-load speed used to close/open.
    grip_current_fraction : gripper current, as a fraction of its servo's stall current, at
        which closing stops (the spines have bitten).
    bite_current_fraction : gripper current, as a fraction of its servo's stall current, that
        shows the spines met rock while closing; a gripper that closes without it closed on
        nothing.
    gripper_tolerance_rad : how close [rad, worm-wheel side] to its target a gripper counts as
        there.
    release_closure : closure (0 open .. 1 closed) a release opens to.
    release_unload_s : before its gripper opens, a released limb's goals move over this long
        [s] from the stance's to those that carry only its own weight (the others take its
        load first, so the opening palm does not spring into the rock); 0 opens at once.
    slip_threshold_m : drift of a gripped foot's world position that marks it slipping [m].
    jog_expiry_s : a jog stops this long after its last renewal [s].
    stale_limit_s : servo readings older than this [s] (the chain stopped answering) stop all
        motion, as a servo fault does, until fresh ones arrive. Lost replies alone make gaps
        of up to ~0.7 s with the emulator on a loaded host, hence 2 s.
    max_goal_step_rad : the joint controller never moves a goal by more than this per tick
        [rad] (a last line of defence against jumps).
    gravity_world : gravity acceleration in W [m/s²] (the model's IMU).
    foothold_depth_tolerance_m : how far [m] below the known rock surface under it a foothold
        may lie (map noise, a palm pressing on a knob); deeper is inside the rock.
    base_clearance_m : smallest gap [m] a base move keeps between the body and the rock (the
        scored map and the wall plane), along the whole move.
    hanging_torque_nm : a holding limb with a joint torque [N·m] at least this large carries
        the robot: torque off is refused then unless a person holds it.
    safety : the margins the safety rules keep.
    pull_test : how a pull test loads a new grip (``robot/control/_pull_test.py``).
    pull_test_after_grip : run a pull test by itself after every grip that bit.
    pull_test_at_start : pull-test each grip closed at start-up (placed by hand), one by one.
    slip : the slip and fall detector's thresholds (``robot/control/_slip.py``).
    """

    joint_speed_fraction: float = 0.6
    joint_acceleration_rad_s2: float = 4.0
    swing_clearance_m: float = 0.03
    path_spacing_m: float = 0.005
    gripper_speed_fraction: float = 0.95
    grip_current_fraction: float = 0.5
    bite_current_fraction: float = 0.08
    gripper_tolerance_rad: float = 0.02
    release_closure: float = 0.0
    release_unload_s: float = 0.4
    slip_threshold_m: float = 0.01
    jog_expiry_s: float = JOG_EXPIRY_S
    max_goal_step_rad: float = 0.05
    stale_limit_s: float = 2.0
    gravity_world: tuple[float, float, float] = (0.0, 0.0, -9.81)
    foothold_depth_tolerance_m: float = 0.02
    base_clearance_m: float = 0.02
    hanging_torque_nm: float = 0.3
    safety: SafetyLimits = field(default_factory=SafetyLimits)
    pull_test: PullTestSettings = field(default_factory=PullTestSettings)
    pull_test_after_grip: bool = True
    pull_test_at_start: bool = True
    slip: SlipSettings = field(default_factory=SlipSettings)

    def __post_init__(self) -> None:
        positive = {
            "joint_speed_fraction": self.joint_speed_fraction,
            "joint_acceleration_rad_s2": self.joint_acceleration_rad_s2,
            "swing_clearance_m": self.swing_clearance_m,
            "path_spacing_m": self.path_spacing_m,
            "gripper_speed_fraction": self.gripper_speed_fraction,
            "grip_current_fraction": self.grip_current_fraction,
            "bite_current_fraction": self.bite_current_fraction,
            "gripper_tolerance_rad": self.gripper_tolerance_rad,
            "slip_threshold_m": self.slip_threshold_m,
            "jog_expiry_s": self.jog_expiry_s,
            "max_goal_step_rad": self.max_goal_step_rad,
            "stale_limit_s": self.stale_limit_s,
            "foothold_depth_tolerance_m": self.foothold_depth_tolerance_m,
            "base_clearance_m": self.base_clearance_m,
            "hanging_torque_nm": self.hanging_torque_nm,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.joint_speed_fraction > 1 or self.gripper_speed_fraction > 1:
            raise ValueError("speed fractions must be at most 1 (the servo's no-load speed)")
        if not (math.isfinite(self.release_unload_s) and 0.0 <= self.release_unload_s <= 5.0):
            raise ValueError(
                f"release_unload_s must be within 0..5 s, got {self.release_unload_s!r}"
            )
        if not 0.0 <= self.release_closure < 1.0:
            raise ValueError(f"release_closure must be in [0, 1), got {self.release_closure}")
