"""Safe commands of the guidance node (issue 10, point 4), with real processes.

The guidance runs alone on the test's domain; the test's probe plays the plant and the
observer (``<sensor>/measurement``, ``/observer/error``, ``<sensor>/odom``, ``/clock``) and
listens on ``<sensor>/cmd_vel``, so each step and each age is the test's to set:

* SIGINT / SIGTERM: the guidance's last words are a zero command, received, and exit 0;
* stale odometry: every command stamped more than ``input_timeout`` after the last odometry
  is zero, with one warning naming the topic and its age, and commands resume with it; a
  stale estimate (no step while /clock runs on) gets an explicit zero stamped with the clock;
* ``cmd_vel`` is VOLATILE: a late subscriber gets no old commands (and an old-style
  transient-local one none at all); with ``min_command_subscribers`` 2 the commands wait, in
  order, for the second subscriber;
* bad ``command_frame`` / ``vehicle_kind`` / negative ``input_timeout``: one line, exit 2.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from graph_helpers import TIMEOUT, Launcher, NodeProcess, Probe, Recorded, p
from hazard_core.guidance import Guidance
from hazard_core.scenario import Scenario, load_scenario
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.names import Frames, Topics

pytestmark = pytest.mark.ros

EXIT_CONFIG = 2


class Feeder:
    """The probe's side of one guidance: publishes the step inputs of sensor 0 and records
    its cmd_vel and /diagnostics."""

    def __init__(self, probe: Probe, scn: Scenario) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import PointCloud2

        self.probe, self.scn = probe, scn
        self.sensor = scn.sensors[0]
        self.dt_ns = codecs.ns_from_seconds(scn.time.dt)
        mesh = Guidance(scn).mesh
        self.x_nodes, self.y_nodes = mesh.x_nodes, mesh.y_nodes
        gx, gy = np.meshgrid(self.x_nodes, self.y_nodes, indexing="ij")
        # an error field whose gradient at the sensor is non-zero on both axes
        self.error = np.sin(math.pi * gx) * np.sin(math.pi * gy)
        name = self.sensor.name
        self.cmd = probe.record(Topics.cmd_vel(name), TwistStamped, qos.COMMANDS)
        self.diag = probe.record(Topics.DIAGNOSTICS, DiagnosticArray, qos.DIAGNOSTICS)
        self.pub_meas = probe.publisher(Topics.measurement(name), PointCloud2, qos.LOCKSTEP)
        self.pub_err = probe.publisher(Topics.OBSERVER_ERROR, PointCloud2, qos.FIELDS)
        self.pub_odom = probe.publisher(Topics.odom(name), Odometry, qos.LOCKSTEP)
        self.pub_clock = probe.publisher(Topics.CLOCK, Clock, qos.CLOCK)

    def connect(self, proc: NodeProcess, clock: bool = False) -> None:
        """Wait until the guidance subscribes every input and publishes cmd_vel."""
        pubs = [self.pub_meas, self.pub_err, self.pub_odom] + ([self.pub_clock] if clock else [])
        self.probe.spin_until(
            lambda: all(pb.get_subscription_count() > 0 for pb in pubs)
            and self.cmd.subscription.get_publisher_count() > 0,
            what="the guidance's inputs and cmd_vel to match", procs=[proc])

    def clock(self, k: int) -> None:
        self.pub_clock.publish(codecs.encode_clock(k * self.dt_ns))

    def step(self, k: int, odom: bool = True) -> None:
        x, y = self.sensor.position
        stamp = k * self.dt_ns
        if odom:
            self.pub_odom.publish(codecs.encode_odom(self.sensor.name, x, y, 0.0, 0.0, stamp))
        self.pub_meas.publish(codecs.encode_measurement(x, y, 0.01, stamp))
        self.pub_err.publish(codecs.encode_field(self.x_nodes, self.y_nodes, self.error, stamp))

    def commands(self) -> list[tuple[int, float, float, float]]:
        """(stamp ns, linear.x, linear.y, angular.z) of every command, in arrival order."""
        return [(codecs.ns_from_stamp(m.header.stamp), m.twist.linear.x, m.twist.linear.y,
                 m.twist.angular.z) for m in self.cmd.messages]

    def wait_command(self, k: int, procs: Sequence[NodeProcess], rec: Recorded | None = None
                     ) -> None:
        rec = rec or self.cmd
        self.probe.spin_until(lambda: k * self.dt_ns in rec.stamps,
                              what=f"the command of step {k}", procs=procs,
                              status=self.probe.stamp_summary)


def _scenario() -> Scenario:
    return load_scenario("paper").with_overrides({"time.t_end": 2.0})


def _guidance(launcher: Launcher, domain: int, extra: Sequence[str] = ()) -> NodeProcess:
    proc = launcher.node("guidance", domain, [*p("scenario", "paper"), *p("time.t_end", 2.0),
                                              *p("use_sim_time", True), *extra])
    proc.wait_for_output("guidance:")
    return proc


# ---------------------------------------------------------------------------------------------
# Shutdown: the last words are a zero
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("executor", ["single", "events"])  # events: hazard run's default
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stopped_guidance_sends_a_zero_command(sig: signal.Signals, executor: str,
                                                 domain_id: int, launcher: Launcher,
                                                 probe: Probe) -> None:
    feed = Feeder(probe, _scenario())
    proc = _guidance(launcher, domain_id, p("executor", executor))
    feed.connect(proc)
    feed.step(0)
    feed.wait_command(0, [proc])
    first = feed.commands()
    assert len(first) == 1 and (first[0][1], first[0][2]) != (0.0, 0.0), first
    t0 = time.monotonic()
    proc.popen.send_signal(sig)
    probe.spin_until(lambda: len(feed.cmd.messages) >= 2, what="the zero command after "
                     f"{sig.name}", status=probe.stamp_summary)
    latency = time.monotonic() - t0
    assert proc.wait(TIMEOUT) == 0, proc.output()[-2000:]
    last = feed.cmd.messages[-1]
    assert len(feed.cmd.messages) == 2
    assert (last.twist.linear.x, last.twist.linear.y, last.twist.angular.z) == (0.0, 0.0, 0.0)
    assert last.header.frame_id == Frames.MAP
    assert codecs.ns_from_stamp(last.header.stamp) == 0  # the node clock: no /clock yet
    assert "Traceback" not in proc.stderr(), proc.stderr()
    assert "zero velocity sent on every cmd_vel" in proc.output()
    assert "zero velocity sent on every cmd_vel (1 reader(s)" in proc.output()
    assert latency < 5.0, f"the zero came {latency:.2f} s after {sig.name}"
    print(f"{sig.name}: the zero came {latency:.3f} s after the signal")


# ---------------------------------------------------------------------------------------------
# Stale inputs
# ---------------------------------------------------------------------------------------------


def test_stale_odometry_gives_zero_commands_until_it_is_fresh(domain_id: int,
                                                              launcher: Launcher,
                                                              probe: Probe) -> None:
    timeout = 0.3
    feed = Feeder(probe, _scenario())
    proc = _guidance(launcher, domain_id, p("input_timeout", timeout))
    feed.connect(proc, clock=True)
    last_odom, stop, resume = 20, 70, 71
    n = round(timeout / feed.scn.time.dt)  # steps in the timeout
    for k in range(90):
        feed.clock(k)
        feed.step(k, odom=k <= last_odom or k >= resume)
        feed.wait_command(k, [proc])
    by_stamp: dict[int, list[tuple[float, float]]] = {}
    for stamp, vx, vy, _ in feed.commands():
        by_stamp.setdefault(round(stamp / feed.dt_ns), []).append((vx, vy))
    assert sorted(by_stamp) == list(range(90))
    # /clock and the inputs of a step are separate topics: the guidance may see step k's
    # inputs at clock t_k or t_(k-1), so the edges of the episode are known to one step
    for k, cmds in by_stamp.items():
        moving = [c != (0.0, 0.0) for c in cmds]
        if k <= last_odom + n - 1 or k >= resume + 1:
            assert all(moving), f"step {k}: fresh inputs, command {cmds}"
        elif last_odom + n + 2 <= k <= stop:
            assert not any(moving), f"step {k}: odometry {k - last_odom} steps old, {cmds}"
    out = proc.output()
    topic = Topics.odom(feed.sensor.name)
    warned = [line for line in out.splitlines() if f"{topic} is " in line]
    assert len(warned) == 1, out[-3000:]  # once per episode
    assert f"(input_timeout {timeout:g} s): zero velocity until it is fresh again" in warned[0]
    age = float(warned[0].split(f"{topic} is ")[1].split(" s old")[0])
    assert timeout < age <= timeout + 3 * feed.scn.time.dt, warned[0]
    assert "inputs fresh again; commands resume" in out

    # The estimate stops while /clock and odometry go on: the steady check sends a zero
    # stamped now, naming the estimate.
    seen = len(feed.cmd.messages)
    k_end = 89 + n + 5
    x, y = feed.sensor.position
    feed.clock(k_end)
    feed.pub_odom.publish(codecs.encode_odom(feed.sensor.name, x, y, 0.0, 0.0,
                                             k_end * feed.dt_ns))
    probe.spin_until(lambda: len(feed.cmd.messages) > seen, what="the zero for a stale "
                     "estimate", procs=[proc], status=probe.stamp_summary)
    stamp, vx, vy, wz = feed.commands()[-1]
    assert (stamp, vx, vy, wz) == (k_end * feed.dt_ns, 0.0, 0.0, 0.0)
    proc.wait_for_output(f"{Topics.OBSERVER_ERROR} is ")


# ---------------------------------------------------------------------------------------------
# VOLATILE cmd_vel and held commands
# ---------------------------------------------------------------------------------------------


def test_a_late_subscriber_gets_no_old_commands(domain_id: int, launcher: Launcher,
                                                probe: Probe) -> None:
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    feed = Feeder(probe, _scenario())
    proc = _guidance(launcher, domain_id)
    feed.connect(proc)
    for k in range(10):
        feed.step(k)
    feed.wait_command(9, [proc])
    assert len(feed.cmd.stamps) == 10
    late = Recorded("late")
    late.subscription = probe.node.create_subscription(
        TwistStamped, Topics.cmd_vel(feed.sensor.name), late, qos.COMMANDS)
    # what a late joiner got before (transient local, depth 1000): the writer's history
    replay: Any = Recorded("transient_local")
    replay.subscription = probe.node.create_subscription(
        TwistStamped, Topics.cmd_vel(feed.sensor.name), replay,
        QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    probe.spin_until(lambda: late.subscription.get_publisher_count() > 0,
                     what="the late subscriber's match", procs=[proc])
    feed.step(10)
    feed.wait_command(10, [proc])
    feed.wait_command(10, [proc], late)
    assert late.stamps == {10 * feed.dt_ns}, sorted(late.stamps)
    assert len(late.messages) == 1
    assert replay.messages == [] and replay.subscription.get_publisher_count() == 0


def test_commands_wait_in_order_for_min_command_subscribers(domain_id: int,
                                                            launcher: Launcher,
                                                            probe: Probe) -> None:
    from geometry_msgs.msg import TwistStamped

    feed = Feeder(probe, _scenario())
    proc = _guidance(launcher, domain_id, p("min_command_subscribers", 2))
    feed.connect(proc)
    for k in range(5):
        feed.step(k)
    # the steps are done (their health is out on /diagnostics) but no command has gone out
    want = {k * feed.dt_ns for k in range(5)}
    probe.spin_until(lambda: feed.diag.stamps >= want, what="the health of 5 steps",
                     procs=[proc], status=probe.stamp_summary)
    assert feed.cmd.messages == []
    second = Recorded("second")
    second.subscription = probe.node.create_subscription(
        TwistStamped, Topics.cmd_vel(feed.sensor.name), second, qos.COMMANDS)
    probe.spin_until(lambda: len(feed.cmd.messages) == 5 and len(second.messages) == 5,
                     what="the 5 held commands on both subscribers", procs=[proc],
                     status=probe.stamp_summary)
    for rec in (feed.cmd, second):
        assert [codecs.ns_from_stamp(m.header.stamp) for m in rec.messages] == sorted(want)
        assert all((m.twist.linear.x, m.twist.linear.y) != (0.0, 0.0) for m in rec.messages)


# ---------------------------------------------------------------------------------------------
# Command frames: base_link rotates by the odometry yaw; unicycle gives linear.x, angular.z
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["holonomic", "unicycle"])
def test_base_link_commands_follow_the_odometry_heading(kind: str, domain_id: int,
                                                        launcher: Launcher,
                                                        probe: Probe) -> None:
    from hazard_msgs_py.commands import UnicycleGains, unicycle, world_to_body

    scn = _scenario()
    feed = Feeder(probe, scn)
    proc = _guidance(launcher, domain_id, [*p("command_frame", "base_link"),
                                           *p("vehicle_kind", kind)])
    feed.connect(proc)
    # no odometry yet: no heading, so the zero (in the body frame)
    feed.step(0, odom=False)
    feed.wait_command(0, [proc])
    first = feed.cmd.messages[0]
    assert (first.twist.linear.x, first.twist.linear.y, first.twist.angular.z) == (0, 0, 0)
    assert first.header.frame_id == Frames.base_link(feed.sensor.name)
    # a vehicle heading 120 degrees, with a body frame of its own name
    yaw = math.radians(120.0)
    x, y = feed.sensor.position
    odom = codecs.encode_odom(feed.sensor.name, x, y, 0.0, 0.0, 0)
    odom.child_frame_id = "rover/base_footprint"
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = (math.sin(yaw / 2),
                                                                  math.cos(yaw / 2))
    feed.pub_odom.publish(odom)
    core = Guidance(scn)
    positions, values = np.array([[x, y]]), np.array([0.01])
    core.update(0, positions, values, feed.error)
    for k in range(1, 30):  # the odometry arrives on its own topic: the first step after it
        feed.step(k, odom=False)
        feed.wait_command(k, [proc])
        want = core.update(k, positions, values, feed.error).commands[0]
        msg = feed.cmd.messages[-1]
        got = (msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z)
        if got != (0.0, 0.0, 0.0):
            break
    else:
        pytest.fail("no command used the odometry's heading")
    vx, vy = float(want[0]), float(want[1])
    assert (vx, vy) != (0.0, 0.0)
    assert msg.header.frame_id == "rover/base_footprint"
    if kind == "holonomic":
        np.testing.assert_allclose(got, (*world_to_body(vx, vy, yaw), 0.0), rtol=0, atol=1e-12)
        assert math.hypot(got[0], got[1]) == pytest.approx(math.hypot(vx, vy), rel=1e-12)
    else:
        v, w = unicycle(vx, vy, yaw, UnicycleGains(), feed.sensor.vehicle.v_max)
        np.testing.assert_allclose(got, (v, 0.0, w), rtol=0, atol=1e-12)
        assert w != 0.0  # the desired direction is not the heading


def test_odometry_in_another_frame_or_from_the_future_is_counted_and_dropped(
        domain_id: int, launcher: Launcher, probe: Probe) -> None:
    from hazard_msgs_py.node_status import decode_node_status

    feed = Feeder(probe, _scenario())
    proc = _guidance(launcher, domain_id, [*p("command_frame", "base_link")])
    feed.connect(proc, clock=True)
    x, y = feed.sensor.position
    feed.clock(100)  # t = 1 s; max_steps_ahead 100: odometry after t = 2 s is future
    probe.spin_until(lambda: probe.node.count_publishers(Topics.CLOCK) > 0, what="clock")
    other = codecs.encode_odom(feed.sensor.name, x, y, 0.0, 0.0, 100 * feed.dt_ns)
    other.header.frame_id = "odom"
    future = codecs.encode_odom(feed.sensor.name, x, y, 0.0, 0.0, 300 * feed.dt_ns)

    def counts() -> dict[str, int]:
        out: dict[str, int] = {}
        for m in feed.diag.messages:
            out.update(decode_node_status(m).get("guidance", {}))
        return out

    def dropped() -> bool:  # /clock is best effort to the node: repeat until both are in
        feed.clock(100)
        feed.pub_odom.publish(other)
        feed.pub_odom.publish(future)
        c = counts()
        return c.get("frame", 0) >= 1 and c.get("future", 0) >= 1

    probe.spin_until(dropped, what="the guidance's frame and future rejections",
                     procs=[proc], status=lambda: str(counts()))
    # neither was used: a base_link command still has no heading, so it is the zero
    feed.step(100, odom=False)
    feed.wait_command(100, [proc])
    last = feed.cmd.messages[-1]
    assert (last.twist.linear.x, last.twist.linear.y) == (0.0, 0.0)
    assert "the guidance takes odometry in the map frame" in proc.output()


# ---------------------------------------------------------------------------------------------
# Bad settings
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("params", "line"), [
    (p("command_frame", "odom"), "parameter 'command_frame' = 'odom': allowed map, base_link"),
    (p("vehicle_kind", "car"), "parameter 'vehicle_kind' = 'car': allowed holonomic, unicycle"),
    (p("input_timeout", -1.0), "parameter 'input_timeout' = -1.0: allowed [0, inf]"),
    (p("vehicle_kind", "unicycle"), "parameter 'vehicle_kind' = 'unicycle' needs parameter "
                                    "'command_frame' = 'base_link', got 'map'"),
], ids=["command_frame", "vehicle_kind", "input_timeout", "unicycle_in_map"])
def test_bad_command_settings_give_one_line_and_exit_2(params: list[str], line: str,
                                                       domain_id: int,
                                                       launcher: Launcher) -> None:
    proc = launcher.node("guidance", domain_id, [*p("scenario", "paper"), *params])
    assert proc.wait(TIMEOUT) == EXIT_CONFIG, proc.output()[-2000:]
    lines = [x for x in proc.stderr().splitlines() if x.strip()]
    assert len(lines) == 1, proc.stderr()
    assert lines[0].startswith(f"guidance: error: {line}"), lines[0]
