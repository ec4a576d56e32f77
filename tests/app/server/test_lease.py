"""The control lease rules, with an explicit clock."""

from __future__ import annotations

import pytest

from app.server._lease import ControlLease, LeaseRefused


def test_token_is_required_and_only_one_holder() -> None:
    lease = ControlLease("secret-token", timeout_s=0.5)
    with pytest.raises(LeaseRefused) as caught:
        lease.acquire("a", "wrong", now_s=0.0)
    assert caught.value.code == "bad_token"
    assert lease.holder is None
    lease.acquire("a", "secret-token", now_s=0.0)
    with pytest.raises(LeaseRefused) as caught:
        lease.acquire("b", "secret-token", now_s=0.1)
    assert caught.value.code == "lease_taken"
    assert lease.holder == "a"


def test_silence_expires_the_lease_and_renewal_keeps_it() -> None:
    lease = ControlLease("secret-token", timeout_s=0.5)
    lease.acquire("a", "secret-token", now_s=0.0)
    assert lease.renew("a", now_s=0.4)
    assert not lease.renew("b", now_s=0.4)
    assert lease.expire(now_s=0.85) is None
    assert lease.expire(now_s=0.95) == "a"
    assert lease.holder is None
    lease.acquire("b", "secret-token", now_s=1.0)
    assert lease.is_holder("b")
    assert not lease.release("a")
    assert lease.release("b")
    assert lease.holder is None
