"""``/api/status``: is the robot up, who controls, what is wrong (what the status page shows)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app import protocol
from app.server._deps import HubDep
from app.server._models import StatusResponse

__all__ = ["router"]

router = APIRouter(prefix="/api", tags=["session"])


@router.get("/status", response_model=StatusResponse)
def status(hub: HubDep) -> dict[str, Any]:
    """Session, robot, lease, clients, faults and counters."""
    telemetry = hub.last_telemetry
    return {
        "session_id": hub.session_id,
        "protocol_version": protocol.PROTOCOL_VERSION,
        "uptime_s": round(hub.uptime_s(), 3),
        "robot_running": hub.robot.running,
        "mode": "sim" if hub.settings.sim else "hardware",
        "controlled": hub.lease.holder is not None,
        "clients": len(hub.clients),
        "telemetry_rate_hz": hub.settings.telemetry_rate_hz,
        "telemetry_sent": hub.telemetry_sent,
        "commands_submitted": dict(hub.submitted),
        "recording": hub.recorder.path.name if hub.recorder is not None else None,
        "faults": [f.model_dump() for f in telemetry.faults] if telemetry else [],
        "stability_margin_m": telemetry.stability_margin_m if telemetry else None,
        "limbs": [limb.model_dump() for limb in telemetry.limbs] if telemetry else [],
    }
