"""``/api/recordings``: the session files of this server's recordings folder (token needed).

Only regular files directly inside the folder are listed and served: a symlink (to a file
elsewhere, or dangling) is neither followed nor listed, and is opened with ``O_NOFOLLOW`` so a
link swapped in after the listing is refused too. The live session file is served as far as
the recorder has flushed it (a record boundary), with a matching ``Content-Length``: a
consistent cut that plays, not whatever half-written bytes the disk holds at that moment.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import StreamingResponse

from app.server._deps import AuthorizedDep, HubDep, SettingsDep
from app.server._models import RecordingEntry, error_responses

__all__ = ["router"]

router = APIRouter(prefix="/api/recordings", tags=["recordings"])

_NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,200}\.mcap$")
_CHUNK = 256 * 1024
_MAX_LISTED = 1000


def _regular_files(folder: Path) -> list[tuple[str, os.stat_result]]:
    """``.mcap`` regular files directly in ``folder`` (no symlinks), newest first."""
    found: list[tuple[str, os.stat_result]] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return []
    for entry in entries:
        if not _NAME.match(entry.name):
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if stat.S_ISREG(info.st_mode):
            found.append((entry.name, info))
    found.sort(key=lambda item: item[1].st_mtime, reverse=True)
    return found[:_MAX_LISTED]


@router.get("", response_model=list[RecordingEntry], responses=error_responses(401, 429))
def list_recordings(settings: SettingsDep, _: AuthorizedDep) -> list[dict[str, Any]]:
    """Every ``.mcap`` file, newest first, with its size [bytes]."""
    return [{"name": name, "bytes": info.st_size, "modified_s": info.st_mtime}
            for name, info in _regular_files(settings.recordings_dir)]


def _chunks(fd: int, length: int) -> Iterator[bytes]:
    try:
        left = length
        while left > 0:
            data = os.read(fd, min(_CHUNK, left))
            if not data:
                break
            left -= len(data)
            yield data
    finally:
        os.close(fd)


@router.get("/{name}", response_class=StreamingResponse, responses={
    200: {"content": {"application/octet-stream": {"schema": {"type": "string",
                                                              "format": "binary"}}},
          "description": "The session file (MCAP); the live one up to its last flush."},
    **error_responses(401, 404, 429)})
def download_recording(name: str, settings: SettingsDep, hub: HubDep,
                       _: AuthorizedDep) -> StreamingResponse:
    """One session file (the live one as far as it is flushed)."""
    missing = HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no recording named {name!r}")
    if not _NAME.match(name):
        raise missing
    try:
        fd = os.open(settings.recordings_dir / name, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        raise missing from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise missing
    length = info.st_size
    recorder = hub.recorder
    if recorder is not None and recorder.path.name == name and recorder.running:
        length = min(length, recorder.flushed_bytes)
    return StreamingResponse(_chunks(fd, length), media_type="application/octet-stream",
                             headers={"Content-Length": str(length),
                                      "Content-Disposition": f'attachment; filename="{name}"'})
