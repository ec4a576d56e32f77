"""``/ws``: the protocol endpoint (hello first, then commands in, acks and telemetry out).

Every loop here is bounded: the hello must come within ``hello_timeout_s``; a frame larger than
``max_frame_bytes`` never gets here (uvicorn refuses it, 1009, before reading it); a client that
does not hold control is paced to ``max_frames_per_s`` (its frames wait in its own socket, so a
flood costs the event loop no more than that), while the controller's frames, its heartbeats
first of all, are handled the moment they come. Whatever a frame holds, it gets one typed
refusal and never a traceback.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from app import protocol
from app.server._clients import ClientSession
from app.server._deps import HubDep

__all__ = ["router"]

logger = logging.getLogger(__name__)

router = APIRouter(tags=["websocket"])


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


class _Pace:
    """A token bucket: ``rate`` frames a second, bursts of up to one second's worth."""

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.tokens = rate
        self.last = time.monotonic()

    async def wait(self) -> None:
        now = time.monotonic()
        self.tokens = min(self.rate, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens < 1.0:
            await asyncio.sleep((1.0 - self.tokens) / self.rate)
            self.tokens = 1.0
            self.last = time.monotonic()
        self.tokens -= 1.0


async def _refuse(websocket: WebSocket, refusal: protocol.HelloRefused) -> None:
    with contextlib.suppress(Exception):
        await websocket.send_text(protocol.encode(refusal))
        await websocket.close(code=protocol.CLOSE_REFUSED)


@router.websocket("/ws")
async def protocol_socket(websocket: WebSocket, hub: HubDep) -> None:
    """One client: check its hello, then handle its frames in order until it leaves."""
    timeout = hub.settings.hello_timeout_s
    await websocket.accept()
    try:
        first = await asyncio.wait_for(_receive_frame(websocket), timeout=timeout)
    except (TimeoutError, WebSocketDisconnect):
        first = None
        await _refuse(websocket, protocol.HelloRefused(
            code=protocol.RefusalCode.HELLO_REQUIRED, message=f"send a hello within {timeout} s"))
    if first is None:
        return
    address = websocket.client.host if websocket.client is not None else "?"
    try:
        client = hub.connect(websocket, first, address)
    except Exception as exc:  # a bug must not become a traceback per frame; say what happened
        logger.exception("hello from %s failed", address)
        client = protocol.HelloRefused(code="internal_error",
                                       message=f"the server failed on the hello: "
                                       f"{type(exc).__name__}")
    if isinstance(client, protocol.HelloRefused):
        await _refuse(websocket, client)
        return
    await _serve(websocket, hub, client)


async def _serve(websocket: WebSocket, hub: HubDep, client: ClientSession) -> None:
    pace = _Pace(hub.settings.max_frames_per_s)
    try:
        while True:
            frame = await _receive_frame(websocket)
            if frame is None:
                break
            if not client.controller:
                await pace.wait()
            hub.handle_frame(client, frame)
    except (WebSocketDisconnect, RuntimeError) as exc:
        logger.debug("%s: socket closed (%s)", client.client_id, exc)
    finally:
        await hub.disconnect(client)
