"""A test-only vehicle stack that knows only standard messages (issue 10, point 8).

It stands in for a vehicle of a user's own (ArduPilot's DDS interface, MAVROS, a ros2_control
base): it imports rclpy (and rcl_interfaces for a parameter descriptor), geometry_msgs and
nav_msgs, and nothing of hazard_* (tests/test_foreign_vehicle.py reads its imports and runs it
with every ``hazard*`` import blocked). Run it in a vehicle's namespace::

    python tests/foreign_vehicle.py --ros-args -r __ns:=/sensor_0 -p x0:=0.2 -p y0:=0.3

Interface (names RELATIVE, so the namespace gives ``/sensor_0/cmd_vel``, ``/sensor_0/odom``):

* subscribes ``cmd_vel`` (geometry_msgs/TwistStamped): linear.x, linear.y are the desired
  world (``map``, ENU) velocity in m/s, as ArduPilot's ``/ap/cmd_vel`` takes it; QoS RELIABLE,
  VOLATILE, KEEP_LAST 10 (no replay of old commands). The header is not checked: a command is
  timed by its RECEIPT on the node clock, and one received more than ``cmd_timeout`` s ago is
  replaced by zero (as real stacks stop without commands).
* publishes ``odom`` (nav_msgs/Odometry) at ``odom_rate`` Hz on the node clock: header
  frame_id ``frame_id`` (``map``), child_frame_id ``child_frame_id`` (``base_link``); the pose
  (x, y, 0) m with the yaw quaternion, the twist in the child (body) frame as nav_msgs defines
  it; QoS RELIABLE, VOLATILE, KEEP_LAST 100 (matches reliable and best-effort readers).
  Each message is stamped with the time of the pose it reports, t_s = now - ``latency``,
  and published at now; ``noise_std`` (m) of seeded Gaussian noise is added to x and y (not to
  the twist, not to the yaw). Yaw is the heading of the velocity, kept while |v| < 1e-9 m/s
  (from ``yaw0`` at the start).

Motion model: a first-order lag on each world velocity component, dv/dt = (v_cmd - v) / tau.
The command is sampled by a control loop at ``rate`` Hz (node clock) and held constant until
the next tick (zero-order hold, as a real autopilot's loop does), so between ticks the state is
the exact solution, with a = exp(-h / tau) after h seconds::

    v(h) = v_cmd + (v0 - v_cmd) a
    p(h) = p0 + v_cmd h + (v0 - v_cmd) tau (1 - a)

The odometry evaluates that closed form at t_s inside the control segment that holds t_s, so it
is exact whatever the two rates. Each tick applies the timeout: if the latest command was
received more than ``cmd_timeout`` s before the tick, v_cmd = 0 from that tick on.

Parameters (numbers accept ints): x0, y0 (m, default 0.5, 0.5), yaw0 (rad, 0), tau (s, > 0,
0.2), rate (Hz, > 0, 200), odom_rate (Hz, > 0, 50), latency (s, >= 0, 0.02), noise_std (m,
>= 0, 0), seed (int, 0), cmd_timeout (s, > 0, 0.5), frame_id (``map``), child_frame_id
(``base_link``); ``use_sim_time`` works (the timers and stamps run on the node clock). A bad
value prints one line naming it and the allowed range and exits 2; SIGINT/SIGTERM exit 0.
It logs a line when it starts and one on the first command received.
"""

from __future__ import annotations

import math
import random
import sys
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import try_shutdown

NAME = "foreign_vehicle"
EXIT_CONFIG = 2
MOVING = 1e-9
"""Speed (m/s) below which the yaw is kept instead of following the velocity."""

COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
ODOM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

# name: (default, lower bound, lower bound allowed itself)
NUMBERS: dict[str, tuple[float, float | None, bool]] = {
    "x0": (0.5, None, True), "y0": (0.5, None, True), "yaw0": (0.0, None, True),
    "tau": (0.2, 0.0, False), "rate": (200.0, 0.0, False), "odom_rate": (50.0, 0.0, False),
    "latency": (0.02, 0.0, True), "noise_std": (0.0, 0.0, True),
    "cmd_timeout": (0.5, 0.0, False),
}
STRINGS: dict[str, str] = {"frame_id": "map", "child_frame_id": "base_link"}


class ConfigError(Exception):
    """A parameter that cannot be used; the message names it and the allowed values."""


@dataclass(frozen=True)
class Segment:
    """The motion from t0_ns on under a constant command: the exact lag solution."""

    t0_ns: int
    x: float
    y: float
    vx: float
    vy: float
    cx: float
    cy: float

    def at(self, t_ns: int, tau: float) -> tuple[float, float, float, float]:
        """(x, y, vx, vy) at t_ns >= t0_ns: m and m/s, map frame."""
        h = max(0, t_ns - self.t0_ns) / 1e9
        a = math.exp(-h / tau)
        g = tau * (1.0 - a)
        return (self.x + self.cx * h + (self.vx - self.cx) * g,
                self.y + self.cy * h + (self.vy - self.cy) * g,
                self.cx + (self.vx - self.cx) * a,
                self.cy + (self.vy - self.cy) * a)


class ForeignVehicle(Node):
    def __init__(self) -> None:
        super().__init__(NAME)
        any_type = ParameterDescriptor(dynamic_typing=True)
        values: dict[str, float] = {}
        for name, (default, lo, closed) in NUMBERS.items():
            raw = self.declare_parameter(name, default, any_type).value
            if isinstance(raw, bool) or not isinstance(raw, int | float) \
                    or not math.isfinite(raw):
                raise ConfigError(f"parameter '{name}' = {raw!r}: allowed a finite number")
            if lo is not None and (raw < lo or (raw == lo and not closed)):
                bracket = "[" if closed else "("
                raise ConfigError(f"parameter '{name}' = {raw!r}: allowed {bracket}{lo:g}, inf)")
            values[name] = float(raw)
        seed = self.declare_parameter("seed", 0, any_type).value
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ConfigError(f"parameter 'seed' = {seed!r}: allowed an integer")
        frames: dict[str, str] = {}
        for name, default_frame in STRINGS.items():
            text = self.declare_parameter(name, default_frame, any_type).value
            if not isinstance(text, str) or not text:
                raise ConfigError(f"parameter '{name}' = {text!r}: allowed a non-empty string")
            frames[name] = text
        self.tau = values["tau"]
        self.latency_ns = round(values["latency"] * 1e9)
        self.timeout_ns = round(values["cmd_timeout"] * 1e9)
        self.noise_std = values["noise_std"]
        self.noise = random.Random(seed)
        self.frame_id, self.child_frame_id = frames["frame_id"], frames["child_frame_id"]
        self.x0, self.y0, self.yaw = values["x0"], values["y0"], values["yaw0"]
        # Control segments, oldest first; empty until the first tick (the clock may be sim time
        # that has not started yet).
        self.segments: deque[Segment] = deque()
        self.command: tuple[float, float] = (0.0, 0.0)
        self.command_ns: int | None = None  # receipt time (node clock) of the latest command
        self.first_command = True
        self.pub = self.create_publisher(Odometry, "odom", ODOM_QOS)
        self.create_subscription(TwistStamped, "cmd_vel", self._on_cmd, COMMAND_QOS)
        self.create_timer(1.0 / values["rate"], self._on_tick)
        self.create_timer(1.0 / values["odom_rate"], self._on_odom)
        sim = bool(self.get_parameter("use_sim_time").value)
        self.get_logger().info(
            f"{NAME}: started at ({self.x0:g}, {self.y0:g}) m, tau {self.tau:g} s, control "
            f"{values['rate']:g} Hz, odom {values['odom_rate']:g} Hz on "
            f"{self.resolve_topic_name('odom')} (latency {values['latency']:g} s, noise "
            f"{self.noise_std:g} m, seed {seed}), commands on "
            f"{self.resolve_topic_name('cmd_vel')} (timeout {values['cmd_timeout']:g} s), "
            f"{'sim' if sim else 'wall'} clock")

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_cmd(self, msg: TwistStamped) -> None:
        vx, vy = float(msg.twist.linear.x), float(msg.twist.linear.y)
        if not (math.isfinite(vx) and math.isfinite(vy)):
            self.get_logger().warn(f"{NAME}: non-finite command ({vx}, {vy}) ignored")
            return
        self.command = (vx, vy)
        self.command_ns = self._now_ns()
        if self.first_command:
            self.first_command = False
            self.get_logger().info(f"{NAME}: first command ({vx:g}, {vy:g}) m/s received at "
                                   f"t = {self.command_ns / 1e9:.9f} s")

    def _on_tick(self) -> None:
        """Control loop: close the running segment at now and start one with the command
        (zero once the latest command is older than cmd_timeout)."""
        now = self._now_ns()
        fresh = self.command_ns is not None and now - self.command_ns <= self.timeout_ns
        cx, cy = self.command if fresh else (0.0, 0.0)
        if not self.segments:
            self.segments.append(Segment(now, self.x0, self.y0, 0.0, 0.0, cx, cy))
            return
        last = self.segments[-1]
        if now <= last.t0_ns:  # the clock did not move (or went back): nothing to integrate
            return
        x, y, vx, vy = last.at(now, self.tau)
        self.segments.append(Segment(now, x, y, vx, vy, cx, cy))
        keep_from = now - self.latency_ns - 1_000_000_000  # a second more than odometry needs
        while len(self.segments) > 2 and self.segments[1].t0_ns <= keep_from:
            self.segments.popleft()

    def _state_at(self, t_ns: int) -> tuple[float, float, float, float] | None:
        """(x, y, vx, vy) at t_ns, None before the first tick."""
        for seg in reversed(self.segments):
            if seg.t0_ns <= t_ns:
                return seg.at(t_ns, self.tau)
        return None

    def _on_odom(self) -> None:
        stamp = self._now_ns() - self.latency_ns
        state = self._state_at(stamp)
        if state is None:
            return
        x, y, vx, vy = state
        if math.hypot(vx, vy) >= MOVING:
            self.yaw = math.atan2(vy, vx)
        if self.noise_std > 0.0:
            x += self.noise.gauss(0.0, self.noise_std)
            y += self.noise.gauss(0.0, self.noise_std)
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.header.frame_id = self.frame_id
        msg.child_frame_id = self.child_frame_id
        msg.pose.pose.position.x = x
        msg.pose.pose.position.y = y
        msg.pose.pose.orientation.z = math.sin(self.yaw / 2.0)
        msg.pose.pose.orientation.w = math.cos(self.yaw / 2.0)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        msg.twist.twist.linear.x = c * vx + s * vy  # body frame (child_frame_id)
        msg.twist.twist.linear.y = -s * vx + c * vy
        self.pub.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Jazzy main (ros2/demos): exit 0 on SIGINT/SIGTERM, 2 on a bad parameter."""
    rclpy.init(args=list(args) if args is not None else None)
    node: ForeignVehicle | None = None
    code = 0
    try:
        node = ForeignVehicle()
        rclpy.spin(node)
    except ConfigError as exc:
        print(f"{NAME}: error: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
