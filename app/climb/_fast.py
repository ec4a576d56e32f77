"""The robot's control stack in virtual time, against the simulated world without the bus.

``limbero climb --fast`` must run the same planner and the same safety checks as the real
server, for many walls, as fast as the CPU allows. This is :class:`robot.control.RobotSystem`'s
control tick without its threads, its bus and its wall clock: each tick the emulated servos
(:class:`robot.sim.EmulatedServo`, the same physics the emulated chain runs) are read in SI
units exactly as the bus thread would convert them, the state estimator and the high-level
controller run (commands are checked by the same ``HighLevelController.submit``), the goals
pass the same clip and are written to the servos, and the servos and the
:class:`robot.sim.ClimbingModel` load model are stepped by the tick's time. The control side
still sees only what the servos report; only the harness (``world``) is the truth.
"""

from __future__ import annotations

import math
from types import MappingProxyType
from typing import Any

from robot._description import RobotDescription
from robot.bus import JointStates, decode_hardware_error
from robot.bus._tables import (
    CENTER_TICK,
    CURRENT_UNIT_A,
    OPERATING_MODES,
    RAD_PER_TICK,
    RAD_S_PER_VELOCITY_UNIT,
    model_table,
)
from robot.bus._thread import CycleStats
from robot.bus._units import raw_to_si, si_to_raw
from robot.control import ControlSettings, RobotState
from robot.control._high_level import ControlView, HighLevelController
from robot.control._joint_controller import clip_goals
from robot.control._prediction import StancePredictor
from robot.control._primitives import ServoReading
from robot.control._snapshot import (
    build_state,
    servo_efficiencies,
    servo_power_figures,
    servo_torque_limits_nm,
)
from robot.control._state_estimator import StateEstimator
from robot.control._system import START_SETTLE_S
from robot.control._terrain import KnownSurface
from robot.control.commands import CommandResult
from robot.sim import ClimbingModel
from robot.sim._servo import EmulatedServo

_NO_STATS = CycleStats(0, 0.0, 0.0, 0.0, 0, 0, 0)


class FastRobot:
    """A robot on the simulated wall, stepped in virtual time (see the module docstring).

    Parameters
    ----------
    description : the robot.
    world : the climbing model (its start stance seeds the servos).
    terrain : the scored map the robot is given (its checks keep feet and base off the rock).
    settings : controller settings (the safety limits among them).
    rate_hz : control ticks per simulated second. 25 Hz by default: the primitives follow
        timed paths, so a coarser tick changes when goals are sampled, not which checks run;
        the servos' own position loops and the world still run every ``physics_step_s``.
    physics_step_s : longest physics sub-step [s] (the emulated chain's is 2 ms; 20 ms keeps
        the servos' position loop stable and costs a tenth of the CPU).
    """

    def __init__(
        self,
        description: RobotDescription,
        world: ClimbingModel,
        settings: ControlSettings | None = None,
        *,
        terrain: Any = None,
        rate_hz: float = 25.0,
        physics_step_s: float = 0.02,
    ) -> None:
        if not 1.0 <= rate_hz <= 1000.0:
            raise ValueError(f"rate_hz must be in [1, 1000], got {rate_hz}")
        self.description = description
        self.world = world
        self.settings = settings or ControlSettings()
        self.period_s = 1.0 / rate_hz
        self.substeps = max(1, math.ceil(self.period_s / physics_step_s - 1e-9))
        self.specs = description.motor_specs()
        start_ticks = world.start_positions_tick()
        self.servos: dict[str, EmulatedServo] = {
            name: EmulatedServo(spec.id, model_table(spec.model),
                                initial_position_tick=start_ticks.get(spec.id, CENTER_TICK))
            for name, spec in self.specs.items()
        }
        self._by_id = {servo.id: servo for servo in self.servos.values()}
        self._registers = {
            name: tuple(servo.model.register(r) for r in
                        ("Present_Position", "Present_Velocity", "Present_Current"))
            for name, servo in self.servos.items()
        }
        self._kt = {name: servo.model.torque_constant_nm_per_a
                    for name, servo in self.servos.items()}
        self._configure()
        self.predictor = StancePredictor(description, self.settings.gravity_world)
        self.surface = KnownSurface(world.incline_deg, terrain,
                                    palm_radius_m=description.gripper.grasp_search_radius_m)
        self.controller = HighLevelController(description, self.settings, self.predictor,
                                              self.surface)
        gripper_model = description.servo_model(description.gripper.model)
        self.estimator = StateEstimator(
            description, self.settings, self.predictor, world.base_pose_world(),
            open_target_rad=self.controller.open_rad,
            grip_current_a=self.controller.grip_current_a,
            bite_current_a=self.settings.bite_current_fraction * gripper_model.stall_current_a,
        )
        self._limits = description.joint_limits()
        self._torque_limits = servo_torque_limits_nm(description)
        self._standby_a, self._winding_ohm = servo_power_figures(description)
        self._efficiency = servo_efficiencies(description)
        self._sent: dict[str, float] = {}
        self.now_s = 0.0
        self._sequence = 0
        self._view: ControlView | None = None
        self._state: RobotState | None = None
        self._tick(first=True)

    # ---- the servos, as the bus would see them -------------------------------------------
    def _configure(self) -> None:
        """What ``configure_servos`` and the start's torque-on do over the bus."""
        for limb in self.description.limbs:
            for joint in limb.joints:
                servo, spec = self.servos[joint.name], self.specs[joint.name]
                servo.set("Operating_Mode", OPERATING_MODES[joint.operating_mode])
                if joint.operating_mode == "position":
                    low = si_to_raw(servo.model.register("Min_Position_Limit"),
                                    joint.lower_rad, spec)
                    high = si_to_raw(servo.model.register("Max_Position_Limit"),
                                     joint.upper_rad, spec)
                    servo.set("Min_Position_Limit", min(low, high))
                    servo.set("Max_Position_Limit", max(low, high))
            self.servos[limb.gripper_name].set("Operating_Mode",
                                               OPERATING_MODES["extended_position"])
        for servo in self.servos.values():
            servo.set("Goal_Position", round(servo.position_tick))
            servo.set("Torque_Enable", 1)

    def _read(self) -> JointStates:
        """Present position, velocity, current, temperature and voltage of every servo, in SI
        units through the bus's own conversions, rounded to the registers' units (what a sync
        read would return; read off the servo's state instead of its register bytes)."""
        positions, velocities, currents, torques, temperatures, voltages, faults = (
            {}, {}, {}, {}, {}, {}, {})
        for name, servo in self.servos.items():
            spec = self.specs[name]
            registers = self._registers[name]
            present = servo.position_tick + servo.integral_tick + servo.deflection_tick
            positions[name] = raw_to_si(registers[0], round(present), spec)
            velocities[name] = raw_to_si(
                registers[1], round(servo.velocity_tick_s * RAD_PER_TICK
                                    / RAD_S_PER_VELOCITY_UNIT), spec)
            current = raw_to_si(registers[2], round(servo.current_a / CURRENT_UNIT_A), spec)
            currents[name] = current
            torques[name] = current * self._kt[name] * spec.reduction * spec.efficiency
            temperatures[name] = float(round(servo.temperature_c))
            voltages[name] = round(servo.input_voltage_v * 10) / 10.0
            faults[name] = servo.hardware_error
        return JointStates(
            timestamp_s=self.now_s, positions_rad=MappingProxyType(positions),
            velocities_rad_s=MappingProxyType(velocities), currents_a=MappingProxyType(currents),
            torques_nm=MappingProxyType(torques), temperatures_c=MappingProxyType(temperatures),
            voltages_v=MappingProxyType(voltages), faults=MappingProxyType(faults), stale=False,
            stats=_NO_STATS,
        )

    def _write_goals(self, goals: dict[str, float]) -> None:
        clipped = clip_goals(goals, self._sent, self._limits, self.settings.max_goal_step_rad)
        for name, value in clipped.items():
            servo = self.servos[name]
            try:
                raw = si_to_raw(servo.model.register("Goal_Position"), value, self.specs[name])
            except ValueError:
                continue
            servo.set("Goal_Position", raw)
            servo.instruction_received()
            self._sent[name] = value

    def _physics(self) -> None:
        """The world's loads on the horns and the servos' motion, as the emulated chain steps
        them: the motors' positions (the springs' rest) and stiffness go to the world, and the
        horns' deflection it computes comes back into each servo's Present Position."""
        dt = self.period_s / self.substeps
        for _ in range(self.substeps):
            motors = {sid: s.horn_position_rad for sid, s in self._by_id.items()}
            loads = self.world.horn_torques(
                motors,
                {sid: s.torque_enabled for sid, s in self._by_id.items()},
                dt,
                stiffness_nm_per_rad={sid: s.horn_stiffness_nm_per_rad
                                      for sid, s in self._by_id.items()},
            )
            for sid, horn in self.world.present_horn_positions_rad().items():
                servo = self._by_id.get(sid)
                if servo is not None and servo.torque_enabled:
                    servo.deflection_tick = (horn - motors[sid]) / RAD_PER_TICK
            for sid, servo in self._by_id.items():
                servo.step(dt, float(loads.get(sid, 0.0)))

    # ---- the control tick (RobotSystem._tick without threads) ----------------------------
    def _tick(self, *, first: bool = False) -> None:
        states = self._read()
        now = self.now_s
        measured = {name: ServoReading(states.positions_rad[name], states.currents_a[name],
                                       states.torques_nm.get(name, 0.0), now)
                    for name in states.positions_rad}
        faults = {name: tuple(decode_hardware_error(status)) or ("hardware alert",)
                  for name, status in states.faults.items() if status}
        controller = self.controller
        if first:
            estimate = self.estimator.start(measured, now)
            self._sent = {name: reading.position_rad for name, reading in measured.items()}
            if self.settings.pull_test_at_start:
                controller.queue_pull_tests(
                    [limb for limb, g in estimate.grip.items() if g == "unverified"],
                    not_before_s=now + START_SETTLE_S,
                )
        else:
            estimate = self.estimator.update(
                measured, controller.intent, now_s=now,
                pull_results=controller.pull_results, busy=controller.busy_limbs,
            )
        for event in estimate.events:
            controller.report(event)
        for slip in estimate.slips:  # a slip or a fall: freeze and hold, grips closed
            controller.freeze(slip, now)
        known = self._view.faults if self._view is not None else {}
        new = sorted(set(faults) - set(known))
        if new:
            controller.freeze(
                "servo fault on " + ", ".join(f"{n} ({', '.join(faults[n])})" for n in new)
                + ": motion stopped", now, keep_pull_tests=True)
        limp = [name for name in faults if name in measured]
        self._view = ControlView(now, {n: r.position_rad for n, r in measured.items()},
                                 estimate.T_world_base, estimate.grip, faults, True)
        if not first:
            controller.after_estimate(self._view)  # e.g. start a queued pull test
        goals = controller.step(now, measured)
        controller.hold(measured, limp)
        for name in limp:
            goals[name] = measured[name].position_rad
        controller.bus_requests.clear()  # no bus: torque and reboot requests are not served
        if not first:
            self._write_goals({n: q for n, q in goals.items() if n not in limp})
        self._sequence += 1
        self._state = build_state(
            description=self.description, sequence=self._sequence, states=states,
            estimate=estimate, faults=faults, goals=controller.goals,
            torque_limits_nm=self._torque_limits, torque_enabled=True,
            swing_limb=controller.swing_limb, primitive=controller.primitive,
            now_s=now, last_event=controller.last_event,
            standby_current_a=self._standby_a, winding_ohm=self._winding_ohm,
            efficiency=self._efficiency,
        )

    # ---- the RobotSystem-like API --------------------------------------------------------
    def advance(self, seconds: float) -> None:
        """Run the control loop and the world for ``seconds`` of simulated time."""
        ticks = max(1, round(seconds / self.period_s))
        for _ in range(ticks):
            self._physics()
            self.now_s += self.period_s
            self._tick()

    def submit(self, command: object) -> CommandResult:
        """Check and start ``command`` exactly as ``RobotSystem.submit`` does."""
        assert self._view is not None
        view = ControlView(self.now_s, self._view.positions_rad, self._view.T_world_base,
                           self._view.grip, self._view.faults, self._view.torque_enabled)
        return self.controller.submit(command, view)  # type: ignore[arg-type]

    def state(self) -> RobotState:
        """The latest snapshot (as ``RobotSystem.state``)."""
        assert self._state is not None
        return self._state
