"""``/api/settings``: the server's configuration as it runs (the token is never shown)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.server._deps import SettingsDep

__all__ = ["router"]

router = APIRouter(prefix="/api", tags=["settings"])


@router.get("/settings")
def settings(current: SettingsDep) -> dict[str, Any]:
    """Every setting except the control token."""
    return current.model_dump(mode="json", exclude={"token"})
