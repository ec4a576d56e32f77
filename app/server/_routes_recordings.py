"""``/api/recordings``: the session files of this server's recordings folder."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import FileResponse

from app.server._deps import SettingsDep
from app.server._models import RecordingEntry, error_responses

__all__ = ["router"]

router = APIRouter(prefix="/api/recordings", tags=["recordings"])


@router.get("", response_model=list[RecordingEntry])
def list_recordings(settings: SettingsDep) -> list[dict[str, Any]]:
    """Every ``.mcap`` file, newest first, with its size [bytes]."""
    folder = settings.recordings_dir
    files = sorted(folder.glob("*.mcap"), key=lambda p: p.stat().st_mtime, reverse=True) \
        if folder.is_dir() else []
    return [{"name": p.name, "bytes": p.stat().st_size, "modified_s": p.stat().st_mtime}
            for p in files]


@router.get("/{name}", response_class=FileResponse, responses={
    200: {"content": {"application/octet-stream": {"schema": {"type": "string",
                                                              "format": "binary"}}},
          "description": "The session file (MCAP)."}, **error_responses(404)})
def download_recording(name: str, settings: SettingsDep) -> FileResponse:
    """One session file; only names from the listing are served."""
    folder = settings.recordings_dir
    available = {p.name: p for p in folder.glob("*.mcap")} if folder.is_dir() else {}
    if name not in available:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no recording named {name!r}")
    return FileResponse(available[name], media_type="application/octet-stream", filename=name)
