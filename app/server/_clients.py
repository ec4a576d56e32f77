"""One connected WebSocket client: its role and its outbox.

Each client has its own bounded outbox drained by its own sender task, so a slow client never
delays the others or the hub. Telemetry frames are dropped for a client whose outbox is full;
replies (acks, previews, lease changes) are never dropped — a client that cannot take them is
disconnected.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from dataclasses import dataclass, field

from starlette.websockets import WebSocket

__all__ = ["ClientSession"]

logger = logging.getLogger(__name__)


@dataclass(eq=False)
class ClientSession:
    """A client connected on ``/ws``.

    ``authenticated`` is true once the client showed the control token (it may then stop the
    robot even while observing); ``controller`` is true while it holds the lease.
    """

    client_id: str
    websocket: WebSocket
    name: str = ""
    authenticated: bool = False
    address: str = "?"
    """The peer's IP address (wrong tokens are counted per address)."""
    bad_tokens: int = 0
    controller: bool = False
    outbox: asyncio.Queue[str] = field(default_factory=lambda: asyncio.Queue(maxsize=256))
    telemetry_dropped: int = 0
    _sender: asyncio.Task[None] | None = None

    def send_reply(self, text: str) -> None:
        """Queue a reply that must arrive; a client too slow to take it is dropped."""
        try:
            self.outbox.put_nowait(text)
        except asyncio.QueueFull:
            logger.warning("client %s does not read its replies; closing", self.client_id)
            self.close_soon()

    def send_telemetry(self, text: str) -> None:
        """Queue a telemetry frame unless the outbox is over half full (then drop it)."""
        if self.outbox.qsize() > self.outbox.maxsize // 2:
            self.telemetry_dropped += 1
            return
        self.outbox.put_nowait(text)

    def start_sender(self) -> None:
        """Start the task that drains the outbox into the socket."""
        self._sender = asyncio.get_running_loop().create_task(self._drain(),
                                                              name=f"send-{self.client_id}")

    async def stop_sender(self) -> None:
        """Stop the sender task (pending frames are discarded)."""
        if self._sender is not None:
            self._sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._sender
            self._sender = None

    def close_soon(self) -> None:
        """Close the socket from the event loop without waiting."""
        asyncio.get_running_loop().create_task(self._close())

    async def _close(self) -> None:
        with contextlib.suppress(Exception):
            await self.websocket.close(code=1008)

    async def _drain(self) -> None:
        try:
            while True:
                text = await self.outbox.get()
                await self.websocket.send_text(text)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # the socket went away; the receive loop notices and cleans up
            logger.debug("sender of %s stopped: %s", self.client_id, exc)
