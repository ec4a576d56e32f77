"""An emulated Dynamixel daisy chain behind a pseudo-terminal, driven by the real dynamixel-sdk.

``start()`` opens a pty in raw mode and returns the slave device path; ``PortHandler`` opens it
exactly as it opens a U2D2. One thread reads instruction packets from the master side and
answers them; another advances the servos' physics by the elapsed time (sub-steps of at most
``max_step_s``, asking the load model once per wake-up, at most ``max_physics_per_wake_s`` of
simulated time per wake-up: on a busy host the simulated time lags, reported by
``sim_lag_s()``, instead of a reply waiting on the physics).
Nothing sleeps to imitate the wire: the simulated wire time of every exchange (bits / baud +
return delays) is recorded instead.
"""

from __future__ import annotations

import logging
import math
import os
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from robot.bus._motor import MotorSpec
from robot.bus._tables import RAD_PER_TICK, model_table
from robot.sim._load_model import CompliantLoadModel, LoadModel
from robot.sim._protocol2 import (
    BROADCAST_ID,
    BULK_READ,
    ERR_CRC,
    ERR_DATA_LENGTH,
    ERR_DATA_RANGE,
    ERR_INSTRUCTION,
    PING,
    READ,
    REBOOT,
    SYNC_READ,
    SYNC_WRITE,
    WRITE,
    Instruction,
    PacketParser,
    build_status,
)
from robot.sim._servo import OVERLOAD_BIT, EmulatedServo

logger = logging.getLogger(__name__)

BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop
_MAX_SUBSTEPS = 10  # per physics wake-up: a late wake-up takes coarser steps, not more of them


@dataclass(frozen=True)
class Exchange:
    """One instruction and its replies as they would cross a real wire."""

    instruction: int
    bytes_out: int  # instruction packet, host -> servos
    bytes_in: int  # status packets, servos -> host
    return_delay_s: float  # sum of the replying servos' Return Delay Time

    def wire_time_s(self, baudrate: int) -> float:
        """Seconds on a wire at ``baudrate``: (bytes out + in) * 10 bits / baud + return delays."""
        return (self.bytes_out + self.bytes_in) * BITS_PER_BYTE / baudrate + self.return_delay_s


class EmulatedChain:
    """A chain of emulated servos on a pty (Protocol 2.0).

    Parameters
    ----------
    servos : ``{id: model name}`` or a sequence of ``MotorSpec`` (or a ``{name: MotorSpec}`` dict).
    load_model : asked each physics sub-step for the external horn torques; None = no load.
    baudrate : the wire speed the recorded wire times assume [bit/s].
    overload_fraction, overload_time_s : a servo whose |current| stays above this fraction of its
        stall current for this long [s] latches an overload and cuts torque.
    max_step_s : longest physics sub-step [s].
    max_physics_per_wake_s : most simulated time one wake-up of the thread integrates [s]; the
        rest waits as lag (``sim_lag_s()``), so a loaded host slows the simulation instead of
        keeping replies waiting.
    max_lag_s : largest lag kept [s]; beyond it simulated time is dropped (``physics_stats()``).
    """

    def __init__(
        self,
        servos: Mapping[int, str] | Sequence[MotorSpec] | Mapping[str, MotorSpec],
        load_model: LoadModel | None = None,
        *,
        baudrate: int = 4_000_000,
        overload_fraction: float = 0.9,
        overload_time_s: float = 0.5,
        max_step_s: float = 0.002,
        initial_positions_tick: Mapping[int, float] | None = None,
        max_physics_per_wake_s: float = 0.1,
        max_lag_s: float = 1.0,
    ) -> None:
        models = self._normalise(servos)
        if not models:
            raise ValueError("EmulatedChain needs at least one servo")
        if baudrate <= 0:
            raise ValueError(f"baudrate must be > 0, got {baudrate}")
        if max_step_s <= 0:
            raise ValueError(f"max_step_s must be > 0, got {max_step_s}")
        if max_physics_per_wake_s < max_step_s or max_lag_s < 0:
            raise ValueError("max_physics_per_wake_s must be >= max_step_s and max_lag_s >= 0")
        start = initial_positions_tick or {}
        self.servos: dict[int, EmulatedServo] = {
            sid: EmulatedServo(
                sid,
                model_table(model),
                overload_fraction=overload_fraction,
                overload_time_s=overload_time_s,
                initial_position_tick=start.get(sid, 2048.0),
            )
            for sid, model in sorted(models.items())
        }
        self.load_model = load_model
        self.baudrate = baudrate
        self.max_step_s = max_step_s
        self._lock = threading.RLock()
        self._parser = PacketParser()
        self._drop = 0
        self._corrupt = 0
        self._drop_by_id: dict[int, int] = {}
        self._corrupt_by_id: dict[int, int] = {}
        self._exchanges: deque[Exchange] = deque(maxlen=100_000)
        self._master: int | None = None
        self._slave: int | None = None
        self._wake_r: int | None = None
        self._wake_w: int | None = None
        self._thread: threading.Thread | None = None
        self._physics_thread: threading.Thread | None = None
        self._running = False
        self._last_physics = time.monotonic()
        self.max_physics_per_wake_s = max_physics_per_wake_s
        self.max_lag_s = max_lag_s
        self._lag_s = 0.0
        self.sim_time_s = 0.0
        self.dropped_s = 0.0
        self.physics_wakes = 0
        self.physics_seconds = 0.0
        self.max_physics_wake_s = 0.0
        self.device_path = ""

    @staticmethod
    def _normalise(
        servos: Mapping[int, str] | Sequence[MotorSpec] | Mapping[str, MotorSpec],
    ) -> dict[int, str]:
        out: dict[int, str] = {}
        items = list(servos.items()) if isinstance(servos, Mapping) else list(enumerate(servos))
        for key, value in items:
            if isinstance(value, MotorSpec):
                sid, model = value.id, value.model
            elif isinstance(key, int) and isinstance(value, str):
                sid, model = key, value
            else:
                raise TypeError(
                    f"servos: expected id -> model or MotorSpec, got {key!r}: {value!r}"
                )
            model_table(model)  # KeyError listing the known models
            if not 0 <= sid <= 252:
                raise ValueError(f"servo id must be in 0..252, got {sid}")
            if sid in out:
                raise ValueError(f"servo id {sid} listed twice")
            out[sid] = model
        return out

    # ---- lifecycle -----------------------------------------------------------------------
    def start(self) -> str:
        """Open the pty, start the emulator thread; return the slave device path."""
        if self._running:
            return self.device_path
        master, slave = os.openpty()
        tty.setraw(slave)
        tty.setraw(master)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._wake_r, self._wake_w = os.pipe()
        self.device_path = os.ttyname(slave)
        self._running = True
        self._last_physics = time.monotonic()
        self._thread = threading.Thread(target=self._serve, name="emulated-chain", daemon=True)
        self._thread.start()
        self._physics_thread = threading.Thread(target=self._physics_loop,
                                                name="emulated-physics", daemon=True)
        self._physics_thread.start()
        logger.info("emulated chain of %d servos on %s", len(self.servos), self.device_path)
        return self.device_path

    def stop(self) -> None:
        """Stop the thread and close the pty (idempotent)."""
        if not self._running:
            return
        self._running = False
        if self._wake_w is not None:
            os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._physics_thread is not None:
            self._physics_thread.join(timeout=2.0)
            self._physics_thread = None
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = self._wake_r = self._wake_w = None
        self._thread = None

    def __enter__(self) -> EmulatedChain:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- fault injection (thread-safe) ---------------------------------------------------
    def drop_replies(self, n: int, servo_id: int | None = None) -> None:
        """Swallow the next ``n`` status packets (of ``servo_id`` only, if given)."""
        with self._lock:
            if servo_id is None:
                self._drop += int(n)
            else:
                self._servo(servo_id)
                self._drop_by_id[servo_id] = self._drop_by_id.get(servo_id, 0) + int(n)

    def corrupt_replies(self, n: int, servo_id: int | None = None) -> None:
        """Send the next ``n`` status packets (of ``servo_id`` only, if given) with a wrong CRC."""
        with self._lock:
            if servo_id is None:
                self._corrupt += int(n)
            else:
                self._servo(servo_id)
                self._corrupt_by_id[servo_id] = self._corrupt_by_id.get(servo_id, 0) + int(n)

    def inject_overload(self, servo_id: int) -> None:
        """Latch an overload on ``servo_id`` now: torque off, Hardware Error Status bit 5."""
        with self._lock:
            self._servo(servo_id).latch_fault(OVERLOAD_BIT)

    def stall(self, servo_id: int, stalled: bool = True) -> None:
        """Block (or free) the horn of ``servo_id``: it cannot move and its current rises."""
        with self._lock:
            self._servo(servo_id).stalled = stalled

    def set_input_voltage(self, volts: float, servo_id: int | None = None) -> None:
        """Supply voltage [V] at ``servo_id`` (all servos if None); outside the servo's voltage
        limits it latches the input-voltage error (torque stays on with the factory Shutdown)."""
        with self._lock:
            targets = self.servos.values() if servo_id is None else [self._servo(servo_id)]
            for servo in targets:
                servo.input_voltage_v = float(volts)

    def unplug(self, servo_id: int) -> None:
        """Disconnect ``servo_id``: it neither hears nor answers (its watchdog may trip)."""
        with self._lock:
            self._servo(servo_id).unplugged = True

    def replug(self, servo_id: int) -> None:
        """Reconnect an unplugged servo."""
        with self._lock:
            self._servo(servo_id).unplugged = False

    def _servo(self, servo_id: int) -> EmulatedServo:
        try:
            return self.servos[servo_id]
        except KeyError:
            ids = sorted(self.servos)
            raise KeyError(f"no servo {servo_id} on the chain; IDs: {ids}") from None

    # ---- inspection ----------------------------------------------------------------------
    def register(self, servo_id: int, name: str) -> int:
        """Raw value of a register of ``servo_id`` (for tests and tools; refreshes Present_*)."""
        with self._lock:
            servo = self._servo(servo_id)
            servo.refresh_present()
            return servo.get(name)

    def horn_position_rad(self, servo_id: int) -> float:
        """Present horn angle of ``servo_id`` [rad, 0 at tick 2048]."""
        with self._lock:
            return self._servo(servo_id).horn_position_rad

    def exchanges(self) -> list[Exchange]:
        """Every exchange recorded since the last ``clear_exchanges()`` (bounded, newest last)."""
        with self._lock:
            return list(self._exchanges)

    def wire_times_s(self) -> list[float]:
        """Simulated wire time [s] of each recorded exchange at the chain's ``baudrate``."""
        return [e.wire_time_s(self.baudrate) for e in self.exchanges()]

    def clear_exchanges(self) -> None:
        """Forget the recorded exchanges."""
        with self._lock:
            self._exchanges.clear()

    # ---- the thread ----------------------------------------------------------------------
    def _serve(self) -> None:
        assert self._master is not None and self._wake_r is not None
        master, wake = self._master, self._wake_r
        while self._running:
            try:
                ready, _, _ = select.select([master, wake], [], [], 0.005)
            except (OSError, ValueError):
                break
            if wake in ready:
                break
            data = b""
            if master in ready:
                try:
                    data = os.read(master, 4096)
                except BlockingIOError:
                    data = b""
                except OSError:  # the slave side went away; keep serving
                    time.sleep(0.001)
            replies: list[bytes] = []
            with self._lock:
                for packet in self._parser.feed(data) if data else []:
                    try:
                        replies.append(self._handle(packet))
                    except Exception:
                        logger.exception("emulator failed on 0x%02X", packet.instruction)
            out = b"".join(replies)
            if out:
                self._write(master, out)

    def _physics_loop(self) -> None:
        """The physics' own thread: the serving thread only answers packets, so a slow world
        solve never keeps a reply waiting (beyond the interpreter's thread switch)."""
        pause = self.max_step_s
        while self._running:
            time.sleep(pause)
            started = time.thread_time()
            try:
                self._advance_physics()
            except Exception:  # a broken load model must not silence the whole chain
                logger.exception("physics step failed; servos keep their last state")
            # at most half the interpreter for the physics: the serving thread, the bus and
            # the control share its lock (a slow solve makes the next wake-up come later)
            pause = max(self.max_step_s, time.thread_time() - started)

    def _write(self, master: int, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(master, view)
                view = view[n:]
            except BlockingIOError:
                select.select([], [master], [], 0.01)
            except OSError:
                return

    def _advance_physics(self) -> None:
        """Advance the servos by the wall time since the last wake-up, at most
        ``max_physics_per_wake_s`` of simulated time per wake-up (the rest waits as lag; past
        ``max_lag_s`` the excess is dropped, the servos skip it, and it is counted). The load
        model is asked once per wake-up, outside the chain's lock; the servos then follow their
        goals under those loads in sub-steps of at most ``max_step_s``, more coarsely (at most
        ``_MAX_SUBSTEPS``) when the thread was late, so a busy host costs the same work per
        wake-up instead of a burst that keeps replies waiting."""
        with self._lock:
            now = time.monotonic()
            self._lag_s += max(0.0, now - self._last_physics)
            self._last_physics = now
            if self._lag_s > self.max_lag_s:
                self.dropped_s += self._lag_s - self.max_lag_s
                self._lag_s = self.max_lag_s
            budget = min(self._lag_s, self.max_physics_per_wake_s)
            if budget <= 1e-6:
                return
            self._lag_s -= budget
            servos = dict(self.servos)  # a snapshot; the world runs outside the lock
            motors = {i: s.horn_position_rad for i, s in servos.items()}
            enabled = {i: s.torque_enabled for i, s in servos.items()}
            stiffness = {i: s.horn_stiffness_nm_per_rad for i, s in servos.items()}
        started = time.thread_time()  # this thread's CPU time, not its waits for the GIL
        model = self.load_model
        loads: Mapping[int, float] = {}
        present: Mapping[int, float] = {}
        if isinstance(model, CompliantLoadModel):
            loads = model.horn_torques(motors, enabled, budget, stiffness_nm_per_rad=stiffness)
            present = model.present_horn_positions_rad()
        elif model is not None:
            loads = model.horn_torques(motors, enabled, budget)
        steps = max(1, min(_MAX_SUBSTEPS, math.ceil(budget / self.max_step_s - 1e-9)))
        dt = budget / steps
        with self._lock:
            for sid, horn in present.items():
                servo = servos.get(sid)
                if servo is not None and servo.torque_enabled:
                    servo.deflection_tick = (horn - motors[sid]) / RAD_PER_TICK
            for _ in range(steps):
                for sid, servo in servos.items():
                    servo.step(dt, float(loads.get(sid, 0.0)))
            self.sim_time_s += budget
            spent = time.thread_time() - started
            self.physics_wakes += 1
            self.physics_seconds += spent
            self.max_physics_wake_s = max(self.max_physics_wake_s, spent)

    def sim_lag_s(self) -> float:
        """How far the simulated time is behind the wall clock [s] (bounded by ``max_lag_s``)."""
        with self._lock:
            return self._lag_s

    def physics_stats(self) -> dict[str, float]:
        """Simulated time, lag and dropped time [s], wake-ups and the physics thread's CPU time
        per wake-up (mean and max) [s]."""
        with self._lock:
            wakes = max(1, self.physics_wakes)
            return {
                "sim_time_s": self.sim_time_s,
                "lag_s": self._lag_s,
                "dropped_s": self.dropped_s,
                "wakes": float(self.physics_wakes),
                "mean_wake_s": self.physics_seconds / wakes,
                "max_wake_s": self.max_physics_wake_s,
            }

    def supply_power_w(self) -> float:
        """Truth: the chain's draw from the 12 V supply [W], servo by servo (I^2 R winding loss,
        mechanical power, standby; ``EmulatedServo.supply_power_w``)."""
        with self._lock:
            return sum(servo.supply_power_w() for servo in self.servos.values())

    def _reply(
        self, servo: EmulatedServo, error: int, params: bytes = b"", *, reply_id: int | None = None
    ) -> bytes:
        if self._drop_by_id.get(servo.id, 0) > 0:
            self._drop_by_id[servo.id] -= 1
            return b""
        if self._drop > 0:
            self._drop -= 1
            return b""
        packet = build_status(servo.id if reply_id is None else reply_id, error, params)
        if self._corrupt_by_id.get(servo.id, 0) > 0:
            self._corrupt_by_id[servo.id] -= 1
            return packet[:-1] + bytes(((packet[-1] + 1) & 0xFF,))
        if self._corrupt > 0:
            self._corrupt -= 1
            return packet[:-1] + bytes(((packet[-1] + 1) & 0xFF,))
        return packet

    def _listening(self, servo_id: int) -> EmulatedServo | None:
        servo = self.servos.get(servo_id)
        if servo is None or servo.unplugged:
            return None
        servo.instruction_received()
        return servo

    def _handle(self, packet: Instruction) -> bytes:
        """Execute one instruction packet; return the bytes the chain answers."""
        replies: list[tuple[EmulatedServo, bytes]] = []
        inst, params = packet.instruction, packet.params
        if not packet.crc_ok:
            servo = self._listening(packet.servo_id)
            if servo is not None:
                replies.append((servo, self._reply(servo, servo.error_byte(ERR_CRC))))
        elif packet.servo_id == BROADCAST_ID:
            replies = self._handle_broadcast(inst, params)
        else:
            servo = self._listening(packet.servo_id)
            if servo is not None:
                reply = self._handle_unicast(servo, inst, params)
                if reply is not None:
                    replies.append((servo, reply))
        out = b"".join(r for _, r in replies)
        delay = sum(s.get("Return_Delay_Time") * 2e-6 for s, r in replies if r)
        self._exchanges.append(Exchange(inst, packet.wire_bytes, len(out), delay))
        return out

    def _status_level_allows(self, servo: EmulatedServo, inst: int) -> bool:
        level = servo.get("Status_Return_Level")
        if inst == PING:
            return True
        if inst == READ:
            return level >= 1
        return level >= 2

    def _handle_unicast(self, servo: EmulatedServo, inst: int, params: bytes) -> bytes | None:
        if inst == PING:
            if params:
                return self._reply(servo, servo.error_byte(ERR_DATA_LENGTH))
            return self._ping_reply(servo)
        if inst == READ:
            if len(params) != 4:
                return self._reply(servo, servo.error_byte(ERR_DATA_LENGTH))
            address = params[0] | params[1] << 8
            length = params[2] | params[3] << 8
            error, data = servo.read(address, length)
            if not self._status_level_allows(servo, inst):
                return None
            return self._reply(servo, error, data)
        if inst == WRITE:
            if len(params) < 3:
                return self._reply(servo, servo.error_byte(ERR_DATA_LENGTH))
            old_id = servo.id
            error = self._write_servo(servo, params[0] | params[1] << 8, params[2:])
            if not self._status_level_allows(servo, inst):
                return None
            return self._reply(servo, error, reply_id=old_id)
        if inst == REBOOT:
            reply = self._reply(servo, servo.error_byte())
            servo.reboot()
            return reply
        return self._reply(servo, servo.error_byte(ERR_INSTRUCTION))

    def _write_servo(self, servo: EmulatedServo, address: int, data: bytes) -> int:
        """A WRITE to one servo; a new ID moves it on the chain (the status still comes from
        the old ID, as on a real servo). An ID already taken is refused with a data range
        error: two servos on one ID cannot be emulated."""
        id_address = servo.model.register("ID").address
        if address <= id_address < address + len(data):
            new_id = data[id_address - address]
            if new_id != servo.id and new_id in self.servos:
                return servo.error_byte(ERR_DATA_RANGE)
        error = servo.write(address, data)
        new_id = servo.get("ID")
        if not error & 0x7F and new_id != servo.id:
            del self.servos[servo.id]
            servo.id = new_id
            self.servos = dict(sorted({**self.servos, new_id: servo}.items()))
        return error

    def _ping_reply(self, servo: EmulatedServo) -> bytes:
        number = servo.get("Model_Number")
        params = bytes((number & 0xFF, number >> 8, servo.get("Firmware_Version")))
        return self._reply(servo, servo.error_byte(), params)

    def _handle_broadcast(self, inst: int, params: bytes) -> list[tuple[EmulatedServo, bytes]]:
        replies: list[tuple[EmulatedServo, bytes]] = []
        if inst == PING:
            for sid in self.servos:
                servo = self._listening(sid)
                if servo is not None:
                    replies.append((servo, self._ping_reply(servo)))
        elif inst == SYNC_WRITE and len(params) >= 4:
            address = params[0] | params[1] << 8
            length = params[2] | params[3] << 8
            step = 1 + length
            body = params[4:]
            for k in range(0, len(body) - step + 1, step):
                servo = self._listening(body[k])
                if servo is not None:
                    error = self._write_servo(servo, address, body[k + 1 : k + step])
                    if error & 0x7F:
                        logger.debug("sync write refused by %d: 0x%02X", servo.id, error)
        elif inst == SYNC_READ and len(params) >= 4:
            address = params[0] | params[1] << 8
            length = params[2] | params[3] << 8
            for sid in params[4:]:
                servo = self._listening(sid)
                if servo is not None:
                    error, data = servo.read(address, length)
                    replies.append((servo, self._reply(servo, error, data)))
        elif inst == BULK_READ and len(params) % 5 == 0:
            for k in range(0, len(params), 5):
                servo = self._listening(params[k])
                if servo is not None:
                    address = params[k + 1] | params[k + 2] << 8
                    length = params[k + 3] | params[k + 4] << 8
                    error, data = servo.read(address, length)
                    replies.append((servo, self._reply(servo, error, data)))
        elif inst == REBOOT:
            for sid in self.servos:
                servo = self._listening(sid)
                if servo is not None:
                    servo.reboot()
        else:
            logger.debug("broadcast instruction 0x%02X ignored", inst)
        return replies
