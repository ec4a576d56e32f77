"""``/api/settings``: the server's configuration as it runs (the token is never shown)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.server._deps import SettingsDep
from app.server._models import SettingsView

__all__ = ["router"]

router = APIRouter(prefix="/api", tags=["settings"])


@router.get("/settings", response_model=SettingsView)
def settings(current: SettingsDep) -> dict[str, Any]:
    """Every setting except the control token."""
    return current.model_dump(mode="json", exclude={"token"})
