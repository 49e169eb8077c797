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

from hazard_msgs_py.names import Topics

__all__ = ["CLOCK", "COMMANDS", "DIAGNOSTICS", "FIELDS", "LOCKSTEP", "ODOMETRY_IN", "READINGS",
           "STREAM", "for_topic"]


def _reliable(depth: int, durability: DurabilityPolicy) -> QoSProfile:
    """RELIABLE, KEEP_LAST ``depth``, automatic liveliness, every policy explicit."""
    profile: QoSProfile = QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
        liveliness=LivelinessPolicy.AUTOMATIC,
    )
    return profile


LOCKSTEP: Final[QoSProfile] = _reliable(1000, DurabilityPolicy.TRANSIENT_LOCAL)
"""Measurements, commands and odometry (small messages, every step).

RELIABLE because a lost message stalls the lockstep cycle (each node waits for all inputs of
one stamp). KEEP_LAST 1000: a reliable KEEP_LAST writer drops samples a reader has not yet
acknowledged once that many newer ones exist, so this is how far a slow listener (a recorder,
a test probe, a loaded machine) may lag before it loses data; 1000 is a whole 10 s paper run.
TRANSIENT_LOCAL so a node that is discovered late still gets the first cycles (no start-up
race between three processes); the nodes key everything by stamp and drop stamps they have
already passed, so replayed history is harmless.
"""

COMMANDS: Final[QoSProfile] = _reliable(1000, DurabilityPolicy.VOLATILE)
"""``<sensor>/cmd_vel``: RELIABLE, KEEP_LAST 1000, VOLATILE.

VOLATILE because an old command must never reach a vehicle: a subscriber that matches late
(a vehicle stack started after the guidance, a restarted controller) gets only the commands
published after it matched, never the writer's history. KEEP_LAST 1000 as :data:`LOCKSTEP`: how
far a matched but slow reader (the plant, a recorder) may lag before it loses commands. A
VOLATILE writer matches VOLATILE readers only, so every cmd_vel subscriber uses this profile
(or any VOLATILE one). Who must see the first commands is matched before they go out: the
guidance holds its commands until each cmd_vel has ``min_command_subscribers`` subscribers,
and the plant starts only once it has the guidance's cmd_vel writers.
"""

ODOMETRY_IN: Final[QoSProfile] = QoSProfile(  # type: ignore[no-untyped-call]
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
    liveliness=LivelinessPolicy.AUTOMATIC,
)
"""The guidance's ``<sensor>/odom`` subscription: BEST_EFFORT, KEEP_LAST 10, VOLATILE, which
matches every odometry writer (the plant's RELIABLE TRANSIENT_LOCAL one, and a vehicle stack's
BEST_EFFORT sensor-data or RELIABLE VOLATILE one). The guidance needs only the newest pose and
its age, so a lost sample costs nothing and old history is of no use."""

FIELDS: Final[QoSProfile] = _reliable(100, DurabilityPolicy.TRANSIENT_LOCAL)
"""Fields (``/plant/field``, ``/observer/estimate``, ``/observer/error``): as
:data:`LOCKSTEP` but KEEP_LAST 100, because a grid is large (22 x 22 nodes: 15 kB; 101 x 101:
326 kB, so 100 of them are 33 MB of writer history)."""

CLOCK: Final[QoSProfile] = _reliable(10, DurabilityPolicy.VOLATILE)
"""``/clock`` publisher (and recorders that want every tick).

rclpy's ``TimeSource`` (rclpy 7.1.6, ``time_source.py``) subscribes to ``/clock`` with
``QoSProfile(depth=1, reliability=BEST_EFFORT)`` (VOLATILE), like rclcpp's ``ClockQoS``. A
RELIABLE, VOLATILE publisher matches that BEST_EFFORT, VOLATILE subscriber, and also serves
RELIABLE subscribers, so ``use_sim_time`` nodes and bag recorders both receive the clock.
"""

STREAM: Final[QoSProfile] = _reliable(5000, DurabilityPolicy.TRANSIENT_LOCAL)
"""Small per-step records (``/observer/l2_error``, ``/diagnostics``): RELIABLE, KEEP_LAST
5000, TRANSIENT_LOCAL. The writer keeps the last 5000 (a few MB at most) so a recorder that is
discovered late or falls behind still gets every cycle of a run; a TRANSIENT_LOCAL writer also
serves the usual VOLATILE subscribers of these topics.
"""

READINGS: Final[QoSProfile] = QoSProfile(  # type: ignore[no-untyped-call]
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE, liveliness=LivelinessPolicy.AUTOMATIC)
"""The stamped intake's subscription to readings from any source: BEST_EFFORT and VOLATILE
match every publisher (a driver's sensor-data QoS, a reliable or transient-local one alike),
KEEP_LAST 100 absorbs a burst between two executor wakes. A reading that is lost is simply
not injected: the estimate runs on the model there."""

DIAGNOSTICS: Final[QoSProfile] = STREAM
"""``/diagnostics``: the :data:`STREAM` profile."""


def for_topic(name: str) -> QoSProfile | None:
    """The profile of a topic of the contract (the one its publisher offers), None for any
    other: :data:`CLOCK`, :data:`FIELDS` for the three fields, :data:`STREAM` for the L2
    norms and diagnostics, :data:`LOCKSTEP` for each sensor's measurement and odom,
    :data:`COMMANDS` for cmd_vel."""
    fixed = {Topics.CLOCK: CLOCK, Topics.PLANT_FIELD: FIELDS, Topics.OBSERVER_ESTIMATE: FIELDS,
             Topics.OBSERVER_ERROR: FIELDS, Topics.OBSERVER_VARIANCE: FIELDS,
             Topics.OBSERVER_L2_ERROR: STREAM,
             Topics.DIAGNOSTICS: DIAGNOSTICS}
    name = Topics.contract_name(name) or name  # under any namespace
    if name in fixed:
        return fixed[name]
    per_sensor = Topics.sensor_of(name)
    if per_sensor is None:
        return None
    return COMMANDS if per_sensor[1] == "cmd_vel" else LOCKSTEP
