"""StampSync: the lockstep buffer that pairs one message per topic by stamp."""

from __future__ import annotations

import pytest

from hazard_msgs_py.sync import StampSync


def test_releases_a_stamp_once_every_key_is_in() -> None:
    s: StampSync[int] = StampSync(["a", "b"])
    assert s.add("a", 10, 1) == []
    assert s.add("b", 10, 2) == [(10, {"a": 1, "b": 2})]
    assert s.pending == 0 and s.last_done == 10


def test_results_come_in_stamp_order_and_old_stamps_are_dropped() -> None:
    s: StampSync[str] = StampSync(["a", "b"])
    s.add("a", 20, "a20")
    s.add("a", 10, "a10")
    assert s.add("b", 10, "b10") == [(10, {"a": "a10", "b": "b10"})]
    assert s.add("b", 20, "b20") == [(20, {"a": "a20", "b": "b20"})]
    assert s.add("a", 10, "replayed") == [] and s.dropped == 1  # history replay, duplicate


def test_a_lost_message_does_not_stall_later_stamps() -> None:
    s: StampSync[int] = StampSync(["a", "b"])
    s.add("a", 10, 1)  # b's stamp-10 message is lost
    s.add("a", 20, 2)
    assert s.add("b", 20, 3) == [(20, {"a": 2, "b": 3})]
    assert s.dropped == 1 and s.pending == 0


def test_buffer_is_bounded_and_keys_are_checked() -> None:
    s: StampSync[int] = StampSync(["a", "b"], max_pending=3)
    for k in range(5):
        s.add("a", k, k)
    assert s.pending == 3
    with pytest.raises(KeyError, match="unknown key 'c'"):
        s.add("c", 1, 0)
    with pytest.raises(ValueError):
        StampSync([])
