"""``DynamixelBus``: the one object that owns the port and talks Protocol 2.0 through dynamixel-sdk.

Callers name joints and registers; the bus finds IDs and addresses in ``_tables`` and converts to
SI through each joint's ``MotorSpec``. Every exchange retries ``retries`` times (each failed try
logged at debug level) and raises once. Not thread-safe, like the SDK: give it one thread
(``BusThread``) once the robot runs.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, overload

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler

from robot.bus._errors import (
    BusError,
    CommunicationError,
    InstructionError,
    ModelMismatchError,
    ServoFault,
)
from robot.bus._motor import MotorSpec
from robot.bus._port import LowLatencyPortHandler, usb_latency_timer_ms
from robot.bus._recovery import reboot_and_restore
from robot.bus._tables import (
    ALERT_BIT,
    OPERATING_MODES,
    ModelTable,
    Register,
    RegisterBlock,
    block_span,
    model_table,
)
from robot.bus._units import decode_bytes, encode_bytes, raw_to_si, si_to_raw
from robot.errors import UnknownNameError

logger = logging.getLogger(__name__)

SUPPORTED_BAUDRATES = (57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)


@dataclass(frozen=True)
class SyncReadResult:
    """A sync read that does not raise on servo alerts: values plus the joints that alerted."""

    values: dict[str, dict[str, float]]
    alerts: frozenset[str]


class DynamixelBus:
    """Named joints on one Dynamixel chain, SI units at the boundary.

    Parameters
    ----------
    port : device path (``/dev/ttyUSB0``, or the pty an ``EmulatedChain`` returns).
    baudrate : bit/s, one of ``SUPPORTED_BAUDRATES``.
    motors : ``{joint name: MotorSpec}``.
    latency_timer_ms : the USB adapter's latency timer [ms] (set it to 1 on the U2D2 too).
    watchdog_s : Bus Watchdog written at connect [s, 20 ms steps]; 0 leaves it off.
    """

    def __init__(
        self,
        port: str,
        baudrate: int,
        motors: Mapping[str, MotorSpec],
        *,
        latency_timer_ms: float = 1.0,
        watchdog_s: float = 0.0,
    ) -> None:
        if baudrate not in SUPPORTED_BAUDRATES:
            raise ValueError(
                f"baudrate {baudrate} not supported; choose from {SUPPORTED_BAUDRATES}"
            )
        if not motors:
            raise ValueError("motors is empty: a bus needs at least one motor")
        ids: dict[int, str] = {}
        tables: dict[str, ModelTable] = {}
        for name, motor in motors.items():
            if motor.id in ids:
                raise ValueError(f"{name} and {ids[motor.id]} share Dynamixel ID {motor.id}")
            ids[motor.id] = name
            try:
                tables[name] = model_table(motor.model)
            except KeyError as exc:
                raise ValueError(f"{name}: {exc.args[0]}") from None
        if not 0 <= watchdog_s <= 127 * 0.020:
            raise ValueError(f"watchdog_s must be in 0..2.54 s, got {watchdog_s}")
        self.port_name = port
        self.baudrate = baudrate
        self.motors: dict[str, MotorSpec] = dict(motors)
        self.latency_timer_ms = latency_timer_ms
        self.watchdog_s = watchdog_s
        self._tables = tables
        self._names_by_id = ids
        self._port = LowLatencyPortHandler(port, latency_timer_ms)
        self._packet = PacketHandler(2.0)
        self._readers: dict[tuple[int, int, tuple[int, ...]], Any] = {}
        self._writers: dict[tuple[int, int], Any] = {}
        # The control tables never change after construction, so a block's span and each
        # motor's decode plan are worked out once, not 20 times per 5 ms cycle.
        self._spans: dict[tuple[RegisterBlock, tuple[str, ...]], tuple[int, int, list[str]]] = {}
        self._decoders: dict[tuple[str, int, tuple[str, ...]], list[tuple[str, Register, int]]] = {}
        self._connected = False

    # ---- lifecycle -----------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        """Whether ``connect()`` succeeded and ``disconnect()`` has not been called."""
        return self._connected

    def connect(self, *, retries: int = 2) -> None:
        """Open the port, ping every motor and check its model, set return delay 0 and watchdog.

        Raises ``ModelMismatchError`` listing every missing or wrong ID (the port is closed
        again). Return Delay Time is EEPROM: it is set only on servos whose torque is off, so
        connecting never makes a holding joint let go.
        """
        if self._connected:
            return
        try:
            opened = self._port.openPort()
        except Exception as exc:  # pyserial raises SerialException/OSError subclasses
            raise BusError(f"cannot open {self.port_name}: {exc}") from exc
        if not opened or not self._port.setBaudRate(self.baudrate):
            raise BusError(f"cannot open {self.port_name} at {self.baudrate} bit/s")
        adapter_ms = usb_latency_timer_ms(self.port_name)
        if adapter_ms is not None and adapter_ms > self.latency_timer_ms:
            logger.warning(
                "%s: the USB adapter's latency timer is %d ms (packet timeouts assume %g ms); "
                "set it: echo 1 > /sys/bus/usb-serial/devices/%s/latency_timer",
                self.port_name, adapter_ms, self.latency_timer_ms,
                os.path.basename(os.path.realpath(self.port_name)),
            )
        self._connected = True
        try:
            self._check_models(retries)
            self._configure(retries)
        except BaseException:
            self.disconnect()
            raise
        logger.info("bus on %s: %d motors", self.port_name, len(self.motors))

    def _check_models(self, retries: int) -> None:
        missing: dict[str, int] = {}
        mismatched: dict[str, tuple[int, int]] = {}
        for name, motor in self.motors.items():
            try:
                number = self.ping(name, retries=retries)
            except CommunicationError:
                missing[name] = motor.id
                continue
            expected = self._tables[name].model_number
            if number != expected:
                mismatched[name] = (expected, number)
        if missing or mismatched:
            raise ModelMismatchError(missing, mismatched)

    def _configure(self, retries: int) -> None:
        for name in self.motors:
            if self.read_raw("Return_Delay_Time", name, retries=retries, raise_on_fault=False):
                if self.read_raw("Torque_Enable", name, retries=retries, raise_on_fault=False):
                    logger.warning("%s: torque on, Return Delay Time left as it is", name)
                else:
                    self.write_raw("Return_Delay_Time", name, 0, retries=retries)
            if self.read_raw("Bus_Watchdog", name, retries=retries, raise_on_fault=False) < 0:
                self.write_raw("Bus_Watchdog", name, 0, retries=retries)  # clear a tripped one
        if self.watchdog_s > 0:
            self.set_watchdog(self.watchdog_s, retries=retries)

    def disconnect(self) -> None:
        """Close the port. Torque is left as it is: the robot keeps holding."""
        if self._port.is_open:
            self._port.closePort()
        self._connected = False
        self._readers.clear()
        self._writers.clear()

    def __enter__(self) -> DynamixelBus:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    # ---- lookup --------------------------------------------------------------------------
    def _require_connected(self) -> None:
        if not self._connected:
            raise BusError(f"bus on {self.port_name} is not connected; call connect() first")

    def motor(self, name: str) -> MotorSpec:
        """The ``MotorSpec`` of ``name``; a KeyError listing the motors otherwise."""
        return self._motor(name)

    def model(self, name: str) -> ModelTable:
        """The control table / motor figures of ``name``'s servo model."""
        self._motor(name)
        return self._tables[name]

    def joint_torque_nm(self, name: str, current_a: float) -> float:
        """Joint torque [N·m] from a (joint-signed) current [A]: current x Kt x reduction x
        efficiency, with Kt = stall torque / stall current at 12 V (linear, an estimate)."""
        motor = self._motor(name)
        kt = self._tables[name].torque_constant_nm_per_a
        return current_a * kt * motor.reduction * motor.efficiency

    def _motor(self, name: str) -> MotorSpec:
        try:
            return self.motors[name]
        except KeyError:
            valid = ", ".join(self.motors)
            raise UnknownNameError(f"no motor {name!r} on this bus; motors: {valid}") from None

    def register(self, register: str, name: str) -> Register:
        """The ``Register`` called ``register`` in ``name``'s model (UnknownNameError listing
        the registers otherwise)."""
        self._motor(name)
        try:
            return self._tables[name].register(register)
        except KeyError as exc:
            raise UnknownNameError(exc.args[0]) from None

    def _names(self, names: Iterable[str] | None) -> list[str]:
        chosen = list(self.motors) if names is None else list(names)
        for n in chosen:
            self._motor(n)
        if not chosen:
            raise ValueError("no motor names given")
        return chosen

    def _span(self, item: str | RegisterBlock, names: list[str]) -> tuple[int, int, list[str]]:
        """(address, length, register names) shared by every model in ``names``."""
        block = item if isinstance(item, RegisterBlock) else RegisterBlock(item, (item,))
        key = (block, tuple(names))
        known = self._spans.get(key)
        if known is not None:
            return known
        spans = {block_span(self._tables[n], block) for n in names}
        if len(spans) != 1:
            raise BusError(f"{block.name} sits at different addresses across these models: {spans}")
        address, length = spans.pop()
        self._spans[key] = (address, length, list(block.registers))
        return self._spans[key]

    # ---- single-motor exchanges ----------------------------------------------------------
    def _check_status(self, name: str, what: str, error: int) -> None:
        if error & 0x7F:
            raise InstructionError(name, what, error)

    def _fault(self, name: str) -> ServoFault:
        status = self.read_raw("Hardware_Error_Status", name, raise_on_fault=False)
        return ServoFault(name, status)

    def _resync(self) -> None:
        """After a failed exchange, let the late rest of its reply drain before the next one."""
        dropped = self._port.drain_line()
        if dropped:
            logger.debug("discarded %d late bytes after a failed exchange", dropped)

    def ping(self, name: str, *, retries: int = 2) -> int:
        """Model number of ``name`` (CommunicationError if it never answers)."""
        self._require_connected()
        motor = self._motor(name)
        reason = ""
        for attempt in range(retries + 1):
            number, result, _error = self._packet.ping(self._port, motor.id)
            if result == COMM_SUCCESS:
                return int(number)
            reason = self._packet.getTxRxResult(result)
            logger.debug("ping %s try %d: %s", name, attempt + 1, reason)
            self._resync()
        raise CommunicationError("ping", [name], reason, retries + 1)

    def read_raw(
        self, register: str, name: str, *, retries: int = 2, raise_on_fault: bool = True
    ) -> int:
        """Raw integer value of one register of ``name``."""
        self._require_connected()
        reg = self.register(register, name)
        motor = self._motor(name)
        reason = ""
        for attempt in range(retries + 1):
            data, result, error = self._packet.readTxRx(self._port, motor.id, reg.address, reg.size)
            if result == COMM_SUCCESS:
                self._check_status(name, f"read {register}", error)
                if error & ALERT_BIT and raise_on_fault:
                    raise self._fault(name)
                return decode_bytes(reg, data)
            reason = self._packet.getTxRxResult(result)
            logger.debug("read %s of %s try %d: %s", register, name, attempt + 1, reason)
            self._resync()
        raise CommunicationError(f"read {register}", [name], reason, retries + 1)

    def read(
        self, register: str, name: str, *, retries: int = 2, raise_on_fault: bool = True
    ) -> float:
        """One register of ``name`` in SI units (rad, rad/s, A, V, °C, s)."""
        reg = self.register(register, name)
        raw = self.read_raw(register, name, retries=retries, raise_on_fault=raise_on_fault)
        return raw_to_si(reg, raw, self._motor(name))

    def write_raw(self, register: str, name: str, raw: int, *, retries: int = 2) -> None:
        """Write a raw integer; InstructionError if the servo refuses (access, limit, range)."""
        self._require_connected()
        reg = self.register(register, name)
        if not reg.writable:
            raise BusError(f"{register} is read-only")
        if not reg.minimum <= raw <= reg.maximum:
            raise ValueError(f"{register}: raw {raw} outside {reg.minimum}..{reg.maximum}")
        motor = self._motor(name)
        data = encode_bytes(reg, raw)
        reason = ""
        for attempt in range(retries + 1):
            result, error = self._packet.writeTxRx(
                self._port, motor.id, reg.address, reg.size, data
            )
            if result == COMM_SUCCESS:
                self._check_status(name, f"write {register}={raw}", error)
                return
            reason = self._packet.getTxRxResult(result)
            logger.debug("write %s of %s try %d: %s", register, name, attempt + 1, reason)
            self._resync()
        raise CommunicationError(f"write {register}", [name], reason, retries + 1)

    def write(self, register: str, name: str, value: float, *, retries: int = 2) -> None:
        """Write an SI value (ValueError before anything is sent if it is out of range)."""
        reg = self.register(register, name)
        self.write_raw(register, name, si_to_raw(reg, value, self._motor(name)), retries=retries)

    # ---- group exchanges -----------------------------------------------------------------
    @overload
    def sync_read(
        self, register: str, names: Iterable[str] | None = None, *, retries: int = 2
    ) -> dict[str, float]: ...

    @overload
    def sync_read(
        self, register: RegisterBlock, names: Iterable[str] | None = None, *, retries: int = 2
    ) -> dict[str, dict[str, float]]: ...

    def sync_read(
        self, register: str | RegisterBlock, names: Iterable[str] | None = None, *, retries: int = 2
    ) -> dict[str, float] | dict[str, dict[str, float]]:
        """One GroupSyncRead of a register (-> ``{joint: value}``) or a contiguous block
        (-> ``{joint: {register: value}}``), SI units. A servo alert raises ``ServoFault``."""
        result = self.sync_read_with_alerts(register, names, retries=retries)
        if result.alerts:
            raise self._fault(sorted(result.alerts)[0])
        if isinstance(register, RegisterBlock):
            return result.values
        return {n: regs[register] for n, regs in result.values.items()}

    def sync_read_with_alerts(
        self, item: str | RegisterBlock, names: Iterable[str] | None = None, *, retries: int = 2
    ) -> SyncReadResult:
        """Like ``sync_read`` of a block, but report alerting joints instead of raising."""
        self._require_connected()
        chosen = self._names(names)
        address, length, registers = self._span(item, chosen)
        ids = tuple(self.motors[n].id for n in chosen)
        key = (address, length, ids)
        reader = self._readers.get(key)
        if reader is None:
            reader = GroupSyncRead(self._port, self._packet, address, length)
            for i in ids:
                reader.addParam(i)
            self._readers[key] = reader
        reason = ""
        for attempt in range(retries + 1):
            raw, alerts, failed, reason = self._sync_read_once(reader, address, length, chosen)
            if failed is None:
                values = {
                    n: self._decode_span(n, address, registers, raw[n]) for n in chosen
                }
                return SyncReadResult(values, frozenset(alerts))
            logger.debug(
                "sync read %s try %d: %s at %s", registers[0], attempt + 1, reason, failed
            )
            self._resync()
        what = f"sync read {registers[0]}" + ("" if len(registers) == 1 else f"..{registers[-1]}")
        raise CommunicationError(what, [failed or "?"], reason, retries + 1)

    def _sync_read_once(
        self, reader: Any, address: int, length: int, names: list[str]
    ) -> tuple[dict[str, list[int]], set[str], str | None, str]:
        """One try: send the sync read, collect each status packet with its error byte."""
        result = reader.txPacket()
        if result != COMM_SUCCESS:
            return {}, set(), names[0], self._packet.getTxRxResult(result)
        raw: dict[str, list[int]] = {}
        alerts: set[str] = set()
        for name in names:
            motor_id = self.motors[name].id
            data, result, error = self._packet.readRx(self._port, motor_id, length)
            if result != COMM_SUCCESS:
                return {}, set(), name, self._packet.getTxRxResult(result)
            if error & 0x7F:
                raise InstructionError(name, f"sync read at {address}", error)
            if error & ALERT_BIT:
                alerts.add(name)
            raw[name] = list(data)
        return raw, alerts, None, ""

    def _decode_span(
        self, name: str, address: int, registers: list[str], data: list[int]
    ) -> dict[str, float]:
        key = (name, address, tuple(registers))
        plan = self._decoders.get(key)
        if plan is None:
            table = self._tables[name]
            plan = [(r, table.register(r), table.register(r).address - address) for r in registers]
            self._decoders[key] = plan
        motor = self.motors[name]
        raw = bytes(data)
        return {
            r: raw_to_si(reg, int.from_bytes(raw[o : o + reg.size], "little", signed=reg.signed),
                         motor)
            for r, reg, o in plan
        }

    @overload
    def sync_write(
        self, register: str, values: Mapping[str, float], *, retries: int = 2
    ) -> None: ...

    @overload
    def sync_write(
        self,
        register: RegisterBlock,
        values: Mapping[str, Mapping[str, float]],
        *,
        retries: int = 2,
    ) -> None: ...

    def sync_write(
        self,
        register: str | RegisterBlock,
        values: Mapping[str, float] | Mapping[str, Mapping[str, float]],
        *,
        retries: int = 2,
    ) -> None:
        """One GroupSyncWrite of a register (``{joint: value}``) or a block
        (``{joint: {register: value}}``), SI units. Every value is converted and range-checked
        before anything is sent. Sync writes get no status packet: a refusal is silent."""
        self._require_connected()
        names = self._names(values.keys())
        address, length, registers = self._span(register, names)
        payload: dict[int, list[int]] = {}
        for n in names:
            item = values[n]
            per_reg = item if isinstance(item, Mapping) else {registers[0]: float(item)}
            if set(per_reg) != set(registers):
                raise ValueError(f"{n}: expected values for {registers}, got {sorted(per_reg)}")
            data: list[int] = []
            for r in registers:
                reg = self._tables[n].register(r)
                if not reg.writable:
                    raise BusError(f"{r} is read-only")
                data += encode_bytes(reg, si_to_raw(reg, per_reg[r], self.motors[n]))
            payload[self.motors[n].id] = data
        key = (address, length)
        writer = self._writers.get(key)
        if writer is None:
            writer = GroupSyncWrite(self._port, self._packet, address, length)
            self._writers[key] = writer
        writer.clearParam()
        for motor_id, data in payload.items():
            writer.addParam(motor_id, data)
        reason = ""
        for attempt in range(retries + 1):
            result = writer.txPacket()
            if result == COMM_SUCCESS:
                return
            reason = self._packet.getTxRxResult(result)
            logger.debug("sync write %s try %d: %s", registers[0], attempt + 1, reason)
        raise CommunicationError(f"sync write {registers[0]}", names, reason, retries + 1)

    # ---- torque, modes, limits, watchdog -------------------------------------------------
    def torque_enable(self, names: Iterable[str] | None = None, *, retries: int = 2) -> None:
        """Torque on, one confirmed write per motor (a faulted servo refuses: InstructionError)."""
        for n in self._names(names):
            self.write_raw("Torque_Enable", n, 1, retries=retries)

    def torque_disable(self, names: Iterable[str] | None = None, *, retries: int = 2) -> None:
        """Torque off, one confirmed write per motor. Deliberate: a limb without torque sags."""
        for n in self._names(names):
            self.write_raw("Torque_Enable", n, 0, retries=retries)

    @contextmanager
    def torque_disabled(
        self, names: Iterable[str] | None = None, *, retries: int = 2
    ) -> Iterator[None]:
        """Torque off for an EEPROM write, then back on for the motors that had it on."""
        chosen = self._names(names)
        was_on = [
            n for n in chosen
            if self.read_raw("Torque_Enable", n, retries=retries, raise_on_fault=False)
        ]
        if was_on:
            self.torque_disable(was_on, retries=retries)
        try:
            yield
        finally:
            if was_on:
                self.torque_enable(was_on, retries=retries)

    def set_operating_mode(self, name: str, mode: str, *, retries: int = 2) -> None:
        """Operating mode by name (``position``, ``extended_position``, ``velocity``, ...).
        EEPROM: torque must be off (InstructionError otherwise)."""
        if mode not in OPERATING_MODES:
            valid = ", ".join(OPERATING_MODES)
            raise ValueError(f"unknown operating mode {mode!r}; valid: {valid}")
        self.write_raw("Operating_Mode", name, OPERATING_MODES[mode], retries=retries)

    def set_joint_limits(
        self, name: str, lower_rad: float, upper_rad: float, *, retries: int = 2
    ) -> None:
        """Joint position limits [rad] (the horn's min/max swap when ``sign = -1``). EEPROM."""
        if not lower_rad < upper_rad:
            raise ValueError(f"{name}: lower limit {lower_rad} must be below upper {upper_rad}")
        motor = self._motor(name)
        lo_reg = self.register("Min_Position_Limit", name)
        hi_reg = self.register("Max_Position_Limit", name)
        a = si_to_raw(lo_reg, lower_rad, motor)
        b = si_to_raw(hi_reg, upper_rad, motor)
        lo, hi = min(a, b), max(a, b)
        self.write_raw("Min_Position_Limit", name, lo, retries=retries)
        self.write_raw("Max_Position_Limit", name, hi, retries=retries)

    def joint_limits(self, name: str, *, retries: int = 2) -> tuple[float, float]:
        """(lower, upper) joint position limits [rad]."""
        a = self.read("Min_Position_Limit", name, retries=retries, raise_on_fault=False)
        b = self.read("Max_Position_Limit", name, retries=retries, raise_on_fault=False)
        return min(a, b), max(a, b)

    def set_watchdog(
        self, seconds: float, names: Iterable[str] | None = None, *, retries: int = 2
    ) -> None:
        """Bus Watchdog [s, 20 ms steps; 0 = off]: a servo that hears nothing for that long stops.
        A tripped watchdog (reads -1) is cleared first."""
        for n in self._names(names):
            reg = self.register("Bus_Watchdog", n)
            raw = si_to_raw(reg, seconds, self._motor(n))
            if self.read_raw("Bus_Watchdog", n, retries=retries, raise_on_fault=False) != 0:
                self.write_raw("Bus_Watchdog", n, 0, retries=retries)
            if raw:
                self.write_raw("Bus_Watchdog", n, raw, retries=retries)

    def hardware_error_status(self, name: str, *, retries: int = 2) -> int:
        """Hardware Error Status of ``name`` (0 = healthy; see ``decode_hardware_error``)."""
        return self.read_raw("Hardware_Error_Status", name, retries=retries, raise_on_fault=False)

    # ---- reboot --------------------------------------------------------------------------
    def reboot(
        self, name: str, *, torque_on: bool = True, retries: int = 2, timeout_s: float = 2.0
    ) -> None:
        """Reboot ``name`` (clears a fault) and put back what a reboot loses before torque
        returns: see ``robot.bus._recovery.reboot_and_restore``."""
        reboot_and_restore(self, name, torque_on=torque_on, retries=retries, timeout_s=timeout_s)

    def send_reboot(self, name: str, *, retries: int = 2, timeout_s: float = 2.0) -> None:
        """Only the REBOOT instruction, then wait until ``name`` answers pings again. It comes
        back with torque off, RAM at factory values and the goal at its present position."""
        self._require_connected()
        motor = self._motor(name)
        reason = ""
        for attempt in range(retries + 1):
            result, error = self._packet.reboot(self._port, motor.id)
            if result == COMM_SUCCESS:
                self._check_status(name, "reboot", error)
                break
            reason = self._packet.getTxRxResult(result)
            logger.debug("reboot %s try %d: %s", name, attempt + 1, reason)
        else:
            raise CommunicationError("reboot", [name], reason, retries + 1)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.ping(name, retries=0)
                return
            except CommunicationError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.02)
