"""Dynamixel Protocol 2.0 framing, for the emulator's side of the wire: CRC, byte stuffing, parsing.

Packet: ``FF FF FD 00 | ID | LEN_L LEN_H | INST | params... | CRC_L CRC_H`` where LEN counts
INST + params + CRC and the CRC (CRC-16, polynomial 0x8005, init 0, not reflected) covers
everything before it. Inside INST..params, every ``FF FF FD`` is followed by a stuffed ``FD``.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
STATUS_INSTRUCTION = 0x55

PING = 0x01
READ = 0x02
WRITE = 0x03
REBOOT = 0x08
SYNC_READ = 0x82
SYNC_WRITE = 0x83
BULK_READ = 0x92

# Status error byte result codes.
ERR_RESULT_FAIL = 0x01
ERR_INSTRUCTION = 0x02
ERR_CRC = 0x03
ERR_DATA_RANGE = 0x04
ERR_DATA_LENGTH = 0x05
ERR_DATA_LIMIT = 0x06
ERR_ACCESS = 0x07
ALERT = 0x80

#: Bytes outside INST+params: header (4) + ID + LEN (2) + CRC (2).
FRAME_OVERHEAD = 9


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray) -> int:
    """Protocol 2.0 CRC-16 of ``data``."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` in INST+params (the header is not stuffed)."""
    if b"\xff\xff\xfd" not in body:
        return body
    out = bytearray()
    for i, byte in enumerate(body):
        out.append(byte)
        if byte == 0xFD and i >= 2 and body[i - 2] == 0xFF and body[i - 1] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the stuffed ``FD`` after each ``FF FF FD``."""
    if b"\xff\xff\xfd\xfd" not in body:
        return body
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def build_packet(servo_id: int, body: bytes) -> bytes:
    """A whole packet (header, ID, length, stuffed body, CRC) around INST+params ``body``."""
    stuffed = stuff(body)
    length = len(stuffed) + 2
    head = HEADER + bytes((servo_id, length & 0xFF, length >> 8))
    frame = head + stuffed
    crc = crc16(frame)
    return frame + bytes((crc & 0xFF, crc >> 8))


def build_status(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet (instruction 0x55) from ``servo_id`` with ``error`` and ``params``."""
    return build_packet(servo_id, bytes((STATUS_INSTRUCTION, error & 0xFF)) + params)


@dataclass(frozen=True)
class Instruction:
    """A parsed instruction packet; ``crc_ok`` False means the servo must answer a CRC error."""

    servo_id: int
    instruction: int
    params: bytes
    crc_ok: bool
    wire_bytes: int


class PacketParser:
    """Reassembles instruction packets from a byte stream that may split or glue them."""

    def __init__(self, max_length: int = 1024) -> None:
        self._buffer = bytearray()
        self._max_length = max_length

    def feed(self, data: bytes) -> list[Instruction]:
        """Add received bytes; return every complete packet found, oldest first."""
        self._buffer.extend(data)
        packets: list[Instruction] = []
        while True:
            start = self._buffer.find(HEADER)
            if start < 0:
                # Keep a possible partial header at the end.
                del self._buffer[: max(0, len(self._buffer) - 3)]
                return packets
            if start:
                del self._buffer[:start]
            if len(self._buffer) < 7:
                return packets
            length = self._buffer[5] | (self._buffer[6] << 8)
            if length < 3 or length > self._max_length:
                del self._buffer[:4]  # not a real header; resynchronise past it
                continue
            total = 7 + length
            if len(self._buffer) < total:
                return packets
            frame = bytes(self._buffer[:total])
            del self._buffer[:total]
            crc = frame[-2] | (frame[-1] << 8)
            body = unstuff(frame[7:-2])
            packets.append(
                Instruction(
                    servo_id=frame[4],
                    instruction=body[0],
                    params=body[1:],
                    crc_ok=crc16(frame[:-2]) == crc,
                    wire_bytes=total,
                )
            )
