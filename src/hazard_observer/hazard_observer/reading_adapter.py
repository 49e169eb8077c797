"""``reading_adapter``: a scalar sensor driver's readings + the vehicle's odometry -> the
contract's ``<sensor>/measurement``.

A gas-sensor driver publishes a bare number (``std_msgs/Float64`` on ``<sensor>/reading``);
the vehicle stack publishes ``nav_msgs/Odometry`` on ``<sensor>/odom``. The observer's stamped
intake (:mod:`hazard_msgs_py.intake`) wants each reading with its stamp and the pose at that
stamp. This node pairs them:

* the reading's stamp is its arrival on the node clock minus ``reading_delay`` (the sensor's
  own lag; Float64 has no header);
* the pose is the odometry interpolated to that stamp (:class:`hazard_msgs_py.poses.
  PoseHistory`: linear between the samples around it, the newest held for ``pose_timeout``);
  a reading waits for the odometry that brackets it, at most ``pose_timeout``, then takes the
  held pose or is dropped with a warning (no odometry that fresh);
* the odometry must be in ``odom_frame`` (``map`` by default; another frame is placed in
  ``map`` by the fixed ``odom_offset`` [dx, dy, dyaw]) with a finite pose; a non-finite
  reading is dropped. Drops are counted and warned about (throttled), never published.

Topics are relative: run it in the vehicle's namespace, or remap (``-r
gas/reading:=/my_driver/ppm``). Exit 2 with one line for a bad parameter.
"""

from __future__ import annotations

import math
import sys
from collections import deque
from collections.abc import Sequence
from typing import Any

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64

from hazard_msgs_py import codecs, validate
from hazard_msgs_py.names import Topics, validate_sensor_name
from hazard_msgs_py.node_status import RejectionCounter
from hazard_msgs_py.poses import FrameOffset, PoseHistory
from hazard_msgs_py.qos import READINGS
from hazard_msgs_py.runtime import ConfigError, run
from hazard_msgs_py.validate import Reasons, Rejection

OUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""The measurements out: reliable and volatile (matches the observer's best-effort intake and
a reliable recorder alike)."""

PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ("sensor", "", "The sensor's name (a ROS name token): topics <sensor>/reading, "
     "<sensor>/odom in and <sensor>/measurement out"),
    ("odom_frame", "map", "The frame_id the odometry must carry"),
    ("odom_offset", [0.0, 0.0, 0.0], "Pose [dx, dy, dyaw] (m, m, rad) of odom_frame in map"),
    ("reading_delay", 0.0, "The sensor's own delay (s): a reading's stamp is its arrival "
     "minus this"),
    ("pose_timeout", 0.5, "How long (s) a reading waits for odometry that brackets it, and "
     "how long the newest pose is held after its stamp"),
)


class ReadingAdapter(Node):
    def __init__(self) -> None:
        super().__init__("reading_adapter")
        values: dict[str, Any] = {}
        for name, default, text in PARAMETERS:
            desc = ParameterDescriptor(description=text, read_only=True)
            if isinstance(default, float):
                desc.floating_point_range = [FloatingPointRange(from_value=0.0, to_value=60.0)]
            values[name] = self.declare_parameter(name, default, desc).value
        try:
            self.sensor = validate_sensor_name(str(values["sensor"]))
        except ValueError as exc:
            raise ConfigError(f"parameter 'sensor' = {values['sensor']!r}: {exc.args[0]}"
                              " (required)") from None
        try:
            offset = FrameOffset.from_sequence(list(values["odom_offset"]))
        except ValueError as exc:
            raise ConfigError(f"parameter 'odom_offset': {exc}") from None
        self.frame = str(values["odom_frame"])
        self.delay_ns = codecs.ns_from_seconds(float(values["reading_delay"]))
        self.timeout_ns = codecs.ns_from_seconds(float(values["pose_timeout"]))
        self.poses = PoseHistory(self.timeout_ns, offset)
        self.queue: deque[tuple[int, float]] = deque(maxlen=1000)
        self.counter = RejectionCounter("reading_adapter")
        self.published = 0
        s = self.sensor
        self.pub = self.create_publisher(PointCloud2, Topics.relative(Topics.measurement(s)),
                                         OUT)
        self.create_subscription(Float64, f"{s}/reading", self._on_reading, READINGS)
        self.create_subscription(Odometry, Topics.relative(Topics.odom(s)), self._on_odom,
                                 READINGS)
        self.create_timer(0.02, self._flush)
        self.get_logger().info(
            f"reading_adapter: {self.resolve_topic_name(f'{s}/reading')} + "
            f"{self.resolve_topic_name(Topics.relative(Topics.odom(s)))} -> "
            f"{self.resolve_topic_name(Topics.relative(Topics.measurement(s)))}")

    def _now(self) -> int:
        now: int = self.get_clock().now().nanoseconds
        return now

    def _drop(self, topic: str, why: Rejection) -> None:
        line = self.counter.add(topic, why)
        if line is not None:
            self.get_logger().warning(line)

    def _on_reading(self, msg: Float64) -> None:
        value = float(msg.data)
        if not math.isfinite(value):
            self._drop("reading", Rejection(Reasons.NON_FINITE, f"reading {value!r}"))
            return
        self.queue.append((self._now() - self.delay_ns, value))
        self._flush()

    def _on_odom(self, msg: Odometry) -> None:
        got = validate.check_odom(msg, self.frame, self._now(), self.timeout_ns)
        if isinstance(got, Rejection):
            self._drop("odom", got)
            return
        self.poses.add(got.stamp_ns, got.x, got.y, got.yaw)
        self._flush()

    def _flush(self) -> None:
        now = self._now()
        newest = self.poses.newest_ns
        while self.queue:
            stamp, value = self.queue[0]
            bracketed = newest is not None and newest >= stamp
            if not bracketed and now - stamp <= self.timeout_ns:
                return  # wait for the odometry that brackets it
            self.queue.popleft()
            pose = self.poses.at(stamp)
            if pose is None:
                self._drop("reading", Rejection(
                    Reasons.STALE, f"no odometry within pose_timeout "
                    f"{self.timeout_ns / 1e9:g} s of the reading at {stamp / 1e9:.9g} s"))
                continue
            self.pub.publish(codecs.encode_measurement(pose.x, pose.y, value, stamp))
            self.published += 1


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run(ReadingAdapter, "reading_adapter", args))


if __name__ == "__main__":
    main()
