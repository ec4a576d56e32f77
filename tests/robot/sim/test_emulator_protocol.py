"""The emulator speaks Protocol 2.0 as the real SDK expects: framing, CRC, errors, instructions."""

from __future__ import annotations

import random
import time

import pytest
from dynamixel_sdk import COMM_SUCCESS, GroupBulkRead, GroupSyncRead, GroupSyncWrite, PacketHandler

from robot.sim import EmulatedChain
from robot.sim._protocol2 import PacketParser, build_packet, crc16, stuff, unstuff

from .conftest import RawLink

ACCESS, LIMIT, LENGTH, INSTRUCTION, CRC = 0x07, 0x06, 0x05, 0x02, 0x03


def test_crc_matches_the_sdk() -> None:
    sdk = PacketHandler(2.0)
    rng = random.Random(3)
    for _ in range(200):
        data = [rng.randrange(256) for _ in range(rng.randrange(1, 80))]
        assert crc16(bytes(data)) == sdk.updateCRC(0, data, len(data))


def test_stuffing_round_trips_and_parser_reassembles_split_packets() -> None:
    body = bytes([0x03, 0xFF, 0xFF, 0xFD, 0x00, 0xFF, 0xFF, 0xFD])
    assert stuff(body) == bytes([0x03, 0xFF, 0xFF, 0xFD, 0xFD, 0x00, 0xFF, 0xFF, 0xFD, 0xFD])
    assert unstuff(stuff(body)) == body
    packet = build_packet(7, body)
    parser = PacketParser()
    stream = b"\x00\x12" + packet + packet
    got = []
    for k in range(0, len(stream), 5):  # bytes arrive in dribbles
        got += parser.feed(stream[k : k + 5])
    assert [(p.servo_id, p.instruction, p.params, p.crc_ok) for p in got] == [
        (7, 0x03, body[1:], True)
    ] * 2


def test_ping_reports_model_and_unknown_id_times_out(link: RawLink) -> None:
    model, result, error = link.packet.ping(link.port, 14)
    assert (model, result, error) == (1020, COMM_SUCCESS, 0)
    _, result, _ = link.packet.ping(link.port, 99)
    assert result != COMM_SUCCESS


def test_broadcast_ping_finds_all_20(link: RawLink) -> None:
    found, result = link.packet.broadcastPing(link.port)
    assert result == COMM_SUCCESS
    assert sorted(found) == sorted(10 * (i + 1) + k for i in range(4) for k in range(1, 6))
    assert found[11][0] == 1120 and found[15][0] == 1020


def test_error_bytes(link: RawLink) -> None:
    p, port = link.packet, link.port
    assert p.write1ByteTxRx(port, 11, 132, 0)[1] == ACCESS  # Present_Position is read-only
    assert p.write1ByteTxRx(port, 11, 117, 0)[1] == LENGTH  # middle of Goal_Position
    assert p.write1ByteTxRx(port, 11, 11, 200)[1] == LIMIT  # Operating_Mode 200
    assert p.readTxRx(port, 11, 140, 40)[2] == ACCESS  # runs past the table
    assert p.write1ByteTxRx(port, 11, 64, 1) == (COMM_SUCCESS, 0)
    assert p.write1ByteTxRx(port, 11, 11, 4)[1] == ACCESS  # EEPROM while torque is on
    assert p.read1ByteTxRx(port, 11, 11)[0] == 3  # nothing changed


def test_unknown_instruction_is_an_instruction_error(link: RawLink) -> None:
    txpacket = [0] * 10
    txpacket[4], txpacket[5], txpacket[6], txpacket[7] = 12, 3, 0, 0x7F
    rx, result, error = link.packet.txRxPacket(link.port, txpacket)
    assert result == COMM_SUCCESS and error == INSTRUCTION


def test_bad_crc_gets_a_crc_error(link: RawLink) -> None:
    packet = bytearray(build_packet(13, bytes([0x02, 132, 0, 4, 0])))
    packet[-1] ^= 0xFF
    link.port.clearPort()
    link.port.writePort(bytes(packet))
    link.port.setPacketTimeout(11)
    rx, result = link.packet.rxPacket(link.port, False)
    assert result == COMM_SUCCESS
    assert rx[4] == 13 and rx[8] == CRC


def test_stuffed_values_survive_both_directions(link: RawLink, chain: EmulatedChain) -> None:
    p, port = link.packet, link.port
    assert p.write1ByteTxRx(port, 21, 11, 4) == (COMM_SUCCESS, 0)  # extended position
    raw = 0xFFFDFFFF  # little-endian FF FF FD FF: needs stuffing out and back
    assert p.write4ByteTxRx(port, 21, 116, raw) == (COMM_SUCCESS, 0)
    assert chain.register(21, "Goal_Position") == raw - (1 << 32)
    value, result, error = p.read4ByteTxRx(port, 21, 116)
    assert (value, result, error) == (raw, COMM_SUCCESS, 0)


def test_alert_bit_when_hardware_error(link: RawLink, chain: EmulatedChain) -> None:
    chain.inject_overload(31)
    _, result, error = link.packet.ping(link.port, 31)
    assert result == COMM_SUCCESS and error & 0x80
    status, _, _ = link.packet.read1ByteTxRx(link.port, 31, 70)
    assert status == 0x20


def test_sync_write_then_sync_read_all_20(link: RawLink, chain: EmulatedChain) -> None:
    ids = sorted(chain.servos)
    writer = GroupSyncWrite(link.port, link.packet, 112, 4)
    for i in ids:
        writer.addParam(i, list((100 + i).to_bytes(4, "little")))
    assert writer.txPacket() == COMM_SUCCESS
    reader = GroupSyncRead(link.port, link.packet, 112, 8)
    for i in ids:
        reader.addParam(i)
    assert reader.txRxPacket() == COMM_SUCCESS
    assert [reader.getData(i, 112, 4) for i in ids] == [100 + i for i in ids]
    assert [reader.getData(i, 116, 4) for i in ids] == [2048] * 20


def test_bulk_read_of_different_registers(link: RawLink) -> None:
    bulk = GroupBulkRead(link.port, link.packet)
    assert bulk.addParam(11, 0, 2) and bulk.addParam(25, 144, 3)
    assert bulk.txRxPacket() == COMM_SUCCESS
    assert bulk.getData(11, 0, 2) == 1120
    assert bulk.getData(25, 144, 2) == 120  # 12.0 V
    assert bulk.getData(25, 146, 1) == 25  # °C


def test_reboot_resets_ram_keeps_eeprom_and_loses_the_turn_count(
    link: RawLink, chain: EmulatedChain
) -> None:
    p, port = link.packet, link.port
    assert p.write1ByteTxRx(port, 41, 11, 4) == (COMM_SUCCESS, 0)  # extended position (EEPROM)
    assert p.write4ByteTxRx(port, 41, 108, 0) == (COMM_SUCCESS, 0)
    assert p.write1ByteTxRx(port, 41, 64, 1) == (COMM_SUCCESS, 0)
    target = 2048 + 4096 + 1000  # one turn and a bit
    assert p.write4ByteTxRx(port, 41, 116, target) == (COMM_SUCCESS, 0)
    assert p.write4ByteTxRx(port, 41, 112, 0) == (COMM_SUCCESS, 0)
    deadline = time.monotonic() + 5
    while chain.register(41, "Present_Position") != target:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert p.write4ByteTxRx(port, 41, 108, 50) == (COMM_SUCCESS, 0)
    assert p.reboot(port, 41) == (COMM_SUCCESS, 0)
    assert chain.register(41, "Operating_Mode") == 4  # EEPROM kept
    assert chain.register(41, "Torque_Enable") == 0
    assert chain.register(41, "Profile_Acceleration") == 0  # RAM back to its default
    assert chain.register(41, "Present_Position") == target - 4096  # multi-turn count lost
    assert chain.register(41, "Goal_Position") == target - 4096  # goal = present


def test_status_return_level_zero_answers_only_pings(link: RawLink, chain: EmulatedChain) -> None:
    p, port = link.packet, link.port
    result, _ = p.write1ByteTxRx(port, 12, 68, 0)
    assert result != COMM_SUCCESS  # applied, but level 0 sends no status packet for it
    assert chain.register(12, "Status_Return_Level") == 0
    _, result, _ = p.read1ByteTxRx(port, 12, 68)
    assert result != COMM_SUCCESS  # nor for reads
    assert p.ping(port, 12)[1] == COMM_SUCCESS


def test_wire_time_is_recorded_per_exchange(link: RawLink, chain: EmulatedChain) -> None:
    chain.clear_exchanges()
    link.packet.ping(link.port, 11)
    (ping,) = chain.exchanges()
    assert (ping.bytes_out, ping.bytes_in) == (10, 14)
    assert ping.return_delay_s == pytest.approx(500e-6)  # the factory 250 x 2 us
    assert ping.wire_time_s(1_000_000) == pytest.approx(24 * 10 / 1e6 + 500e-6)
    assert ping.wire_time_s(4_000_000) == pytest.approx(24 * 10 / 4e6 + 500e-6)
    assert chain.wire_times_s() == [pytest.approx(24 * 10 / chain.baudrate + 500e-6)]


def test_writing_the_id_moves_the_servo(link: RawLink, chain: EmulatedChain) -> None:
    p, port = link.packet, link.port
    assert p.write1ByteTxRx(port, 45, 7, 46) == (COMM_SUCCESS, 0)
    assert p.ping(port, 46)[:2] == (1020, COMM_SUCCESS)
    assert p.ping(port, 45)[1] != COMM_SUCCESS
    assert p.write1ByteTxRx(port, 46, 7, 11)[1] == 0x04  # 11 is taken: refused
    assert p.ping(port, 46)[:2] == (1020, COMM_SUCCESS)
