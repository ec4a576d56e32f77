"""Read a recorded session (``session.mcap``) back, also when the file is cut or damaged.

The console's playback and the tests use this; the server writes the files
(``app/server/_recorder.py``). What can be read is read: a file with its summary intact is read
chunk by chunk through the summary's chunk indexes, so a damaged chunk (bad compressed data, a
CRC mismatch) is skipped and the chunks after it still play; a file cut by a crash (no summary)
is read in order up to the cut. A message that is not a JSON object is skipped. Both are counted
in a :class:`ReadReport`.
"""

from __future__ import annotations

import base64
import io
import json
import logging
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.summary import Summary
from numpy.typing import NDArray

__all__ = ["ReadReport", "point_cloud_arrays", "read_session"]

logger = logging.getLogger(__name__)

_CHUNK_PREFIX = 1 + 8  # a record's opcode and length before its body (MCAP spec)
_MAX_CHUNK_BYTES = 1 << 30  # a chunk claiming more is damaged (ours are 256 KiB)


@dataclass
class ReadReport:
    """What reading a session file skipped, and why (for the caller to tell the user)."""

    damaged_chunks: int = 0
    """Chunks that could not be read (their messages are lost; later chunks still played)."""
    lost_messages: int = 0
    """Messages the summary's statistics count that were not read (damaged chunks, a cut)."""
    bad_messages: int = 0
    """Messages that are not a JSON object (skipped)."""
    truncated: bool = False
    """The file ends early (a crash while recording): read up to the cut."""
    problems: list[str] = field(default_factory=list)
    """The first few problems in words."""

    def note(self, problem: str) -> None:
        """Remember ``problem`` (the first ten) and log it."""
        if len(self.problems) < 10:
            self.problems.append(problem)
        logger.warning("%s", problem)


def read_session(path: str | Path, report: ReadReport | None = None
                 ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Yield ``(topic, log_time_ns, message)`` for every readable message, in file order.

    Skipped chunks and messages are counted in ``report`` (pass one to see them) and logged.
    A file that is not MCAP at all raises ``McapError``; a missing file ``FileNotFoundError``.
    """
    path = Path(path)
    report = report if report is not None else ReadReport()
    with path.open("rb") as stream:
        summary = _summary(stream)
        if summary is not None and summary.chunk_indexes:
            records = _indexed(stream, summary, path, report)
        else:
            stream.seek(0)
            records = _streamed(stream, path, report)
        for channel, message in records:
            if channel.message_encoding != "json":
                logger.debug("skipping %s: encoding %s", channel.topic, channel.message_encoding)
                continue
            try:
                data = json.loads(message.data)
            except ValueError as exc:
                data = exc
            if not isinstance(data, dict):
                report.bad_messages += 1
                if report.bad_messages == 1:
                    report.note(f"{path.name}: a {channel.topic} message is not a JSON object "
                                "(skipped; later ones are counted)")
                continue
            yield channel.topic, message.log_time, data


def _summary(stream: IO[bytes]) -> Summary | None:
    """The file's summary, or ``None`` when it has none or it cannot be read (a cut file).
    Raises when the file does not start as MCAP."""
    reader = SeekingReader(stream)  # checks the leading magic
    try:
        return reader.get_summary()
    except Exception as exc:  # a cut or damaged tail: read the data section in order instead
        logger.debug("no readable summary (%s: %s)", type(exc).__name__, exc)
        return None


def _indexed(stream: IO[bytes], summary: Summary, path: Path,
             report: ReadReport) -> Iterator[tuple[Channel, Message]]:
    """Every message chunk by chunk, in file order, through the summary's chunk indexes."""
    size = stream.seek(0, io.SEEK_END)
    channels = dict(summary.channels)
    read = 0
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        start = index.chunk_start_offset + _CHUNK_PREFIX
        length = index.chunk_length - _CHUNK_PREFIX
        try:
            if not 0 < length <= size - start:
                raise McapError(f"chunk of {length} bytes at {start} lies outside the file")
            stream.seek(start)
            chunk = Chunk.read(ReadDataStream(io.BytesIO(stream.read(length))))
            if chunk.uncompressed_size != index.uncompressed_size \
                    or chunk.uncompressed_size > _MAX_CHUNK_BYTES:
                raise McapError(f"chunk says {chunk.uncompressed_size} bytes uncompressed, its "
                                f"index {index.uncompressed_size}")
            records = breakup_chunk(chunk, validate_crc=True)
        except Exception as exc:  # bad compressed data, CRC mismatch, cut record
            report.damaged_chunks += 1
            report.note(f"{path.name}: the chunk at byte {index.chunk_start_offset} is damaged "
                        f"({type(exc).__name__}); skipped, the chunks after it are read")
            continue
        for record in records:
            if isinstance(record, Channel):
                channels.setdefault(record.id, record)
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    report.bad_messages += 1
                    continue
                read += 1
                yield channel, record
    if summary.statistics is not None and summary.statistics.message_count > read:
        report.lost_messages += summary.statistics.message_count - read


def _streamed(stream: IO[bytes], path: Path,
              report: ReadReport) -> Iterator[tuple[Channel, Message]]:
    """Every message in order up to the end of the file or a cut (no summary to skip past a
    damaged part with)."""
    messages = NonSeekingReader(stream).iter_messages(log_time_order=False)
    while True:
        try:
            _, channel, message = next(messages)
        except StopIteration:
            return
        except (McapError, struct.error, EOFError) as exc:
            if stream.tell() == 0 or _is_magic_error(exc):
                raise
            report.truncated = True
            report.note(f"{path.name} ends early ({type(exc).__name__}); read what was "
                        "complete")
            return
        except Exception as exc:  # a cut zstd chunk raises the compressor's own error
            report.truncated = True
            report.note(f"{path.name} ends early ({type(exc).__name__}: {exc}); read what was "
                        "complete")
            return
        yield channel, message


def _is_magic_error(exc: Exception) -> bool:
    return type(exc).__name__ == "InvalidMagic"


def point_cloud_arrays(message: Mapping[str, Any]) -> dict[str, NDArray[np.float32]]:
    """The float32 fields of a ``foxglove.PointCloud`` message (as recorded) by name, each (N,).

    Raises ``ValueError`` naming what is wrong for a message that is not such a cloud.
    """
    try:
        data = base64.b64decode(message["data"], validate=True)
        stride = int(message["point_stride"])
        fields = [(str(f["name"]), int(f["type"]), int(f["offset"])) for f in message["fields"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"not a point cloud message ({type(exc).__name__}: {exc})") from None
    if stride <= 0 or len(data) % stride:
        raise ValueError(f"point cloud data of {len(data)} bytes is not a multiple of {stride}")
    raw = np.frombuffer(data, dtype=np.uint8).reshape(-1, stride)
    out: dict[str, NDArray[np.float32]] = {}
    for name, kind, offset in fields:
        if kind != 7:
            raise ValueError(f"field {name!r} is not float32")
        if not 0 <= offset <= stride - 4:
            raise ValueError(f"field {name!r} at offset {offset} lies outside the {stride}-byte "
                             "point")
        out[name] = raw[:, offset:offset + 4].copy().view("<f4").reshape(-1)
    return out
