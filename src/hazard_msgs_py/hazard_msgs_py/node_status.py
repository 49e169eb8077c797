"""A node's own health on ``/diagnostics``: how many input messages it rejected, per reason.

:class:`RejectionCounter` counts rejections (:mod:`hazard_msgs_py.validate`) and says when to
log one: at most one warning per topic and reason every ``throttle_s`` seconds, telling how many
were dropped silently in between. :func:`encode_node_status` writes the counts as one
``DiagnosticStatus`` named after the node (``"plant"``, ``"observer"``, ``"guidance"``) with
KeyValues ``rejected_<reason>`` for every reason of :attr:`Reasons.ALL` and ``rejected_total``;
level OK while nothing was rejected, WARN after. Unexpected publishers of the node's inputs
(:mod:`hazard_msgs_py.peers`) make it ERROR, with ``unexpected_publishers`` (their number) and
one ``unexpected_publisher_<i>`` line each. These statuses have no ``hazard_guidance/``
prefix, so :func:`hazard_msgs_py.codecs.decode_diagnostics` (sensor health) skips them, and
:func:`decode_node_status` skips the sensor statuses. Nothing here imports rclpy.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Final

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from hazard_msgs_py.codecs import stamp_from_ns
from hazard_msgs_py.exceptions import CodecError
from hazard_msgs_py.validate import Reasons, Rejection

__all__ = ["KEY_PREFIX", "NODE_NAMES", "PEERS_KEY", "RejectionCounter", "decode_node_peers",
           "decode_node_status", "encode_node_status"]

NODE_NAMES: Final = ("plant", "observer", "guidance")
"""Names of the node statuses (the nodes' ROS names)."""
KEY_PREFIX: Final = "rejected_"
TOTAL_KEY: Final = KEY_PREFIX + "total"
PEERS_KEY: Final = "unexpected_publishers"
GAPS_KEY: Final = "reading_gaps"


class RejectionCounter:
    """Counts of rejected messages per reason, with throttled warning lines.

    ``clock`` gives seconds (monotonic; injectable for tests).
    """

    def __init__(self, node: str, throttle_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.node = node
        self.throttle_s = throttle_s
        self._clock = clock
        self.counts: dict[str, int] = dict.fromkeys(Reasons.ALL, 0)
        self.changed = False
        """True after a rejection until :meth:`status` is encoded again."""
        self.peers: tuple[str, ...] = ()
        """The node's current unexpected publishers, one line each (peers.PeerProblem)."""
        self.gaps: tuple[str, ...] = ()
        """The node's inputs in a gap now (stamped intake), one line each."""
        self._last_warn: dict[tuple[str, str], float] = {}
        self._silent: dict[tuple[str, str], int] = {}

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def add(self, topic: str, rejection: Rejection) -> str | None:
        """Count ``rejection`` of a message on ``topic``; return the warning line to log, or
        None while that topic and reason are throttled."""
        self.counts[rejection.reason] = self.counts.get(rejection.reason, 0) + 1
        self.changed = True
        key = (topic, rejection.reason)
        now = self._clock()
        last = self._last_warn.get(key)
        if last is not None and now - last < self.throttle_s:
            self._silent[key] = self._silent.get(key, 0) + 1
            return None
        self._last_warn[key] = now
        silent = self._silent.pop(key, 0)
        more = f" ({silent} more like it since the last warning)" if silent else ""
        return f"dropped a bad message on {topic}: {rejection}{more}"

    def set_peers(self, lines: Sequence[str]) -> None:
        """Replace the current unexpected publishers (an empty list: none any more)."""
        self.peers = tuple(lines)
        self.changed = True

    def set_gaps(self, lines: Sequence[str]) -> None:
        """Replace the inputs currently in a gap (an empty list: none any more)."""
        self.gaps = tuple(lines)
        self.changed = True

    def status(self, stamp_ns: int) -> DiagnosticArray:
        """The counts as a DiagnosticArray stamped ``stamp_ns``; clears :attr:`changed`."""
        self.changed = False
        return encode_node_status(self.node, self.counts, stamp_ns, self.peers, self.gaps)


def encode_node_status(node: str, counts: Mapping[str, int], stamp_ns: int,
                       peers: Sequence[str] = (), gaps: Sequence[str] = ()) -> DiagnosticArray:
    """One DiagnosticStatus named ``node``: KeyValues ``rejected_<reason>`` (every reason of
    :attr:`Reasons.ALL`, 0 when absent from ``counts``) and ``rejected_total``; with
    ``gaps`` (inputs without a reading for too long, one line each) at least WARN,
    ``reading_gaps`` and ``reading_gap_<i>``; with ``peers`` (unexpected publishers, one
    line each) level ERROR, ``unexpected_publishers`` and ``unexpected_publisher_<i>``."""
    full = {reason: int(counts.get(reason, 0)) for reason in Reasons.ALL}
    total = sum(full.values())
    status = DiagnosticStatus()
    status.name = node
    status.hardware_id = ""
    status.level = DiagnosticStatus.OK if total == 0 else DiagnosticStatus.WARN
    if total == 0:
        status.message = "no input message rejected"
    else:
        parts = ", ".join(f"{reason} {n}" for reason, n in full.items() if n)
        status.message = f"rejected {total} input message(s): {parts}"
    if gaps:
        status.level = max(status.level, DiagnosticStatus.WARN)
        status.message = f"{len(gaps)} input(s) in a gap: {gaps[0]}; {status.message}"
    if peers:
        status.level = DiagnosticStatus.ERROR
        status.message = f"{len(peers)} unexpected publisher(s): {peers[0]}; {status.message}"
    status.values = [KeyValue(key=KEY_PREFIX + reason, value=str(n)) for reason, n in full.items()]
    status.values.append(KeyValue(key=TOTAL_KEY, value=str(total)))
    if gaps:
        status.values.append(KeyValue(key=GAPS_KEY, value=str(len(gaps))))
        status.values += [KeyValue(key=f"reading_gap_{i}", value=line)
                          for i, line in enumerate(gaps)]
    if peers:
        status.values.append(KeyValue(key=PEERS_KEY, value=str(len(peers))))
        status.values += [KeyValue(key=f"unexpected_publisher_{i}", value=line)
                          for i, line in enumerate(peers)]
    msg = DiagnosticArray()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.status = [status]
    return msg


def decode_node_status(msg: DiagnosticArray,
                       names: tuple[str, ...] = NODE_NAMES) -> dict[str, dict[str, int]]:
    """The rejection counts of the node statuses in ``msg``: node -> reason -> count (without
    ``total``). Statuses with other names (sensor health) are skipped.

    Raises:
        CodecError: a node status has a ``rejected_*`` value that is not an integer.
    """
    out: dict[str, dict[str, int]] = {}
    for status in msg.status:
        name = str(status.name)
        if name not in names:
            continue
        counts: dict[str, int] = {}
        for kv in status.values:
            key = str(kv.key)
            if not key.startswith(KEY_PREFIX) or key == TOTAL_KEY:
                continue
            try:
                counts[key[len(KEY_PREFIX):]] = int(kv.value)
            except ValueError as exc:
                raise CodecError(f"node status {name!r} key {key!r} is {kv.value!r}, "
                                 "not an integer") from exc
        out[name] = counts
    return out


def decode_node_peers(msg: DiagnosticArray,
                      names: tuple[str, ...] = NODE_NAMES) -> dict[str, list[str]]:
    """The unexpected publishers each node status in ``msg`` reports (node -> lines; an empty
    list for a node that reports none)."""
    out: dict[str, list[str]] = {}
    for status in msg.status:
        name = str(status.name)
        if name in names:
            out[name] = [str(kv.value) for kv in status.values
                         if str(kv.key).startswith("unexpected_publisher_")]
    return out
