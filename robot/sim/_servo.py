"""One emulated X-series servo: its control table and what the motor does between packets.

The behaviour follows the e-Manual where it matters to a controller: torque enable gates motion,
EEPROM writes need torque off, goal position is followed along a trapezoidal profile (profile
velocity 0 = the model's speed under load), overload cuts torque until reboot, the bus watchdog
stops motion, a reboot resets RAM (goal = present position, multi-turn count lost) and keeps EEPROM.
Units inside: horn ticks (float) and ticks/s; current A; temperature °C.
"""

from __future__ import annotations

import math

from robot.bus._tables import (
    CURRENT_UNIT_A,
    RAD_PER_TICK,
    RAD_S2_PER_ACCELERATION_UNIT,
    RAD_S_PER_VELOCITY_UNIT,
    TICKS_PER_REV,
    ModelTable,
    Register,
)
from robot.sim._protocol2 import (
    ALERT,
    ERR_ACCESS,
    ERR_DATA_LENGTH,
    ERR_DATA_LIMIT,
    ERR_DATA_RANGE,
    ERR_RESULT_FAIL,
)

OVERLOAD_BIT = 1 << 5
OVERHEAT_BIT = 1 << 2
AMBIENT_C = 25.0
#: Thermal time constant [s] and the temperature rise at stall current in steady state [°C].
THERMAL_TAU_S = 300.0
STALL_RISE_C = 70.0
#: A stalled servo's integrator drives its current from 0 to the current limit in this time [s].
STALL_RAMP_S = 0.2
INPUT_VOLTAGE_V = 12.0
INPUT_VOLTAGE_BIT = 1 << 0
#: Standby current [A] of an X-series servo (the XM430's data sheet figure, used for both models).
STANDBY_CURRENT_A = 0.04
#: A horn with torque off is backdriven through its gear train: it slips past a static friction
#: of this fraction of the stall torque, then moves at (load - friction) / damping, the damping
#: being this fraction of stall torque / no-load speed [N·m·s/rad].
BACKDRIVE_FRICTION = 0.02
BACKDRIVE_DAMPING = 0.1
PWM_FULL = 885.0

_GOALS = ("Goal_Position", "Goal_Velocity", "Goal_Current", "Goal_PWM")


class EmulatedServo:
    """State and behaviour of one servo; not thread-safe (the chain serialises access)."""

    def __init__(
        self,
        servo_id: int,
        model: ModelTable,
        *,
        overload_fraction: float = 0.9,
        overload_time_s: float = 0.5,
        initial_position_tick: float = 2048.0,
    ) -> None:
        if not 0 < overload_fraction:
            raise ValueError(f"overload_fraction must be > 0, got {overload_fraction}")
        self.id = servo_id
        self.model = model
        self.overload_fraction = overload_fraction
        self.overload_time_s = overload_time_s
        self.table = bytearray(model.table_size)
        self._regs = model.registers
        self._by_address: list[Register | None] = [None] * model.table_size
        for reg in self._regs.values():
            for a in range(reg.address, reg.end):
                self._by_address[a] = reg
        self.position_tick = float(initial_position_tick)
        self.velocity_tick_s = 0.0
        self.current_a = 0.0
        self.temperature_c = AMBIENT_C
        self.input_voltage_v = INPUT_VOLTAGE_V
        self.load_torque_nm = 0.0
        self.deflection_tick = 0.0
        """Horn minus the spring's rest [ticks]: the position loop's spring under load."""
        self.integral_tick = 0.0
        """The position loop's integral action, as a shift of the spring's rest [ticks]."""
        self.stalled = False
        self.unplugged = False
        self._stall_current_a = 0.0
        self._overload_s = 0.0
        self._since_instruction_s = 0.0
        self._clock_s = 0.0
        self._kt = model.torque_constant_nm_per_a
        self._ticks_per_rad = 1.0 / RAD_PER_TICK
        self._reset_table(keep_eeprom=False)

    # ---- control table -------------------------------------------------------------------
    def _reset_table(self, *, keep_eeprom: bool) -> None:
        for reg in self._regs.values():
            if keep_eeprom and reg.area == "EEPROM":
                continue
            self.set(reg.name, reg.default)
        self.set("Model_Number", self.model.model_number)
        self.set("Firmware_Version", self.model.firmware_version)
        self.set("ID", self.id)
        self.set("Goal_Position", round(self.position_tick))
        self.refresh_present()

    def get(self, name: str) -> int:
        """Raw value of register ``name``."""
        reg = self._regs[name]
        return int.from_bytes(self.table[reg.address : reg.end], "little", signed=reg.signed)

    def set(self, name: str, raw: int) -> None:
        """Store a raw value (no checks: this is the servo itself writing)."""
        reg = self._regs[name]
        self.table[reg.address : reg.end] = int(raw).to_bytes(reg.size, "little", signed=reg.signed)

    @property
    def torque_enabled(self) -> bool:
        """Torque Enable = 1."""
        return self.table[self._regs["Torque_Enable"].address] == 1

    @property
    def hardware_error(self) -> int:
        """Hardware Error Status."""
        return self.table[self._regs["Hardware_Error_Status"].address]

    def error_byte(self, result: int = 0) -> int:
        """Status error byte: ``result`` plus the alert bit when a hardware error is latched."""
        return result | (ALERT if self.hardware_error else 0)

    def refresh_present(self) -> None:
        """Write the motor's state into the Present_* registers before a read."""
        rpm_units = self.velocity_tick_s * RAD_PER_TICK / RAD_S_PER_VELOCITY_UNIT
        self.set("Present_Position",
                 round(self.position_tick + self.integral_tick + self.deflection_tick))
        self.set("Position_Trajectory", round(self.position_tick))
        self.set("Present_Velocity", round(rpm_units))
        self.set("Velocity_Trajectory", round(rpm_units))
        self.set("Present_Current", max(-32768, min(32767, round(self.current_a / CURRENT_UNIT_A))))
        self.set("Present_Input_Voltage", round(self.input_voltage_v * 10))
        self.set("Present_Temperature", max(0, min(255, round(self.temperature_c))))
        self.set("Moving", int(abs(rpm_units) > self.get("Moving_Threshold")))
        self.set("Realtime_Tick", int(self._clock_s * 1000) % 32768)

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """(error byte, data) for a READ of ``length`` bytes at ``address``."""
        if length <= 0:
            return self.error_byte(ERR_DATA_LENGTH), b""
        if address < 0 or address + length > len(self.table):
            return self.error_byte(ERR_ACCESS), b""
        self.refresh_present()
        return self.error_byte(), bytes(self.table[address : address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE; return the status error byte. Nothing changes unless all is valid."""
        end = address + len(data)
        if not data:
            return self.error_byte(ERR_DATA_LENGTH)
        if address < 0 or end > len(self.table):
            return self.error_byte(ERR_ACCESS)
        values: list[tuple[Register, int]] = []
        a = address
        while a < end:
            reg = self._by_address[a]
            if reg is None or not reg.writable:
                return self.error_byte(ERR_ACCESS)
            if reg.address != a or reg.end > end:
                return self.error_byte(ERR_DATA_LENGTH)
            if reg.area == "EEPROM" and self.torque_enabled:
                return self.error_byte(ERR_ACCESS)
            raw = int.from_bytes(data[a - address : reg.end - address], "little", signed=reg.signed)
            if not reg.minimum <= raw <= reg.maximum:
                return self.error_byte(ERR_DATA_LIMIT)
            values.append((reg, raw))
            a = reg.end
        for reg, raw in values:
            error = self._check_value(reg, raw)
            if error:
                return self.error_byte(error)
        for reg, raw in values:
            self.set(reg.name, raw)
            if reg.name == "Torque_Enable" and raw == 0:
                self._release_spring()
        return self.error_byte()

    def _check_value(self, reg: Register, raw: int) -> int:
        """Result code for writing ``raw`` into ``reg`` given the servo's state (0 = fine)."""
        if reg.name in _GOALS and self.get("Bus_Watchdog") < 0:
            return ERR_DATA_RANGE
        if reg.name == "Goal_Position" and self.get("Operating_Mode") in (3, 5):
            if not self.get("Min_Position_Limit") <= raw <= self.get("Max_Position_Limit"):
                return ERR_DATA_LIMIT
        if reg.name == "Torque_Enable" and raw == 1 and self.hardware_error:
            return ERR_RESULT_FAIL
        return 0

    def _release_spring(self) -> None:
        """Torque off: the position loop lets go, the horn stays where the load had put it."""
        self.position_tick += self.integral_tick + self.deflection_tick
        self.deflection_tick = 0.0
        self.integral_tick = 0.0
        self.velocity_tick_s = 0.0
        self._stall_current_a = 0.0

    @property
    def horn_stiffness_nm_per_rad(self) -> float:
        """The position loop's spring [N·m/rad at the horn]: stall torque x (P gain / 128) / 885
        per tick (see ``robot.sim._compliance``); 0 with torque off or outside position modes."""
        if not self.torque_enabled or self.get("Operating_Mode") not in (3, 4, 5):
            return 0.0
        kpp = self.get("Position_P_Gain") / 128.0
        return self.model.stall_torque_nm * kpp / PWM_FULL * self._ticks_per_rad

    def supply_power_w(self) -> float:
        """What this servo draws from the supply [W]: winding loss I^2 R (R = rated voltage /
        stall current), the mechanical power it delivers (none recovered when driven back), and
        its standby draw."""
        resistance = INPUT_VOLTAGE_V / self.model.stall_current_a
        omega = self.velocity_tick_s / self._ticks_per_rad
        mechanical = max(0.0, self._kt * self.current_a * omega)
        standby = STANDBY_CURRENT_A * self.input_voltage_v
        return self.current_a**2 * resistance + mechanical + standby

    # ---- events --------------------------------------------------------------------------
    def instruction_received(self) -> None:
        """An instruction addressed this servo: feed its bus watchdog."""
        self._since_instruction_s = 0.0

    def reboot(self) -> None:
        """REBOOT: RAM back to defaults (goal = present position, torque off), EEPROM kept,
        hardware error cleared, the multi-turn count lost."""
        self._release_spring()
        self.position_tick = math.fmod(self.position_tick, TICKS_PER_REV)
        if self.position_tick < 0:
            self.position_tick += TICKS_PER_REV
        self.velocity_tick_s = 0.0
        self.current_a = 0.0
        self._stall_current_a = 0.0
        self._overload_s = 0.0
        self._since_instruction_s = 0.0
        self._reset_table(keep_eeprom=True)

    def latch_fault(self, bits: int) -> None:
        """Latch Hardware Error Status bits; cut torque if any of them is selected in Shutdown
        (63; factory 52 = overheating, electrical shock, overload, not input voltage)."""
        self.set("Hardware_Error_Status", self.hardware_error | bits)
        if bits & self.get("Shutdown"):
            self.set("Torque_Enable", 0)
            self._release_spring()

    # ---- physics -------------------------------------------------------------------------
    def _position_loop_rate_per_s(self) -> float:
        """How fast [1/s] the position loop closes an error: the motor's free speed per tick
        of error at the P gain's PWM (``KPP / 885`` of full PWM per tick)."""
        kpp = self.get("Position_P_Gain") / 128.0
        return self.model.no_load_speed_rad_s * self._ticks_per_rad * kpp / PWM_FULL

    def _max_speed_tick_s(self) -> float:
        """Profile speed limit [ticks/s]: profile velocity, velocity limit and speed under load."""
        load_ratio = min(1.0, abs(self.load_torque_nm) / self.model.stall_torque_nm)
        free = self.model.no_load_speed_rad_s * (1.0 - load_ratio) * self._ticks_per_rad
        limit = self.get("Velocity_Limit") * RAD_S_PER_VELOCITY_UNIT * self._ticks_per_rad
        speed = min(free, limit) if limit > 0 else free
        profile = self.get("Profile_Velocity")
        if profile > 0:
            speed = min(speed, profile * RAD_S_PER_VELOCITY_UNIT * self._ticks_per_rad)
        return speed

    def step(self, dt_s: float, load_torque_nm: float) -> None:
        """Advance the motor by ``dt_s`` [s] under an external horn load ``load_torque_nm``."""
        self._clock_s += dt_s
        self.load_torque_nm = load_torque_nm
        self._step_watchdog(dt_s)
        if not self.torque_enabled:
            self._step_backdrive(dt_s)
            self.current_a = 0.0
        else:
            self._step_motion(dt_s)
            self._step_integral(dt_s)
        self._step_faults(dt_s)

    def _step_watchdog(self, dt_s: float) -> None:
        self._since_instruction_s += dt_s
        units = self.get("Bus_Watchdog")
        if units > 0 and self._since_instruction_s > units * 0.020:
            self.set("Bus_Watchdog", -1)
            self.set("Goal_Position", round(self.position_tick))
            self.set("Goal_Velocity", 0)
            self.velocity_tick_s = 0.0

    def _step_backdrive(self, dt_s: float) -> None:
        """Torque off: an external load past the gear train's friction turns the horn."""
        self.deflection_tick = 0.0
        friction = BACKDRIVE_FRICTION * self.model.stall_torque_nm
        load = self.load_torque_nm
        if self.stalled or abs(load) <= friction:
            self.velocity_tick_s = 0.0
            return
        damping = BACKDRIVE_DAMPING * self.model.stall_torque_nm / self.model.no_load_speed_rad_s
        omega = (load - math.copysign(friction, load)) / damping
        self.velocity_tick_s = omega * self._ticks_per_rad
        self.position_tick += self.velocity_tick_s * dt_s

    def _step_motion(self, dt_s: float) -> None:
        mode = self.get("Operating_Mode")
        vmax = self._max_speed_tick_s()
        accel_units = self.get("Profile_Acceleration")
        accel = (
            accel_units * RAD_S2_PER_ACCELERATION_UNIT * self._ticks_per_rad
            if accel_units > 0
            else math.inf
        )
        if mode in (3, 4, 5):
            error = self.get("Goal_Position") - self.position_tick
            brake = math.sqrt(2.0 * accel * abs(error)) if accel != math.inf else math.inf
            # the P loop asks a PWM of KPP x error (885 = full), and the motor runs at that
            # fraction of its free speed: it follows a moving goal with a lag of PWM_FULL /
            # (KPP x free speed in ticks/s), ~70 ms for an XM540 at the factory P gain
            follow = abs(error) * self._position_loop_rate_per_s()
            target = math.copysign(min(vmax, brake, follow, abs(error) / dt_s), error)
        elif mode == 1:
            error = 0.0
            goal = self.get("Goal_Velocity") * RAD_S_PER_VELOCITY_UNIT * self._ticks_per_rad
            target = max(-vmax, min(vmax, goal))
        else:  # current / PWM modes: the load model decides; the horn holds still here
            error = 0.0
            target = 0.0
        dv = target - self.velocity_tick_s
        if accel != math.inf:
            dv = max(-accel * dt_s, min(accel * dt_s, dv))
        limit_a = self.get("Current_Limit") * CURRENT_UNIT_A
        if self.stalled:
            self.velocity_tick_s = 0.0
            pushing = abs(error) > 1.0 or abs(target) > 0.0
            ramp = self.model.stall_current_a / STALL_RAMP_S * dt_s
            self._stall_current_a = min(limit_a, self._stall_current_a + ramp) if pushing else 0.0
            direction = math.copysign(1.0, error if error else target)
        else:
            self.velocity_tick_s += dv
            new = self.position_tick + self.velocity_tick_s * dt_s
            goal = float(self.get("Goal_Position"))
            if mode in (3, 4, 5) and abs(goal - new) < 0.5 and abs(self.velocity_tick_s) <= max(
                abs(dv), accel * dt_s if accel != math.inf else math.inf
            ):
                new, self.velocity_tick_s = goal, 0.0  # arrived: settle instead of limit-cycling
            if mode == 3:
                lo, hi = self.get("Min_Position_Limit"), self.get("Max_Position_Limit")
                new = max(float(lo), min(float(hi), new))
            self.position_tick = new
            self._stall_current_a = 0.0
            direction = 0.0
        if mode == 0:
            current = self.get("Goal_Current") * CURRENT_UNIT_A
        else:
            current = -self.load_torque_nm / self._kt + direction * self._stall_current_a
        self.current_a = max(-limit_a, min(limit_a, current))

    def _step_faults(self, dt_s: float) -> None:
        stall_a = self.model.stall_current_a
        heating = STALL_RISE_C * (self.current_a / stall_a) ** 2
        self.temperature_c += (heating - (self.temperature_c - AMBIENT_C)) * dt_s / THERMAL_TAU_S
        volts_10 = self.input_voltage_v * 10
        if not self.get("Min_Voltage_Limit") <= volts_10 <= self.get("Max_Voltage_Limit"):
            if not self.hardware_error & INPUT_VOLTAGE_BIT:
                self.latch_fault(INPUT_VOLTAGE_BIT)
        if not self.torque_enabled:
            self._overload_s = 0.0
            return
        if abs(self.current_a) >= self.overload_fraction * stall_a:
            self._overload_s += dt_s
            if self._overload_s >= self.overload_time_s:
                self.latch_fault(OVERLOAD_BIT)
                self.current_a = 0.0
        else:
            self._overload_s = 0.0
        if self.temperature_c > self.get("Temperature_Limit"):
            self.latch_fault(OVERHEAT_BIT)
            self.current_a = 0.0

    @property
    def horn_position_rad(self) -> float:
        """The spring's rest [rad, 0 at tick 2048]: where the horn would be unloaded (the
        goal-following position, shifted by the integral action)."""
        return (self.position_tick + self.integral_tick - 2048.0) * RAD_PER_TICK

    @property
    def present_horn_rad(self) -> float:
        """Present horn angle [rad, 0 at tick 2048]: the spring's rest plus its deflection."""
        return (self.position_tick + self.integral_tick + self.deflection_tick - 2048.0) \
            * RAD_PER_TICK

    def _step_integral(self, dt_s: float) -> None:
        """Position I Gain: the integrator winds the rest against the deflection, so with
        I > 0 a steady load's deflection decays at KPI x 1000 / KPP per second (the loop runs
        at 1 kHz; KPI = I / 65536, KPP = P / 128). The factory I gain is 0: no integral."""
        gain_i = self.get("Position_I_Gain")
        gain_p = self.get("Position_P_Gain")
        if gain_i <= 0 or gain_p <= 0 or self.get("Operating_Mode") not in (3, 4, 5):
            return
        if abs(self.deflection_tick) < 0.5:
            return  # within half a tick: the encoder cannot tell, the integrator rests
        rate = (gain_i / 65536.0) * 1000.0 / (gain_p / 128.0)
        self.integral_tick -= min(1.0, rate * dt_s) * self.deflection_tick
