"""The reading adapter (issue 10, point 3): a bare std_msgs/Float64 from a gas-sensor driver
plus the vehicle's odometry become the contract's measurement, stamped at the reading and
placed at the pose interpolated to that stamp."""

from __future__ import annotations

import math
from typing import Any

import pytest

pytestmark = pytest.mark.ros

SPEED = 0.1  # m/s along x
X0 = 0.2


def _odom(stamp_ns: int, t0: int, frame: str = "map") -> Any:
    from nav_msgs.msg import Odometry

    from hazard_msgs_py import codecs

    msg = Odometry()
    msg.header.stamp = codecs.stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    msg.pose.pose.position.x = X0 + SPEED * (stamp_ns - t0) / 1e9
    msg.pose.pose.position.y = 0.4
    msg.pose.pose.orientation.w = 1.0
    return msg


def test_readings_get_their_stamp_and_the_interpolated_pose(domain_id: int, launcher: Any,
                                                            probe: Any) -> None:
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Float64

    from graph_helpers import p
    from hazard_msgs_py import codecs
    from hazard_msgs_py.qos import READINGS

    delay = 0.03
    proc = launcher.node("reading_adapter", domain_id, [
        *p("sensor", "gas"), *p("reading_delay", delay), *p("pose_timeout", 0.3)])
    out = probe.record("/gas/measurement", PointCloud2, READINGS)
    odom = probe.publisher("/gas/odom", __import__("nav_msgs.msg").msg.Odometry, READINGS)
    reading = probe.publisher("/gas/reading", Float64, READINGS)
    probe.spin_until(lambda: odom.get_subscription_count() > 0
                     and reading.get_subscription_count() > 0
                     and out.subscription.get_publisher_count() > 0, 60,
                     "the adapter's endpoints", [proc])
    clock = probe.node.get_clock()
    t0 = clock.now().nanoseconds
    sent: list[float] = []
    sent_at: list[int] = []
    early = t0  # readings before any odometry: each waits, then is dropped (several, so that
    # one arrives even if the adapter's reader matched the probe's writer a little late)
    next_odom = t0 + 350_000_000  # after the pose_timeout of the early reading
    next_reading = t0 + 500_000_000
    while len(sent) < 20:
        now = clock.now().nanoseconds
        if now >= early and now < t0 + 250_000_000:
            reading.publish(Float64(data=9.0))
            early += 50_000_000
        if now >= next_odom:
            odom.publish(_odom(now, t0))
            next_odom += 20_000_000  # 50 Hz
        if now >= next_reading:
            value = 1.0 + 0.1 * len(sent)
            reading.publish(Float64(data=value))
            sent.append(value)
            sent_at.append(now)
            next_reading += 100_000_000  # 10 Hz
            if len(sent) == 5:
                reading.publish(Float64(data=math.nan))  # dropped
        probe.executor.spin_once(timeout_sec=0.002)
    probe.spin_until(lambda: len(out.messages) >= len(sent), 30, "every reading out", [proc],
                     lambda: f"{len(out.messages)} of {len(sent)} out; adapter: "
                     f"{proc.output()[-1500:]}")
    got = [codecs.decode_measurement(m) for m in out.messages]
    assert [m.value for m in got] == sent  # in order; the early one and the NaN dropped
    for m in got:
        assert m.frame_id == "map"
        assert m.x == pytest.approx(X0 + SPEED * (m.stamp_ns - t0) / 1e9, abs=1e-9)
        assert m.y == pytest.approx(0.4, abs=1e-12)
    # stamped at its arrival minus the delay: never earlier than its sending minus the delay
    delay_ns = int(delay * 1e9)
    assert all(m.stamp_ns >= at - delay_ns for m, at in zip(got, sent_at, strict=True))
    assert "no odometry within pose_timeout" in proc.output()
    assert "reading nan" in proc.output()


def test_a_missing_sensor_name_is_one_line_and_exit_2(domain_id: int, launcher: Any) -> None:
    proc = launcher.node("reading_adapter", domain_id, [])
    assert proc.wait(60) == 2
    lines = [ln for ln in proc.stderr().splitlines() if ln.strip()]
    assert len(lines) == 1 and "parameter 'sensor'" in lines[0], proc.stderr()
