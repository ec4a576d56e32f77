"""The control lease: one client commands, the others watch.

Pure bookkeeping (no I/O, no clock of its own): the hub passes ``now`` in seconds from a monotonic
clock, so the rules are tested without sleeping.
"""

from __future__ import annotations

import hmac
import logging
from dataclasses import dataclass

__all__ = ["ControlLease", "LeaseRefused", "token_matches"]

logger = logging.getLogger(__name__)


def token_matches(given: str | None, token: str) -> bool:
    """Whether ``given`` is the control ``token`` (compared in constant time)."""
    return given is not None and hmac.compare_digest(given.encode(), token.encode())


class LeaseRefused(Exception):
    """The lease cannot be granted; ``code`` is a protocol refusal code."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass
class _Holder:
    client_id: str
    last_seen_s: float


class ControlLease:
    """Who holds control, and since when it has been silent.

    Parameters
    ----------
    token : the control token (compared in constant time).
    timeout_s : silence after which the holder loses the lease [s].
    """

    def __init__(self, token: str, timeout_s: float) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self._token = token
        self._timeout_s = timeout_s
        self._holder: _Holder | None = None

    @property
    def holder(self) -> str | None:
        """Client id of the controller, or ``None`` when nobody controls."""
        return self._holder.client_id if self._holder else None

    def token_ok(self, token: str | None) -> bool:
        """Whether ``token`` is the control token."""
        return token_matches(token, self._token)

    def acquire(self, client_id: str, token: str | None, now_s: float) -> None:
        """Grant the lease to ``client_id``; raise :class:`LeaseRefused` if the token is wrong or
        another client holds it. Re-acquiring one's own lease renews it."""
        if not self.token_ok(token):
            raise LeaseRefused("bad_token", "control needs the token the server printed at start")
        if self._holder is not None and self._holder.client_id != client_id:
            raise LeaseRefused("lease_taken", "another client holds control; you are observing")
        self._holder = _Holder(client_id, now_s)
        logger.info("control lease granted to %s", client_id)

    def renew(self, client_id: str, now_s: float) -> bool:
        """Note a message from ``client_id``; return whether it holds the lease."""
        if self._holder is None or self._holder.client_id != client_id:
            return False
        self._holder.last_seen_s = now_s
        return True

    def is_holder(self, client_id: str) -> bool:
        """Whether ``client_id`` holds control."""
        return self._holder is not None and self._holder.client_id == client_id

    def release(self, client_id: str) -> bool:
        """Free the lease if ``client_id`` holds it; return whether it did."""
        if self.is_holder(client_id):
            self._holder = None
            logger.info("control lease released by %s", client_id)
            return True
        return False

    def expire(self, now_s: float) -> str | None:
        """Free the lease if its holder has been silent longer than the timeout; return that
        client's id, or ``None`` when nothing expired."""
        if self._holder is None or now_s - self._holder.last_seen_s <= self._timeout_s:
            return None
        client_id = self._holder.client_id
        self._holder = None
        logger.warning("control lease of %s expired (no heartbeat for %.2f s)", client_id,
                       self._timeout_s)
        return client_id
