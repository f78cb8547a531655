"""Lockstep step/ack and digest payloads round-trip and reject malformed input."""

from __future__ import annotations

import pytest

from mavlink_bridge import lockstep as ls


def test_step_round_trip_keeps_exact_time() -> None:
    s = ls.Step(step=7, time_s=10.0 / 3.0 + 2 ** 0.5, state=ls.STATE_FLYING, cell=(3, 4),
                next_cell=(4, 5), total_reports=123, sysid=9)
    assert ls.decode(ls.encode_step(s)) == s


def test_ack_round_trip() -> None:
    assert ls.decode(ls.encode_ack(ls.Ack(42))) == ls.Ack(42)
    assert len(ls.encode_ack(ls.Ack(42))) == 6   # without a wake-up time: as before
    assert ls.decode(ls.encode_ack(ls.Ack(42, 12.25))) == ls.Ack(42, 12.25)


def test_digest_splits_and_round_trips() -> None:
    held = tuple((o, o * 10, o * 10 + o % 3) for o in range(1, 60))
    payloads = ls.encode_digests(ls.Digest(3, held))
    assert len(payloads) == 5 and all(len(p) <= 128 for p in payloads)
    got: list[tuple[int, int, int]] = []
    for p in payloads:
        d = ls.decode(p)
        assert isinstance(d, ls.Digest) and d.sender == 3
        got += d.held
    assert tuple(got) == held


def test_empty_digest_is_one_payload() -> None:
    (p,) = ls.encode_digests(ls.Digest(1, ()))
    assert ls.decode(p) == ls.Digest(1, ())


@pytest.mark.parametrize("payload", [b"", b"\x02\x01", b"\x01\x09abc",
                                     ls.encode_ack(ls.Ack(1))[:-1],
                                     ls.encode_digests(ls.Digest(1, ((1, 2, 3),)))[0] + b"\x00"])
def test_malformed_rejected(payload: bytes) -> None:
    with pytest.raises(ls.LockstepDecodeError):
        ls.decode(payload)
