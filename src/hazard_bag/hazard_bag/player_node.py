"""The player: a node that publishes a bag's messages on their topics, in recorded order and
with recorded timing, as ``ros2 bag play`` does.

    hazard bag play PATH [--rate R] [--topics T ...] [--start-offset S] [--loop]
                         [--max-gap S] [--wait-for-subscribers N|TOPIC=N ... [--wait-timeout S]]
                         [--domain-id D]
    ros2 run hazard_bag player PATH [same options]

Messages go out serialized, exactly as recorded, each at its log time (relative to the first
played one, minus ``--start-offset``) divided by ``--rate``; a wait between two messages
longer than ``--max-gap`` s (default 5) is cut to it, and the cuts are logged, so a damaged
or odd log time (+1e18 ns) does not stall playback. ``/clock`` is always played when
the bag has it (even with ``--topics``), so ``use_sim_time`` nodes follow the bag's sim time.
Each topic is offered with its recorded reliability and durability (rosbag2's rule) and
KEEP_LAST depth = its message count (at most 1000), so a TRANSIENT_LOCAL subscriber that
joins late still gets what was played. ``--wait-for-subscribers N`` holds the start until
every played topic has N matched subscriptions (a replay into freshly started nodes);
``TOPIC=N`` asks N of one topic.
At the end the player waits (up to 5 s) for reliable subscribers to acknowledge everything.
SIGINT (Ctrl-C, how a ``--loop`` ends) stops it with exit 0; SIGTERM stops it at once,
mid-wait, with exit 143.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Sequence
from types import FrameType
from typing import Any

from hazard_bag.errors import BagError, Terminated
from hazard_bag.profiles import offer_for_playback
from hazard_bag.reader import Bag, BagMessage, message_class, open_bag

CLOCK = "/clock"
MAX_DEPTH = 1000
EXIT_TERMINATED = 143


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


def schedule(messages: Sequence[BagMessage], start_offset_s: float, rate: float,
             max_gap_s: float = math.inf
             ) -> tuple[list[tuple[float, BagMessage]], list[float]]:
    """(seconds after the start of playback, message) for the messages at or after
    ``start_offset_s`` into the bag, in recorded order, and the playback gaps (s) that were
    cut to ``max_gap_s``. A message logged before the previous one goes out right after it."""
    if not messages:
        return [], []
    t0 = messages[0].log_time_ns + round(start_offset_s * 1e9)
    plan: list[tuple[float, BagMessage]] = []
    cut: list[float] = []
    due, prev = 0.0, None
    for m in messages:
        if m.log_time_ns < t0:
            continue
        if prev is not None:
            gap = max(0, m.log_time_ns - prev) / 1e9 / rate
            if gap > max_gap_s:
                cut.append(gap)
                gap = max_gap_s
            due += gap
        else:
            due = (m.log_time_ns - t0) / 1e9 / rate
            if due > max_gap_s:
                cut.append(due)
                due = max_gap_s
        prev = max(prev, m.log_time_ns) if prev is not None else m.log_time_ns
        plan.append((due, m))
    return plan, cut


def play(args: argparse.Namespace) -> int:
    """Run the player with the options of ``hazard bag play`` (see the module docstring)."""
    def on_term(signum: int, frame: FrameType | None) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, on_term)  # from here on SIGTERM is exit 143
    # SIGINT ends playback (KeyboardInterrupt) even when it was inherited ignored (a
    # background job of a non-interactive shell starts with SIGINT ignored)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return _play(args)
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def _play(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import try_shutdown

    bag = open_bag(args.path)
    topics = played_topics(bag, args.topics)
    classes = {t: message_class(bag.file, t, bag.topics[t].type) for t in topics}
    messages = list(bag.messages(topics))
    plan, cut = schedule(messages, args.start_offset, args.rate, args.max_gap)
    if not plan:
        raise BagError(f"{bag.file}: nothing to play after --start-offset {args.start_offset} "
                       f"s (the bag lasts {bag.duration_s:.3f} s)")
    domain = args.domain_id if args.domain_id is not None else int(
        os.environ.get("ROS_DOMAIN_ID", "0").strip() or 0)
    rclpy.init(args=[], domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node: Any = None
    try:
        node = Node("player")
        log = node.get_logger()
        pubs: dict[str, Any] = {}
        for t in topics:
            depth = max(1, min(MAX_DEPTH, bag.topics[t].count))
            pubs[t] = node.create_publisher(classes[t], t,
                                            offer_for_playback(bag.topics[t].profiles, depth))
        if bag.damage:
            log.warning(f"player: {bag.file} is damaged ({bag.damage}); playing the "
                        f"{bag.recovered} recovered messages")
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
        if cut:
            log.warning(f"player: --max-gap {args.max_gap:g} s applied to {len(cut)} gap(s) "
                        f"between messages (the longest {max(cut):.6g} s of playback)")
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
        if node is not None:
            node.get_logger().info("player: stopped")
        return 0
    except Terminated:
        if node is not None:
            node.get_logger().info("player: terminated (SIGTERM)")
        return EXIT_TERMINATED
    finally:
        if node is not None:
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
