"""The test-only foreign vehicle (tests/foreign_vehicle.py) against closed forms.

The vehicle runs in its own process and ROS domain, in namespace ``/sensor_0``, with every
``hazard*`` import blocked (it must know only standard messages). A probe sends a constant
world-frame command, then stops; the odometry must follow the exact step response of the lag
dv/dt = (v_cmd - v) / tau and, after ``cmd_timeout`` without commands, its exact decay to zero:

    moving, t_c <= t <= t_z:  v = c (1 - e^{-(t - t_c)/tau}),
                              p = p0 + c ((t - t_c) - tau (1 - e^{-(t - t_c)/tau}))
    stopping, t >= t_z:       v = v_z e^{-(t - t_z)/tau},
                              p = p_z + v_z tau (1 - e^{-(t - t_z)/tau})

t_c (the control tick that latched the first command) and t_z (the tick that found the last
one older than cmd_timeout) are not known to the test: they are solved from each velocity
sample and must agree across samples (to 1e-6 s), which checks the exponential itself. Then
positions must match within the noise, and latency, rate, frames and the clock are checked.
"""

from __future__ import annotations

import ast
import math
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from graph_helpers import FOREIGN_VEHICLE, HAZARD_BLOCKED, Launcher, NodeProcess, Probe, p

pytestmark = pytest.mark.ros

NS = "/sensor_0"
TAU = 0.2
LATENCY = 0.05  # s: larger than a loaded machine's transport, so a missing latency shows
NOISE = 0.002  # m
TIMEOUT = 0.5  # s
X0, Y0 = 0.3, 0.4
CMD = (0.3, -0.2)  # m/s
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class Sample:
    """One odometry message: stamp and receipt (int ns, the same system clock), the world
    pose and velocity (the body-frame twist turned by the yaw), the frames."""

    stamp_ns: int
    received_ns: int
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    frame: str
    child: str


def _sample(msg: Any, received_ns: int) -> Sample:
    q = msg.pose.pose.orientation
    yaw = 2.0 * math.atan2(q.z, q.w)
    bx, by = msg.twist.twist.linear.x, msg.twist.twist.linear.y  # body frame
    c, s = math.cos(yaw), math.sin(yaw)
    return Sample(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                  received_ns, msg.pose.pose.position.x, msg.pose.pose.position.y, yaw,
                  c * bx - s * by, s * bx + c * by, msg.header.frame_id, msg.child_frame_id)


class VehicleRig:
    """The probe's side: odometry with receipt times, and a command publisher."""

    def __init__(self, probe: Probe) -> None:
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry

        self.probe = probe
        self.samples: list[Sample] = []
        self.odom = probe.node.create_subscription(
            Odometry, f"{NS}/odom",
            lambda m: self.samples.append(_sample(m, time.time_ns())), RELIABLE)
        self.cmd = probe.node.create_publisher(TwistStamped, f"{NS}/cmd_vel", RELIABLE)
        self.twist = TwistStamped

    def connect(self, proc: NodeProcess) -> None:
        self.probe.spin_until(lambda: self.odom.get_publisher_count() > 0
                              and self.cmd.get_subscription_count() > 0, 30,
                              "the vehicle's odom and cmd_vel endpoints", [proc])

    def spin_until_stamp(self, t_ns: int, proc: NodeProcess, what: str) -> None:
        self.probe.spin_until(lambda: bool(self.samples) and self.samples[-1].stamp_ns > t_ns,
                              30, what, [proc])

    def send_for(self, duration: float, vx: float, vy: float, proc: NodeProcess) -> int:
        """Send (vx, vy) every 0.05 s for ``duration`` s; returns the last send time (ns)."""
        end = time.time_ns() + round(duration * 1e9)
        last = time.time_ns()
        while last < end:
            msg = self.twist()
            msg.header.frame_id = "map"
            msg.header.stamp = self.probe.node.get_clock().now().to_msg()
            msg.twist.linear.x, msg.twist.linear.y = vx, vy
            last = time.time_ns()
            self.cmd.publish(msg)
            self.probe.spin_until(_after(last + 50_000_000), 5, "the next send", [proc])
        return last


def _after(t_ns: int) -> Callable[[], bool]:
    """A predicate: the system clock has passed t_ns."""
    return lambda: time.time_ns() >= t_ns


def _stop(proc: NodeProcess, sig: signal.Signals = signal.SIGINT) -> int:
    """Signal the vehicle alone; its exit code (no traceback allowed)."""
    proc.popen.send_signal(sig)
    code = proc.wait(15)
    assert "Traceback" not in proc.output(), proc.output()[-2000:]
    return code


def test_source_imports_only_standard_messages() -> None:
    tree = ast.parse(FOREIGN_VEHICLE.read_text())
    top: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            top |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"relative import at line {node.lineno}"
            top.add(str(node.module).split(".")[0])
    assert not [m for m in top if m.startswith("hazard")], top
    ros = top - set(sys.stdlib_module_names)
    assert ros <= {"rclpy", "rcl_interfaces", "geometry_msgs", "nav_msgs", "std_msgs"}, ros


def test_hazard_blocker_refuses_an_import(tmp_path: Path) -> None:
    """The blocker the vehicle runs under refuses hazard* (so the runs below prove it)."""
    script = tmp_path / "imports_hazard.py"
    script.write_text("import hazard_core\n")
    done = subprocess.run([sys.executable, "-c", HAZARD_BLOCKED.format(path=str(script))],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert "ImportError: import of hazard_core blocked" in done.stderr, done.stderr


def test_step_response_timeout_latency_rate_and_frames(launcher: Launcher, domain_id: int,
                                                       probe: Probe) -> None:
    rig = VehicleRig(probe)
    vehicle = launcher.vehicle(domain_id, NS, [
        *p("x0", X0), *p("y0", Y0), *p("tau", TAU), *p("latency", LATENCY),
        *p("noise_std", NOISE), *p("seed", 7), *p("cmd_timeout", TIMEOUT)], block_hazard=True)
    rig.connect(vehicle)
    rig.spin_until_stamp(time.time_ns() + 300_000_000, vehicle, "0.3 s of odometry at rest")
    first_send = time.time_ns()
    last_send = rig.send_for(1.5, *CMD, proc=vehicle)
    rig.spin_until_stamp(last_send + round((TIMEOUT + 1.2) * 1e9), vehicle,
                         "the stop after cmd_timeout")
    assert _stop(vehicle) == 0
    out = vehicle.output()
    assert "foreign_vehicle: started at (0.3, 0.4) m" in out, out[-2000:]
    assert "foreign_vehicle: first command (0.3, -0.2) m/s received" in out, out[-2000:]

    s = rig.samples
    ref_ns = s[0].stamp_ns  # times below: s after it, exact to 1 ns

    def rel(t_ns: int) -> float:
        return (t_ns - ref_ns) / 1e9

    assert {(q.frame, q.child) for q in s} == {("map", "base_link")}
    lags = [(q.received_ns - q.stamp_ns) / 1e9 for q in s]
    assert min(lags) >= LATENCY, f"receipt - stamp {min(lags):.4f} s < latency {LATENCY} s"
    assert statistics.median(lags) < LATENCY + 0.1, statistics.median(lags)
    rate = (len(s) - 1) / rel(s[-1].stamp_ns)
    assert abs(rate - 50.0) <= 5.0, f"odometry at {rate:.1f} Hz, asked 50"

    speed_c = math.hypot(*CMD)
    heading = math.atan2(CMD[1], CMD[0])
    # t_c from each rising sample, t_z from each falling one (their join is continuous)
    rising = [(rel(q.stamp_ns), math.hypot(q.vx, q.vy) / speed_c) for q in s
              if q.stamp_ns < last_send and 0.05 < math.hypot(q.vx, q.vy) / speed_c < 0.95]
    assert len(rising) >= 10, len(rising)
    t_cs = [t + TAU * math.log(1.0 - r) for t, r in rising]
    t_c = statistics.fmean(t_cs)
    assert max(t_cs) - min(t_cs) < 1e-6, f"t_c spread {max(t_cs) - min(t_cs):.3g} s"
    assert rel(first_send) <= t_c <= rel(first_send) + 0.5, t_c - rel(first_send)
    falling = [(rel(q.stamp_ns), math.hypot(q.vx, q.vy) / speed_c) for q in s
               if q.stamp_ns > last_send and 0.05 < math.hypot(q.vx, q.vy) / speed_c < 0.95]
    assert len(falling) >= 10, len(falling)
    ks = [r * math.exp((t - t_c) / TAU) for t, r in falling]
    k = statistics.fmean(ks)
    assert (max(ks) - min(ks)) / k < 1e-6, f"decay constant spread {(max(ks) - min(ks)) / k:.3g}"
    t_z = t_c - TAU * math.log(1.0 / (k + 1.0))  # where c (1 - E) = c k E, E = e^{-(t-t_c)/tau}
    late = t_z - rel(last_send)
    assert TIMEOUT <= late <= TIMEOUT + 0.3, f"stopped {late:.3f} s after the last command"

    def ref(t: float) -> tuple[float, float]:
        """Closed-form distance (m) along the heading and speed (m/s) at t."""
        if t <= t_c:
            return 0.0, 0.0
        h = min(t, t_z) - t_c
        dist = speed_c * (h - TAU * (1.0 - math.exp(-h / TAU)))
        v = speed_c * (1.0 - math.exp(-h / TAU))
        if t > t_z:
            a = math.exp(-(t - t_z) / TAU)
            dist += v * TAU * (1.0 - a)
            v *= a
        return dist, v

    res: list[float] = []
    for q in s:
        t = rel(q.stamp_ns)
        dist, v = ref(t)
        dv = math.hypot(q.vx - v * math.cos(heading), q.vy - v * math.sin(heading))
        assert dv < 1e-8, (t, dv, q)
        res += [q.x - (X0 + dist * math.cos(heading)), q.y - (Y0 + dist * math.sin(heading))]
        if t > t_c + 0.01:
            assert abs(math.remainder(q.yaw - heading, math.tau)) < 1e-9, q
        elif t < t_c:
            assert q.yaw == 0.0, q
    assert max(map(abs, res)) < 5 * NOISE, max(map(abs, res))
    assert 0.75 * NOISE < statistics.pstdev(res) < 1.25 * NOISE, statistics.pstdev(res)
    assert abs(statistics.fmean(res)) < 4 * NOISE / math.sqrt(len(res)), statistics.fmean(res)
    assert math.hypot(s[-1].vx, s[-1].vy) < 0.01 * speed_c, s[-1]


def test_sim_time_stamps_and_sigterm(launcher: Launcher, domain_id: int, probe: Probe) -> None:
    from rosgraph_msgs.msg import Clock

    rig = VehicleRig(probe)
    clock = probe.node.create_publisher(Clock, "/clock", RELIABLE)
    vehicle = launcher.vehicle(domain_id, NS, [*p("use_sim_time", True),
                                               *p("latency", LATENCY)], block_hazard=True)
    rig.connect(vehicle)
    vehicle.wait_for_output("sim clock", 30)
    t0_ns, wall0 = 1000 * 1_000_000_000, time.time_ns()
    sent: list[int] = []

    def tick() -> bool:
        """Publish the sim clock, half as fast as the wall clock, from t0."""
        now = t0_ns + (time.time_ns() - wall0) // 2
        if not sent or now - sent[-1] >= 5_000_000:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(now, 1_000_000_000)
            clock.publish(msg)
            sent.append(now)
        return len(rig.samples) >= 30

    probe.spin_until(tick, 30, "30 odometry messages on sim time", [vehicle])
    stamps = [q.stamp_ns for q in rig.samples]
    lo, hi = t0_ns - round(LATENCY * 1e9), sent[-1] - round(LATENCY * 1e9)
    assert all(lo <= t <= hi for t in stamps), (lo, hi, stamps[:3])
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9)
    assert abs(rate - 50.0) <= 5.0, f"{rate:.1f} Hz of sim time, asked 50"
    assert _stop(vehicle, signal.SIGTERM) == 0


def test_bad_parameter_is_one_line_and_exit_2(launcher: Launcher, domain_id: int) -> None:
    bad = launcher.vehicle(domain_id, NS, [*p("tau", -0.1)], block_hazard=True)
    assert bad.wait(30) == 2
    assert bad.stderr().strip().splitlines() == [
        "foreign_vehicle: error: parameter 'tau' = -0.1: allowed (0, inf)"], bad.stderr()
