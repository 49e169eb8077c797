"""Stamp synchronization for the lockstep graph (message_filters is not available here).

A node that needs one message from each of several topics for the same stamp keeps a
:class:`StampSync`: it files each decoded message under (stamp, key) and gets back the stamps
whose set is complete, in ascending order. Stamps at or before the last completed one are
dropped (replayed TRANSIENT_LOCAL history, duplicates), and the buffer is bounded.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Generic, TypeVar

T = TypeVar("T")


class StampSync(Generic[T]):
    """Collects items keyed by stamp (int ns) until every required key has arrived."""

    def __init__(self, keys: Iterable[str], max_pending: int = 1000) -> None:
        self.keys = frozenset(keys)
        if not self.keys:
            raise ValueError("StampSync needs at least one key")
        self.max_pending = max_pending
        self.last_done: int | None = None
        self._pending: dict[int, dict[str, T]] = {}
        self.dropped = 0

    def add(self, key: str, stamp_ns: int, item: T) -> list[tuple[int, dict[str, T]]]:
        """File ``item``; return the complete stamps (ascending) now ready, removing them.

        Results come strictly in stamp order. When a stamp completes, older stamps still
        incomplete are dropped: one lost message (realtime under load) must not stall the node
        for good. In lockstep a later stamp cannot complete before an earlier one (the plant
        publishes t_k+1 only after every node has finished t_k), so nothing is dropped there.
        """
        if key not in self.keys:
            raise KeyError(f"unknown key {key!r}; expected one of {sorted(self.keys)}")
        if self.last_done is not None and stamp_ns <= self.last_done:
            self.dropped += 1
            return []
        self._pending.setdefault(stamp_ns, {})[key] = item
        if len(self._pending) > self.max_pending:
            oldest = min(self._pending)
            del self._pending[oldest]
            self.dropped += 1
        ready: list[tuple[int, dict[str, T]]] = []
        complete = [st for st in sorted(self._pending) if self._pending[st].keys() >= self.keys]
        if not complete:
            return ready
        newest = complete[-1]
        for stamp in sorted(self._pending):
            if stamp > newest:
                break
            got = self._pending.pop(stamp)
            if got.keys() >= self.keys:
                ready.append((stamp, got))
            else:
                self.dropped += 1  # lost for good: a later stamp is already complete
        self.last_done = newest
        return ready

    def holds(self, key: str, stamp_ns: int) -> bool:
        """Whether an item for ``key`` at ``stamp_ns`` is already waiting (a second one would
        replace it: nodes reject it as a duplicate instead)."""
        got = self._pending.get(stamp_ns)
        return got is not None and key in got

    def skip_to(self, stamp_ns: int) -> None:
        """Treat every stamp up to ``stamp_ns`` as done (a restarted node resuming after
        ``stamp_ns``): their messages, replayed history, are dropped."""
        self.last_done = stamp_ns if self.last_done is None else max(self.last_done, stamp_ns)
        for old in [st for st in self._pending if st <= stamp_ns]:
            del self._pending[old]

    def missing(self) -> list[str]:
        """The keys the oldest pending stamp still lacks (sorted); every key when nothing is
        pending: what the node is waiting for."""
        if not self._pending:
            return sorted(self.keys)
        return sorted(self.keys - self._pending[min(self._pending)].keys())

    @property
    def pending(self) -> int:
        return len(self._pending)
