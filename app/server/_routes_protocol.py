"""``/api/protocol``: the WebSocket protocol of ``/ws``, described (it has no place in OpenAPI)."""

from __future__ import annotations

from functools import cache

from fastapi import APIRouter

from app import protocol
from app.server._models import ProtocolSchema

__all__ = ["router"]

router = APIRouter(prefix="/api/protocol", tags=["protocol"])


@cache
def _schema() -> ProtocolSchema:
    return ProtocolSchema(protocol_version=protocol.PROTOCOL_VERSION, **protocol.json_schemas())


@router.get("/schema", response_model=ProtocolSchema)
def protocol_schema() -> ProtocolSchema:
    """JSON Schema of every message on ``/ws`` (generated from ``app/protocol.py``): ``client``
    for what a client sends, ``server`` for what the server sends; the flow (hello first, one
    ack per command, heartbeats) is in ``app/protocol.py``'s docstring."""
    return _schema()
