"""The player: a node that publishes a bag's messages on their topics, in recorded order and
with recorded timing, as ``ros2 bag play`` does.

    hazard bag play PATH [--rate R] [--topics T ...] [--start-offset S] [--loop]
                         [--wait-for-subscribers N|TOPIC=N ... [--wait-timeout S]]
                         [--domain-id D]
    ros2 run hazard_bag player PATH [same options]

Messages go out serialized, exactly as recorded, each at its log time (relative to the first
played one, minus ``--start-offset``) divided by ``--rate``. ``/clock`` is always played when
the bag has it (even with ``--topics``), so ``use_sim_time`` nodes follow the bag's sim time.
Each topic is offered with its recorded reliability and durability (rosbag2's rule) and
KEEP_LAST depth = its message count (at most 1000), so a TRANSIENT_LOCAL subscriber that
joins late still gets what was played. ``--wait-for-subscribers N`` holds the start until
every played topic has N matched subscriptions (a replay into freshly started nodes);
``TOPIC=N`` asks N of one topic.
At the end the player waits (up to 5 s) for reliable subscribers to acknowledge everything.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from hazard_bag.errors import BagError
from hazard_bag.profiles import offer_for_playback
from hazard_bag.reader import Bag, BagMessage, message_class, open_bag

CLOCK = "/clock"
MAX_DEPTH = 1000


def played_topics(bag: Bag, topics: Sequence[str] | None) -> list[str]:
    """The topics to play: ``topics`` (each must be in the bag) plus /clock, or all."""
    if not topics:
        return sorted(bag.topics)
    missing = [t for t in topics if t not in bag.topics]
    if missing:
        raise BagError(f"{bag.file}: --topics {missing[0]}: not in the bag; it has "
                       + ", ".join(sorted(bag.topics)))
    chosen = list(dict.fromkeys(topics))
    if CLOCK in bag.topics and CLOCK not in chosen:
        chosen.append(CLOCK)
    return chosen


def schedule(messages: Sequence[BagMessage], start_offset_s: float,
             rate: float) -> list[tuple[float, BagMessage]]:
    """(seconds after the start of playback, message) for the messages at or after
    ``start_offset_s`` into the bag, in recorded order."""
    if not messages:
        return []
    t0 = messages[0].log_time_ns + round(start_offset_s * 1e9)
    return [((m.log_time_ns - t0) / 1e9 / rate, m) for m in messages if m.log_time_ns >= t0]


def play(args: argparse.Namespace) -> int:
    """Run the player with the options of ``hazard bag play`` (see the module docstring)."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.utilities import try_shutdown

    bag = open_bag(args.path)
    topics = played_topics(bag, args.topics)
    classes = {t: message_class(bag.file, t, bag.topics[t].type) for t in topics}
    messages = list(bag.messages(topics))
    plan = schedule(messages, args.start_offset, args.rate)
    if not plan:
        raise BagError(f"{bag.file}: nothing to play after --start-offset {args.start_offset} "
                       f"s (the bag lasts {bag.duration_s:.3f} s)")
    domain = args.domain_id if args.domain_id is not None else int(
        os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    rclpy.init(args=[], domain_id=domain)
    node = Node("player")
    log = node.get_logger()
    try:
        pubs: dict[str, Any] = {}
        for t in topics:
            depth = max(1, min(MAX_DEPTH, bag.topics[t].count))
            pubs[t] = node.create_publisher(classes[t], t,
                                            offer_for_playback(bag.topics[t].profiles, depth))
        if bag.damage:
            log.warning(f"player: {bag.file} is damaged ({bag.damage}); playing the "
                        f"{bag.recovered} messages before the damage")
        wanted = {t: args.wait_for_subscribers.get(t, args.wait_for_subscribers.get("", 0))
                  for t in pubs}
        unknown = [t for t in args.wait_for_subscribers if t and t not in pubs]
        if unknown:
            raise BagError(f"{bag.file}: --wait-for-subscribers {unknown[0]}: not a played "
                           "topic")
        if any(wanted.values()) and not _wait_for_subscribers(node, pubs, wanted,
                                                              args.wait_timeout):
            return 1
        log.info(f"player: {len(plan)} messages on {len(topics)} topics from {bag.file} "
                 f"at rate {args.rate:g}")
        while True:
            start = time.monotonic()
            for due, m in plan:
                delay = start + due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                pubs[m.topic].publish(m.data)
            if not args.loop:
                break
        deadline = time.monotonic() + 5.0
        for p in pubs.values():
            p.wait_for_all_acked(Duration(
                seconds=max(0.0, deadline - time.monotonic())))
        log.info(f"player: done ({len(plan)} messages)")
        return 0
    except KeyboardInterrupt:  # Ctrl-C is how a --loop ends: a normal stop
        log.info("player: stopped")
        return 0
    finally:
        node.destroy_node()
        try_shutdown()


def _wait_for_subscribers(node: Any, pubs: dict[str, Any], wanted: dict[str, int],
                          timeout: float) -> bool:
    log = node.get_logger()
    deadline = time.monotonic() + timeout
    next_log = time.monotonic() + 5.0
    while True:
        short = {t: p.get_subscription_count() for t, p in pubs.items()
                 if p.get_subscription_count() < wanted[t]}
        if not short:
            return True
        now = time.monotonic()
        if now > deadline:
            log.error(f"player: gave up after {timeout:g} s waiting for subscribers on "
                      + ", ".join(f"{t} (has {c} of {wanted[t]})" for t, c in short.items()))
            return False
        if now > next_log:
            next_log = now + 5.0
            log.info("player: waiting for subscribers on " + ", ".join(short))
        time.sleep(0.02)


def main(args: Sequence[str] | None = None) -> None:
    """``ros2 run hazard_bag player PATH [options]`` (ROS arguments are ignored)."""
    from hazard_bag.cli import main as cli_main

    argv = list(sys.argv[1:] if args is None else args)
    if "--ros-args" in argv:
        argv = argv[:argv.index("--ros-args")]
    sys.exit(cli_main(["bag", "play", *argv]))


if __name__ == "__main__":
    main()
