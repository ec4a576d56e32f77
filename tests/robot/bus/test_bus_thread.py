"""BusThread over the real SDK and the emulated chain: goals in, snapshots out, faults reported."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator, Mapping

import pytest

from robot.bus import (
    ALERT_STATUS_UNREAD,
    BusError,
    BusThread,
    DynamixelBus,
    JointStates,
    MotorSpec,
    decode_hardware_error,
)
from robot.sim import EmulatedChain


@pytest.fixture
def thread(bus: DynamixelBus) -> Iterator[BusThread]:
    # 1 s watchdog: the shared test machine stalls threads for 100+ ms at times.
    t = BusThread(bus, rate_hz=200.0, watchdog_s=1.0)
    t.start()
    yield t
    t.stop()


def wait_for(thread: BusThread, pred: object, timeout_s: float = 3.0) -> JointStates:
    deadline = time.monotonic() + timeout_s
    while True:
        s = thread.state()
        if pred(s):  # type: ignore[operator]
            return s
        assert time.monotonic() < deadline, f"condition not met; last state {s}"
        time.sleep(0.01)


def test_snapshots_keep_coming_and_are_immutable(thread: BusThread) -> None:
    first = thread.state()
    assert len(first.positions_rad) == 20
    assert first.voltage_v == pytest.approx(12.0)
    later = wait_for(thread, lambda s: s.stats.cycles >= first.stats.cycles + 20)
    assert later.timestamp_s > first.timestamp_s
    assert later.stats.rate_hz > 0
    with pytest.raises(TypeError):
        later.positions_rad["limb_0_yaw"] = 1.0  # type: ignore[index]


def test_goals_move_the_joints_and_watchdog_does_not_trip_while_running(
    thread: BusThread, chain: EmulatedChain
) -> None:
    thread.torque_enable().result(timeout=2)
    goals = {"limb_0_pitch1": 0.2, "limb_3_wrist": -0.15}
    thread.set_goals(goals, {"limb_0_pitch1": 0.5})
    s = wait_for(
        thread, lambda s: all(abs(s.positions_rad[n] - q) < 2e-3 for n, q in goals.items())
    )
    assert s.stale is False
    assert chain.register(12, "Bus_Watchdog") == 50  # armed, not tripped (-1)
    assert chain.register(12, "Profile_Velocity") == round(0.5 * 3.5 / (0.229 * 0.10472))


@pytest.fixture
def slow_thread(bus: DynamixelBus) -> Iterator[BusThread]:
    """A 1 Hz bus thread with torque on: the next cycle is up to a second away."""
    t = BusThread(bus, rate_hz=1.0, watchdog_s=0.0)
    t.start()
    t.torque_enable().result(timeout=3)
    yield t
    t.stop()


def _just_after_a_cycle(thread: BusThread) -> int:
    """Wait for a cycle to finish (so the next is ~1 s away at 1 Hz); its count."""
    cycles = thread.state().stats.cycles
    while thread.state().stats.cycles == cycles:
        time.sleep(0.001)
    return thread.state().stats.cycles


def test_goals_go_out_at_once_not_at_the_next_cycle(
    slow_thread: BusThread, chain: EmulatedChain
) -> None:
    # goals given just after a cycle would wait ~1 s for the next one; set_goals wakes the
    # thread to write them at once, and the read schedule stays as it was
    before = chain.register(12, "Goal_Position")
    cycles = _just_after_a_cycle(slow_thread)
    sent = time.monotonic()
    slow_thread.set_goals({"limb_0_pitch1": 0.2})
    while chain.register(12, "Goal_Position") == before:
        assert time.monotonic() - sent < 3.0, "the goal never reached the servo"
        time.sleep(0.001)
    waited = time.monotonic() - sent
    assert slow_thread.state().stats.cycles == cycles, "the goal waited for the next cycle"
    assert waited < 0.5


def test_a_request_is_served_between_cycles_without_waiting_for_the_next(
    slow_thread: BusThread, chain: EmulatedChain
) -> None:
    # a torque-off (an operator's deliberate cut) must not wait out a whole period
    cycles = _just_after_a_cycle(slow_thread)
    sent = time.monotonic()
    slow_thread.torque_disable(["limb_0_pitch1"]).result(timeout=3)
    waited = time.monotonic() - sent
    assert chain.register(12, "Torque_Enable") == 0
    assert slow_thread.state().stats.cycles == cycles, "the request waited for the next cycle"
    assert waited < 0.5


class ConstantLoad:
    """A LoadModel: a constant external torque [N·m] on one horn while its torque is on."""

    def __init__(self, servo_id: int, horn_nm: float) -> None:
        self.servo_id, self.horn_nm = servo_id, horn_nm

    def horn_torques(
        self, horn_positions_rad: Mapping[int, float], torque_enabled: Mapping[int, bool],
        dt_s: float,
    ) -> dict[int, float]:
        return {self.servo_id: self.horn_nm if torque_enabled[self.servo_id] else 0.0}


def test_torques_come_from_the_load_through_kt_and_the_reducer(
    motors: dict[str, MotorSpec],
) -> None:
    chain = EmulatedChain(list(motors.values()), ConstantLoad(12, 1.5))
    bus = DynamixelBus(chain.start(), 4_000_000, motors, latency_timer_ms=40.0)
    bus.connect()
    thread = BusThread(bus, watchdog_s=1.0)
    thread.start()
    try:
        thread.torque_enable(["limb_0_pitch1"]).result(timeout=2)
        s = wait_for(thread, lambda s: s.currents_a["limb_0_pitch1"] != 0.0)
        # The servo holds the load: horn current -1.5 / Kt, joint torque x 3.5 x 0.9.
        assert s.currents_a["limb_0_pitch1"] == pytest.approx(-1.5 / (10.6 / 4.4), abs=0.003)
        assert s.torques_nm["limb_0_pitch1"] == pytest.approx(-1.5 * 3.5 * 0.9, abs=0.03)
        assert s.torques_nm["limb_0_pitch2"] == 0.0
    finally:
        thread.stop()
        bus.disconnect()
        chain.stop()


def test_bad_goals_are_refused_in_the_callers_thread(thread: BusThread, bus: DynamixelBus) -> None:
    before = thread.goals()
    with pytest.raises(KeyError, match="limb_9_yaw"):
        thread.set_goals({"limb_0_yaw": 0.2, "limb_9_yaw": 0.0})
    with pytest.raises(ValueError, match="NaN"):
        thread.set_goals({"limb_0_yaw": float("nan")})
    assert thread.goals() == before


def test_goal_beyond_the_servo_limits_is_refused(bus: DynamixelBus) -> None:
    bus.set_joint_limits("limb_1_yaw", -0.5, 0.5)
    t = BusThread(bus, watchdog_s=0.0)
    t.start()
    try:
        with pytest.raises(ValueError, match=r"limb_1_yaw: goal 0.7000 rad outside"):
            t.set_goals({"limb_1_yaw": 0.7})
    finally:
        t.stop()


def test_fault_is_reported_and_reboot_through_a_future(
    thread: BusThread, chain: EmulatedChain
) -> None:
    chain.inject_overload(33)
    s = wait_for(thread, lambda s: s.faults["limb_2_pitch2"] != 0)
    assert s.faults["limb_2_pitch2"] == 0x20
    assert s.faulted == ["limb_2_pitch2"]
    assert thread.running

    async def recover() -> None:
        await asyncio.wrap_future(thread.reboot("limb_2_pitch2"))

    asyncio.run(recover())
    wait_for(thread, lambda s: not s.faulted)
    assert chain.register(33, "Torque_Enable") == 1


def test_lost_replies_give_stale_snapshots_not_a_dead_thread(
    thread: BusThread, chain: EmulatedChain
) -> None:
    errors_before = thread.state().stats.comm_errors
    chain.unplug(44)
    s = wait_for(thread, lambda s: s.stale)
    assert s.stats.comm_errors > errors_before
    chain.replug(44)
    wait_for(thread, lambda s: not s.stale)
    assert thread.running


def test_request_errors_reach_the_caller(thread: BusThread) -> None:
    future = thread.write("Operating_Mode", "limb_0_yaw", 4)
    future.result(timeout=2)  # torque is off: EEPROM write allowed
    thread.torque_enable(["limb_0_yaw"]).result(timeout=2)
    with pytest.raises(BusError, match="access error"):
        thread.write("Operating_Mode", "limb_0_yaw", 3).result(timeout=2)
    with pytest.raises(ValueError):
        thread.write("Profile_Velocity", "limb_0_yaw", -1.0)
    assert thread.running


def test_stop_switches_the_watchdog_off(bus: DynamixelBus, chain: EmulatedChain) -> None:
    # 1 s, not 0.1 s: this VM pauses for up to 150 ms, which trips a 100 ms watchdog (-1)
    # between start() and the read; arming and disarming are what is tested here
    t = BusThread(bus, watchdog_s=1.0)
    t.start()
    assert chain.register(11, "Bus_Watchdog") == 50
    t.stop()
    assert not t.running
    assert chain.register(11, "Bus_Watchdog") == 0
    with pytest.raises(BusError, match="not running"):
        t.reboot("limb_0_yaw").result(timeout=1)


def test_a_stalled_thread_trips_the_watchdog_then_rearms_it(
    bus: DynamixelBus, chain: EmulatedChain
) -> None:
    t = BusThread(bus, watchdog_s=0.1)
    t.start()
    try:
        t.torque_enable(["limb_1_wrist"]).result(timeout=2)
        # A request that blocks the loop for 3 watchdog periods: the servos stop and hold.
        t.request(lambda _bus: time.sleep(0.3)).result(timeout=2)
        s = wait_for(t, lambda s: s.stats.watchdog_rearms >= 1)
        assert chain.register(24, "Torque_Enable") == 1
        t.set_goals({"limb_1_wrist": 0.1})
        wait_for(t, lambda s: abs(s.positions_rad["limb_1_wrist"] - 0.1) < 2e-3)
        assert s.stats.watchdog_rearms >= 1
    finally:
        t.stop()


class _StatusRepliesLost(DynamixelBus):
    """The real bus; the chain drops the replies of the first ``lost`` Hardware Error Status
    reads of a servo on the wire (every try of each), as a noisy link would."""

    def __init__(self, chain: EmulatedChain, lost: int, *args: object, **kwargs: object):
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.chain, self.lost, self.status_reads = chain, lost, 0

    def hardware_error_status(self, name: str, *, retries: int = 2) -> int:
        self.status_reads += 1
        if self.status_reads <= self.lost:
            self.chain.drop_replies(retries + 1, servo_id=self.motor(name).id)
        return super().hardware_error_status(name, retries=retries)


@pytest.mark.parametrize("lost", [1, 4])
def test_a_fault_whose_status_read_fails_is_labelled_from_the_register_once_read(
    chain: EmulatedChain, motors: Mapping[str, MotorSpec], lost: int
) -> None:
    bus = _StatusRepliesLost(chain, lost, chain.device_path, 4_000_000, motors,
                             latency_timer_ms=40.0)
    bus.connect()
    thread = BusThread(bus, rate_hz=200.0, watchdog_s=1.0)
    thread.start()
    try:
        chain.inject_overload(33)
        s = wait_for(thread, lambda s: s.faults["limb_2_pitch2"] != 0)
        assert s.faulted == ["limb_2_pitch2"]  # reported at once, read or not
        s = wait_for(thread, lambda s: s.faults["limb_2_pitch2"] == 0x20, timeout_s=10.0)
        assert bus.status_reads > lost  # read again until a reply came
        reads = bus.status_reads
        time.sleep(0.2)
        assert bus.status_reads == reads  # and no more once labelled
    finally:
        thread.stop()
        bus.disconnect()


def test_an_unread_fault_status_is_named_as_such_not_as_unknown_bits() -> None:
    assert decode_hardware_error(ALERT_STATUS_UNREAD) == ["hardware alert (status not read yet)"]
    assert decode_hardware_error(0x20) == ["overload"]
