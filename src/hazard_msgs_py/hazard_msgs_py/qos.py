"""QoS profiles of the contract.

Importing this module imports ``rclpy.qos`` but never calls ``rclpy.init()``; the profiles are
plain :class:`rclpy.qos.QoSProfile` values, passed to ``create_publisher`` /
``create_subscription`` by the nodes (which take them from their caller, as in ros2/demos).
Every policy is set explicitly, so an rmw or rclpy default change cannot alter the contract.
"""

from __future__ import annotations

from typing import Final

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

__all__ = ["CLOCK", "DIAGNOSTICS", "LOCKSTEP", "STREAM"]

LOCKSTEP: Final[QoSProfile] = QoSProfile(  # type: ignore[no-untyped-call]
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    liveliness=LivelinessPolicy.AUTOMATIC,
)
"""Measurements, fields (truth, estimate, error), commands, L2 error and odometry.

RELIABLE because a lost message stalls the lockstep cycle (each node waits for all inputs of
one stamp); depth 100 gives a slow subscriber 100 cycles of slack before the writer drops;
TRANSIENT_LOCAL so a node that is discovered late still gets the first cycles (no start-up
race between three processes); the nodes key everything by stamp and drop stamps they have
already passed, so replayed history is harmless.
"""

CLOCK: Final[QoSProfile] = QoSProfile(  # type: ignore[no-untyped-call]
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    liveliness=LivelinessPolicy.AUTOMATIC,
)
"""``/clock`` publisher (and recorders that want every tick).

rclpy's ``TimeSource`` (rclpy 7.1.6, ``time_source.py``) subscribes to ``/clock`` with
``QoSProfile(depth=1, reliability=BEST_EFFORT)`` (VOLATILE), like rclcpp's ``ClockQoS``. A
RELIABLE, VOLATILE publisher matches that BEST_EFFORT, VOLATILE subscriber, and also serves
RELIABLE subscribers, so ``use_sim_time`` nodes and bag recorders both receive the clock.
"""

STREAM: Final[QoSProfile] = QoSProfile(  # type: ignore[no-untyped-call]
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    liveliness=LivelinessPolicy.AUTOMATIC,
)
"""Small per-step records (``/observer/l2_error``, ``/diagnostics``): RELIABLE, KEEP_LAST
1000, TRANSIENT_LOCAL. The writer keeps the last 1000 (about 1 s of a lockstep run, well under
a MB) so a recorder that is discovered late or falls behind still gets every cycle; a
TRANSIENT_LOCAL writer also serves the usual VOLATILE subscribers of these topics.
"""

DIAGNOSTICS: Final[QoSProfile] = STREAM
"""``/diagnostics``: the :data:`STREAM` profile."""
