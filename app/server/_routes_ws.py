"""``/ws``: the protocol endpoint (hello first, then commands in, acks and telemetry out)."""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from app import protocol
from app.server._deps import HubDep

__all__ = ["router"]

logger = logging.getLogger(__name__)

router = APIRouter(tags=["websocket"])

_HELLO_TIMEOUT_S = 5.0


async def _receive_frame(websocket: WebSocket) -> str | bytes | None:
    """The next text or binary frame, or ``None`` once the client has gone."""
    event = await websocket.receive()
    if event["type"] == "websocket.disconnect":
        return None
    text: str | None = event.get("text")
    if text is not None:
        return text
    data: bytes | None = event.get("bytes")
    return data if data is not None else b""


@router.websocket("/ws")
async def protocol_socket(websocket: WebSocket, hub: HubDep) -> None:
    """One client: check its hello, then handle its frames in order until it leaves."""
    await websocket.accept()
    try:
        first = await asyncio.wait_for(_receive_frame(websocket), timeout=_HELLO_TIMEOUT_S)
    except (TimeoutError, WebSocketDisconnect):
        first = None
        with contextlib.suppress(Exception):
            await websocket.send_text(protocol.encode(protocol.HelloRefused(
                code=protocol.RefusalCode.HELLO_REQUIRED,
                message=f"send a hello within {_HELLO_TIMEOUT_S} s")))
            await websocket.close(code=protocol.CLOSE_REFUSED)
    if first is None:
        return
    client = hub.connect(websocket, first)
    if isinstance(client, protocol.HelloRefused):
        with contextlib.suppress(Exception):
            await websocket.send_text(protocol.encode(client))
            await websocket.close(code=protocol.CLOSE_REFUSED)
        return
    try:
        while True:
            frame = await _receive_frame(websocket)
            if frame is None:
                break
            hub.handle_frame(client, frame)
    except (WebSocketDisconnect, RuntimeError) as exc:
        logger.debug("%s: socket closed (%s)", client.client_id, exc)
    finally:
        await hub.disconnect(client)
