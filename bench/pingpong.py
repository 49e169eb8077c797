"""Bare rclpy ping-pong between two processes: the floor under one hop of the lockstep cycle.

    python bench/pingpong.py pong [--lifetime S] [--executor single|events]
    python bench/pingpong.py ping [--count N] [--warmup W] [--timeout S] [--executor ...]

``pong`` echoes every ``geometry_msgs/TwistStamped`` it gets on ``/bench/ping`` back on
``/bench/pong``; ``ping`` waits until both directions are matched, then sends one message at a
time and waits for its echo (sequence number in ``header.stamp.sec``). Both sides use the
graph's command QoS (:data:`hazard_msgs_py.qos.LOCKSTEP`: reliable, keep_last 100,
transient_local) and spin a ``SingleThreadedExecutor``, as ``rclpy.spin`` does in the nodes
(``--executor events``: rclpy's experimental C++ ``EventsExecutor`` instead, for comparison).

A round trip is ``time.perf_counter()`` in ``ping`` from just before ``publish`` to the start of
the echo's callback, in ms; ``--warmup`` exchanges are sent first and not kept. ``ping`` prints
one JSON object: ``{"count", "warmup", "samples_ms": [...], "median_ms", "p90_ms", "min_ms"}``.
The ROS domain is the caller's ``ROS_DOMAIN_ID``. Exit codes: 0 done; 1 no echo in time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence

import rclpy
from geometry_msgs.msg import TwistStamped
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from hazard_msgs_py import qos

PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"


def make_executor(kind: str) -> Executor:
    """``single``: rclpy's SingleThreadedExecutor (what ``rclpy.spin`` uses); ``events``:
    ``rclpy.experimental.EventsExecutor``."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


class PingPongTimeoutError(RuntimeError):
    """The peer did not match or did not echo within the timeout."""


class Pong(Node):
    """Publishes every message of /bench/ping unchanged on /bench/pong."""

    def __init__(self) -> None:
        super().__init__("bench_pong")
        self.pub = self.create_publisher(TwistStamped, PONG_TOPIC, qos.LOCKSTEP)
        self.create_subscription(TwistStamped, PING_TOPIC, self.pub.publish, qos.LOCKSTEP)


class Ping(Node):
    """Sends one ping at a time and times its echo."""

    def __init__(self) -> None:
        super().__init__("bench_ping")
        self.pub = self.create_publisher(TwistStamped, PING_TOPIC, qos.LOCKSTEP)
        self.sub = self.create_subscription(TwistStamped, PONG_TOPIC, self._on_pong,
                                            qos.LOCKSTEP)
        self.seq_back = -1
        self.t_back = 0.0

    def _on_pong(self, msg: TwistStamped) -> None:
        self.t_back = time.perf_counter()
        self.seq_back = msg.header.stamp.sec

    def wait_matched(self, executor: Executor, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not (self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0):
            if time.monotonic() > deadline:
                raise PingPongTimeoutError(f"no pong matched {PING_TOPIC}/{PONG_TOPIC} within "
                                           f"{timeout:g} s")
            executor.spin_once(timeout_sec=0.05)

    def exchange(self, executor: Executor, seq: int, timeout: float) -> float:
        """One round trip (ms) of the message numbered ``seq``."""
        msg = TwistStamped()
        msg.header.frame_id = "map"
        msg.header.stamp.sec = seq
        msg.twist.linear.x = 0.1 * seq
        deadline = time.monotonic() + timeout
        t0 = time.perf_counter()
        self.pub.publish(msg)
        while self.seq_back != seq:
            if time.monotonic() > deadline:
                raise PingPongTimeoutError(f"no echo of ping {seq} within {timeout:g} s")
            executor.spin_once(timeout_sec=timeout)
        return 1e3 * (self.t_back - t0)


def ping(count: int, warmup: int, timeout: float, kind: str) -> dict[str, object]:
    node = Ping()
    executor = make_executor(kind)
    executor.add_node(node)
    try:
        node.wait_matched(executor, timeout)
        for seq in range(warmup):
            node.exchange(executor, seq, timeout)
        samples = [node.exchange(executor, warmup + i, timeout) for i in range(count)]
    finally:
        executor.remove_node(node)
        node.destroy_node()  # type: ignore[no-untyped-call]
    ordered = sorted(samples)
    return {"executor": kind, "count": count, "warmup": warmup,
            "samples_ms": [round(s, 5) for s in samples],
            "median_ms": statistics.median(samples),
            "p90_ms": ordered[int(0.9 * (len(ordered) - 1))], "min_ms": ordered[0]}


def pong(lifetime: float, kind: str) -> None:
    """Echo until SIGINT or ``lifetime`` s (so an orphaned pong cannot linger)."""
    node = Pong()
    executor = make_executor(kind)
    executor.add_node(node)
    deadline = time.monotonic() + lifetime
    try:
        while rclpy.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.5)
    finally:
        executor.remove_node(node)
        node.destroy_node()  # type: ignore[no-untyped-call]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("role", choices=("ping", "pong"))
    ap.add_argument("--count", type=int, default=2000, help="timed exchanges (ping)")
    ap.add_argument("--warmup", type=int, default=200, help="untimed exchanges first (ping)")
    ap.add_argument("--timeout", type=float, default=10.0,
                    help="s to wait for the match and for each echo (ping)")
    ap.add_argument("--lifetime", type=float, default=120.0, help="s before pong exits")
    ap.add_argument("--executor", choices=("single", "events"), default="single")
    args = ap.parse_args(argv)
    if args.count < 1 or args.warmup < 0:
        ap.error(f"--count {args.count} (allowed >= 1), --warmup {args.warmup} (allowed >= 0)")
    rclpy.init(args=[])
    try:
        if args.role == "ping":
            result = ping(args.count, args.warmup, args.timeout, args.executor)
            print(json.dumps(result), flush=True)
        else:
            pong(args.lifetime, args.executor)
    except PingPongTimeoutError as exc:
        print(f"pingpong {args.role}: error: {exc}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
