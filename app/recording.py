"""Read a recorded session (``session.mcap``) back, also when the file was cut by a crash.

The console's playback and the tests use this; the server writes the files
(``app/server/_recorder.py``).
"""

from __future__ import annotations

import base64
import json
import logging
import struct
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from numpy.typing import NDArray

__all__ = ["point_cloud_arrays", "read_session"]

logger = logging.getLogger(__name__)


def read_session(path: str | Path) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Yield ``(topic, log_time_ns, message)`` for every message, in the order recorded.

    A truncated file (a crash while recording) yields everything up to the last complete chunk
    and logs a warning instead of raising. A file that is not MCAP at all raises ``McapError``;
    a missing file raises ``FileNotFoundError``.
    """
    path = Path(path)
    with path.open("rb") as stream:
        reader = NonSeekingReader(stream)
        messages = reader.iter_messages(log_time_order=False)
        while True:
            try:
                schema, channel, message = next(messages)
            except StopIteration:
                return
            except (McapError, struct.error, EOFError) as exc:
                if stream.tell() == 0 or _is_magic_error(exc):
                    raise
                logger.warning("%s ends early (%s); read what was complete", path,
                               type(exc).__name__)
                return
            except Exception as exc:  # a cut zstd chunk raises the compressor's own error
                logger.warning("%s ends early (%s: %s); read what was complete", path,
                               type(exc).__name__, exc)
                return
            if channel.message_encoding != "json":
                logger.debug("skipping %s: encoding %s", channel.topic, channel.message_encoding)
                continue
            yield channel.topic, message.log_time, json.loads(message.data)


def _is_magic_error(exc: Exception) -> bool:
    return type(exc).__name__ == "InvalidMagic"


def point_cloud_arrays(message: Mapping[str, Any]) -> dict[str, NDArray[np.float32]]:
    """The float32 fields of a ``foxglove.PointCloud`` message (as recorded) by name, each (N,)."""
    data = base64.b64decode(message["data"])
    stride = int(message["point_stride"])
    if stride <= 0 or len(data) % stride:
        raise ValueError(f"point cloud data of {len(data)} bytes is not a multiple of {stride}")
    raw = np.frombuffer(data, dtype=np.uint8).reshape(-1, stride)
    out: dict[str, NDArray[np.float32]] = {}
    for field in message["fields"]:
        if field["type"] != 7:
            raise ValueError(f"field {field['name']!r} is not float32")
        offset = int(field["offset"])
        out[field["name"]] = raw[:, offset:offset + 4].copy().view("<f4").reshape(-1)
    return out
