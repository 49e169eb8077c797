"""The plant node: true process + vehicles, driven by velocity commands.

Publishes, at every step k (stamp t_k = k dt, sim time): ``/clock``, each sensor's
``/<sensor>/measurement`` (one-point PointCloud2 at its pose, NaN when inoperative) and
``/<sensor>/odom``, and the true field ``/plant/field``. Subscribes ``/<sensor>/cmd_vel``.
With ``readings`` batch (or both) every sensor's reading of the step goes out in one
``/plant/readings`` instead of (or besides) the per-sensor measurements: hazard run's path,
one message a step for the observer and the guidance (``intake`` batch) instead of one per
sensor.

* ``lockstep``: steps from t_k only once a command stamped t_k has come for every sensor (the
  guidance sends zero for an inoperative one, whose vehicle is stopped whatever it is sent), so
  the cycle closes through the guidance even when no sensor is live, and a run is deterministic
  and equals the in-process hazard_core run.
* ``realtime``: steps on a wall timer at ``rate`` sim seconds per wall second with the latest
  command of each vehicle; a command older than ``command_timeout`` (sim s) stops it.

Every command is validated first (:mod:`hazard_msgs_py.validate`): finite, in the ``map``
frame, stamped exactly the current step (the plant is the time source: nothing can be stamped
after it), one per sensor and step, and within the topic's rate limit (validate.FloodGate).
A bad one is dropped, counted and reported (the node's status ``plant`` on ``/diagnostics``).
In realtime a command for a step the plant has already left is late, not bad: it is ignored
without a warning, as before.

Every ``cmd_vel`` must come from the guidance alone (:mod:`hazard_msgs_py.peers`), checked at
the start and every 0.5 s: another publisher is an error on /diagnostics and in the log, and
with ``peer_check`` ``fail`` (hazard run) the plant exits 1 naming it.

External vehicles (``vehicles: external``, ``mode: realtime`` only; lockstep exits 2): the
plant neither moves the sensors nor takes ``cmd_vel`` (the vehicle stack does) nor publishes
odometry (the vehicle does). It subscribes each ``<sensor>/odom`` (nav_msgs/Odometry,
:data:`ODOM_QOS`: best effort, volatile, so it matches every publisher),
keeps a :class:`~hazard_msgs_py.poses.PoseHistory` per sensor and at each step k reads the
simulated field at the pose interpolated to the step's time (GADEN's simulated gas sensor
does the same with a real robot), publishing the measurement at that pose.

* Clock rule (``odom_time``): ``sim``, the vehicle runs on the graph's ``/clock``
  (use_sim_time), so step k is at stamp k dt; ``wall``, its stamps are system time and step k
  is at the plant's start (system time when step 0 is published) + k dt, which holds only at
  ``rate`` 1 (enforced at start and on a parameter change).
* A reading is withheld (no measurement for that sensor at that step: a NaN would say the
  sensor is inoperative) when there is no odometry at or before the step's time, when the
  newest is older than ``odom_timeout`` (one warning per episode naming the sensor and the
  age, and a line when readings resume), or when the pose is outside the domain (a warning
  naming the sensor, the pose and the rule at the episode's start and every
  :data:`WITHHELD_LOG_PERIOD_S` s while it lasts). Outside the domain the simulated plume does
  not exist: clamping the pose to the wall would report a reading where the vehicle is not,
  and zero would claim knowledge the model does not have.
* Odometry in another frame than ``odom_frame``, with a non-finite pose, stamped more than
  ``odom_future_tolerance`` after the present, undecodable, or a duplicate stamp, is counted
  and dropped through the node's RejectionReporter and never moves the pose.
* The start gate waits for a publisher on every ``<sensor>/odom`` (the vehicles) besides the
  guidance's ``cmd_vel`` publishers (which the vehicles take), the observer and the /clock
  listeners.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from hazard_core.plant import Plant
from hazard_msgs_py import codecs, peers, qos, validate, wire
from hazard_msgs_py.lifecycle import ManagedNode
from hazard_msgs_py.names import Topics
from hazard_msgs_py.poses import FrameOffset, PoseHistory
from hazard_msgs_py.runtime import (
    NodeFailedError,
    RejectionReporter,
    configure,
    quiet_pub,
    quiet_sub,
    run,
)
from hazard_msgs_py.validate import Reasons, Rejection

MAX_CATCH_UP = 10  # realtime: at most this many steps per timer tick
ODOM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
"""External vehicles' odometry: BEST_EFFORT and VOLATILE match every publisher (reliable or
best effort, volatile or transient local, as vehicle stacks variously offer it); KEEP_LAST 100
(2 s at 50 Hz) so a burst (a vehicle that catches up after a hiccup) is not cut to the last few
samples, as the sensor-data profile's depth 5 would."""
WITHHELD_LOG_PERIOD_S = 2.0
"""External vehicles: while a sensor's pose stays outside the domain, say so this often
(wall s)."""

rel = Topics.relative  # every endpoint is relative to the node's namespace


class PlantNode(ManagedNode):
    def __init__(self) -> None:
        super().__init__("plant")

    @property
    def finished(self) -> bool:
        """The run has reached t_end (read after a step: set by :meth:`_publish`)."""
        return self.done

    def build(self) -> None:
        """Configure (hazard_msgs_py.lifecycle): the scenario, the plant, the endpoints; the
        first step goes out once the node is active and the graph is connected."""
        scenario, settings = configure(self, "plant")
        self.scenario = scenario
        self.mode = str(settings["mode"])
        self.rate = float(settings["rate"])
        self.command_timeout = float(settings["command_timeout"])
        self.odom_every = int(settings["odom_every"])
        self.min_clock_subscribers = int(settings["min_clock_subscribers"])
        self.peer_timeout = float(settings["peer_timeout"])
        self.wait_log_period = float(settings["wait_log_period"])
        self.external = settings["vehicles"] == "external"
        self.core = Plant(scenario, external=self.external)
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        self.steps = scenario.time.steps
        mesh = self.core.disc.mesh
        self._x_nodes, self._y_nodes = mesh.x_nodes, mesh.y_nodes
        self.pub_clock = self.create_publisher(Clock, rel(Topics.CLOCK), qos.CLOCK,
                                               event_callbacks=quiet_pub())
        self.pub_field = self.create_publisher(PointCloud2, rel(Topics.PLANT_FIELD), qos.FIELDS,
                                               event_callbacks=quiet_pub())
        # readings per_sensor (the contract), batch (one plant/readings a step) or both
        readings = str(settings["readings"])
        self.pub_meas = [self.create_publisher(PointCloud2, rel(Topics.measurement(n)),
                                               qos.LOCKSTEP, event_callbacks=quiet_pub())
                         for n in self.names] if readings != "batch" else []
        self.pub_batch = self.create_publisher(
            PointCloud2, rel(Topics.PLANT_READINGS), qos.LOCKSTEP,
            event_callbacks=quiet_pub()) if readings != "per_sensor" else None
        self.pub_odom = [self.create_publisher(Odometry, rel(Topics.odom(n)), qos.LOCKSTEP,
                                               event_callbacks=quiet_pub())
                         for n in self.names] if not self.external else []
        # the per-step messages pre-serialized (hazard_msgs_py.wire), static parts built once
        self._wire_meas = wire.MeasurementWire()
        self._wire_batch = wire.ReadingsWire(len(self.names))
        self._wire_field = wire.FieldWire(self._x_nodes, self._y_nodes)
        self._wire_clock = wire.ClockWire()
        self._wire_odom = [wire.OdomWire(n) for n in self.names]
        # Latest command per sensor: (stamp ns, vx, vy); lockstep keeps them by stamp.
        self._latest: list[tuple[int, float, float] | None] = [None] * len(self.names)
        self._by_stamp: list[dict[int, tuple[float, float]]] = [{} for _ in self.names]
        self._cmd_subs = [
            self.create_subscription(TwistStamped, rel(Topics.cmd_vel(n)),
                                     partial(self._on_cmd, i), qos.COMMANDS,
                                     event_callbacks=quiet_sub())
            for i, n in enumerate(self.names)] if not self.external else []
        self.expected = validate.Expected.from_scenario(scenario, self._x_nodes, self._y_nodes)
        self._cmd_topics = [Topics.cmd_vel(n) for n in self.names]
        self.reporter = RejectionReporter(self, "plant", lambda: self.core.k * self.dt_ns)
        self.flood = validate.FloodGate()
        if self.external:
            self._setup_external(settings)
        self.peers = peers.PeerWatch(self, peers.inputs("plant", self.names,
                                                        external=self.external),
                                     str(settings["peer_check"]), self.reporter,
                                     NodeFailedError)
        self.done = False
        self.started = False
        self._gate_since = self.get_clock().now()
        self._gate = self.create_timer(0.02, self._check_gate)
        if self.mode == "realtime":
            self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"plant: scenario '{scenario.name}', {len(self.names)} sensor(s), "
            f"{mesh.n_dofs} states, dt {scenario.time.dt} s, {self.steps} steps, {self.mode}"
            + (f", external vehicles (odometry in '{self.odom_frame}', {self.odom_time} time, "
               f"odom_timeout {self.odom_timeout_ns / 1e9:g} s)" if self.external else ""))

    def _setup_external(self, settings: Mapping[str, Any]) -> None:
        """External vehicles: a pose history and an odometry subscription per sensor."""
        self.odom_frame = str(settings["odom_frame"])
        self.odom_time = str(settings["odom_time"])
        self.odom_timeout_ns = codecs.ns_from_seconds(float(settings["odom_timeout"]))
        self.odom_tolerance_ns = codecs.ns_from_seconds(float(settings["odom_future_tolerance"]))
        offset = FrameOffset.from_sequence(settings["odom_offset"])
        self.poses = [PoseHistory(self.odom_timeout_ns, offset) for _ in self.names]
        self._odom_topics = [Topics.odom(n) for n in self.names]
        self._epoch_ns = 0  # odom_time wall: the system time of step 0
        self._withheld: list[str | None] = [None] * len(self.names)
        self._withheld_since = [0] * len(self.names)
        self._withheld_logged = [0.0] * len(self.names)
        self._odom_subs = [
            self.create_subscription(Odometry, rel(Topics.odom(n)),
                                     partial(self._on_odom, i), ODOM_QOS,
                                     event_callbacks=quiet_sub())
            for i, n in enumerate(self.names)]
        self._guidance_topics = [self.resolve_topic_name(rel(Topics.cmd_vel(n)))
                                 for n in self.names]

    # ---------------------------------------------------------------- start gate
    def _check_gate(self) -> None:
        """Start once the graph is connected: a publisher on every cmd_vel (the guidance), a
        subscriber on the field (the observer) and ``min_clock_subscribers`` on /clock. Late
        joiners of the lockstep topics still get the first cycles (TRANSIENT_LOCAL), but a
        volatile /clock listener would miss them."""
        ready = (all(sub.get_publisher_count() > 0 for sub in self._cmd_subs)
                 and self.pub_field.get_subscription_count() > 0
                 and self.pub_clock.get_subscription_count() >= self.min_clock_subscribers)
        if self.external:  # the vehicles publish odometry; the guidance commands them
            ready = (ready and all(sub.get_publisher_count() > 0 for sub in self._odom_subs)
                     and all(self.count_publishers(t) > 0 for t in self._guidance_topics))
        if not ready:
            waited = (self.get_clock().now() - self._gate_since).nanoseconds / 1e9
            if waited > 5.0:
                self._gate_since = self.get_clock().now()
                self.get_logger().info(
                    "plant: waiting for the vehicles (<sensor>/odom publishers), the guidance "
                    "(cmd_vel publishers) and the observer (/plant/field subscriber)"
                    if self.external else "plant: waiting for the guidance (cmd_vel "
                    "publishers) and the observer (/plant/field subscriber)")
            return
        self._gate.cancel()
        self.peers.poll()  # the graph as it starts: fail before the first step
        self.started = True
        self._progress = self._logged = time.monotonic()
        if self.mode == "lockstep":
            self._watchdog = self.create_timer(min(0.1, self.wait_log_period),
                                               self._watch_peers)
        else:  # step k is due at this moment + k dt / rate, however long step 0 takes
            self._rebase()
        if self.external:  # odom_time wall: step k is read at the same moment + k dt
            self._epoch_ns = time.time_ns()
        self._publish()
        if self.mode == "realtime":
            self._timer = self.create_timer(self.scenario.time.dt / self.rate, self._on_timer)

    def _rebase(self) -> None:
        self._wall0, self._k0 = time.monotonic(), self.core.k

    # ---------------------------------------------------------------- publishing
    def _publish(self) -> None:
        """Step k's outputs. The lockstep inputs go first (the readings, batched first, then
        the field the observer waits for), then /clock and odometry, which nobody in the cycle
        waits on."""
        k = self.core.k
        stamp = k * self.dt_ns
        if self.external:
            self._read_external(stamp)
        meas = self.core.measurements()
        if self.pub_batch is not None:  # simulated vehicles only: no reading is withheld
            self.pub_batch.publish(self._wire_batch.encode(meas.positions, meas.values, stamp))
        for i, pub in enumerate(self.pub_meas):
            x, y = meas.positions[i]
            if x != x:  # external vehicles: withheld (NaN position), nothing to publish
                continue
            pub.publish(self._wire_meas.encode(float(x), float(y), float(meas.values[i]),
                                               stamp))
        self.pub_field.publish(self._wire_field.encode(self.core.field(), stamp))
        self.pub_clock.publish(self._wire_clock.encode(stamp))
        if k % self.odom_every == 0 or k == self.steps:
            for i, pub in enumerate(self.pub_odom):
                x, y = meas.positions[i]
                vx, vy = meas.velocities[i]
                pub.publish(self._wire_odom[i].encode(float(x), float(y), float(vx),
                                                      float(vy), stamp))
        if k >= self.steps and not self.done:
            self.done = True
            if self.mode == "realtime":
                self._timer.cancel()
            self.get_logger().info(f"plant: reached t_end = {k * self.dt_ns / 1e9:g} s")

    # ---------------------------------------------------------------- commands
    def _on_cmd(self, i: int, msg: TwistStamped) -> None:
        now = self.core.k * self.dt_ns
        cmd = (self.flood.admit(self._cmd_topics[i])
               or validate.check_command(msg, self.expected, self.names[i],
                                         validate.window_at(now)))
        if (not isinstance(cmd, Rejection) and self.mode == "lockstep"
                and cmd.stamp_ns in self._by_stamp[i]):
            cmd = validate.duplicate(cmd.stamp_ns)
        if isinstance(cmd, Rejection):
            if not (cmd.reason == Reasons.STALE and self.mode == "realtime"):
                self.reporter.reject(self._cmd_topics[i], cmd)
            return
        latest = self._latest[i]
        if latest is None or cmd.stamp_ns >= latest[0]:
            self._latest[i] = (cmd.stamp_ns, cmd.vx, cmd.vy)
        if self.mode == "lockstep":
            self._by_stamp[i][cmd.stamp_ns] = (cmd.vx, cmd.vy)
            if self.started:
                self._try_lockstep_step()

    def _try_lockstep_step(self) -> None:
        while not self.done:
            now = self.core.k * self.dt_ns
            if not all(now in cmds for cmds in self._by_stamp):
                return
            cmds = np.zeros((len(self.names), 2))
            for i in range(len(self.names)):
                c = self._by_stamp[i].pop(now, None)
                if c is not None:
                    cmds[i] = c
                for s in [s for s in self._by_stamp[i] if s < now]:
                    del self._by_stamp[i][s]
            self.core.step(cmds)
            self.flood.reached(self.core.k)
            self._publish()
            self._progress = self._logged = time.monotonic()

    # ---------------------------------------------------------------- external vehicles
    def _odom_present_ns(self) -> int:
        """The present on the vehicles' clock: the current step (sim) or system time (wall)."""
        return self.core.k * self.dt_ns if self.odom_time == "sim" else time.time_ns()

    def _on_odom(self, i: int, msg: Odometry) -> None:
        topic = self._odom_topics[i]
        got = (self.flood.admit(topic)
               or validate.check_odom(msg, self.odom_frame, self._odom_present_ns(),
                                      self.odom_tolerance_ns))
        if isinstance(got, Rejection):
            self.reporter.reject(topic, got)
            return
        hist = self.poses[i]
        if not hist.add(got.stamp_ns, got.x, got.y, got.yaw):
            if hist.oldest_ns is not None and got.stamp_ns < hist.oldest_ns:
                self.reporter.reject(topic, Rejection(
                    Reasons.STALE, f"odom stamp {got.stamp_ns} ns is older than the "
                    f"{len(hist)} samples kept (from {hist.oldest_ns} ns)"))
            else:
                self.reporter.reject(topic, validate.duplicate(got.stamp_ns))

    def _read_external(self, stamp: int) -> None:
        """Step k's readings at the vehicles' poses at its time (module docstring rules)."""
        query = stamp if self.odom_time == "sim" else self._epoch_ns + stamp
        lx, ly = self.scenario.domain.lx, self.scenario.domain.ly
        positions: list[tuple[float, float] | None] = []
        for i, hist in enumerate(self.poses):
            pose = hist.at(query)
            if pose is None:
                age = hist.age_ns(query)
                if age is None or age < 0:
                    why = ("none", f"no odometry at or before t = {stamp / 1e9:g} s on "
                           f"{self._odom_topics[i]} yet")
                else:
                    why = ("stale", f"its newest odometry is {age / 1e9:.3f} s old at t = "
                           f"{stamp / 1e9:g} s (odom_timeout {self.odom_timeout_ns / 1e9:g} s)")
                self._withhold(i, stamp, *why)
                positions.append(None)
            elif not (0.0 <= pose.x <= lx and 0.0 <= pose.y <= ly):
                self._withhold(i, stamp, "outside",
                               f"pose ({pose.x:.6g}, {pose.y:.6g}) m at t = {stamp / 1e9:g} s "
                               f"is outside the domain [0, {lx:g}] x [0, {ly:g}] (the "
                               "simulated plume exists inside it only)")
                positions.append(None)
            else:
                if self._withheld[i] is not None:
                    self.get_logger().info(
                        f"plant: {self.names[i]}: readings resume at t = {stamp / 1e9:g} s "
                        f"after {(stamp - self._withheld_since[i]) / 1e9:g} s withheld")
                    self._withheld[i] = None
                positions.append((pose.x, pose.y))
        self.core.read_at(positions)

    def _withhold(self, i: int, stamp: int, kind: str, detail: str) -> None:
        """Say why sensor i's reading is withheld: once when an episode of one kind starts;
        an outside-domain episode again every WITHHELD_LOG_PERIOD_S s while it lasts."""
        now = time.monotonic()
        new = self._withheld[i] != kind
        if new:
            if self._withheld[i] is None:
                self._withheld_since[i] = stamp
            self._withheld[i] = kind
        elif kind != "outside" or now - self._withheld_logged[i] < WITHHELD_LOG_PERIOD_S:
            return
        self._withheld_logged[i] = now
        self.get_logger().warning(f"plant: {self.names[i]}: reading withheld: {detail}")

    def _watch_peers(self) -> None:
        """Lockstep: while a command for the current step is missing, say which and for how
        long every ``wait_log_period`` s; give up after ``peer_timeout`` s (if > 0) with one
        error line and exit code 1. A peer that comes back (a restarted guidance) resumes the
        run where it stopped."""
        if self.done:
            return
        now = self.core.k * self.dt_ns
        missing = [self._cmd_topics[i] for i, cmds in enumerate(self._by_stamp)
                   if now not in cmds]
        if not missing:
            return
        t = time.monotonic()
        waited = t - self._progress
        if self.peer_timeout > 0.0 and waited > self.peer_timeout:
            raise NodeFailedError(
                f"no command on {', '.join(missing)} for step t = {now / 1e9:g} s for "
                f"{waited:.1f} s (peer_timeout {self.peer_timeout:g} s): are the guidance and the "
                "observer it waits for running?")
        if t - self._logged >= self.wait_log_period:
            self._logged = t
            limit = (f"giving up after peer_timeout {self.peer_timeout:g} s"
                     if self.peer_timeout > 0.0 else "peer_timeout 0: waiting for ever")
            self.get_logger().warn(
                f"plant: t = {now / 1e9:g} s: no command for {waited:.1f} s on "
                f"{', '.join(missing)}; waiting ({limit})")

    def _on_timer(self) -> None:
        """Realtime: step as often as the wall clock asks (sim = rate x wall since start),
        catching up at most ``MAX_CATCH_UP`` steps per tick when a tick came late."""
        if self.done:
            return
        wall = time.monotonic() - self._wall0
        due = int(self._k0 + wall * self.rate / self.scenario.time.dt + 1e-9)
        timeout_ns = codecs.ns_from_seconds(self.command_timeout)
        for _ in range(min(due - self.core.k, MAX_CATCH_UP)):
            if self.external:  # the vehicles move themselves
                self.core.advance()
                self.flood.reached(self.core.k)
                self._publish()
                if self.finished:
                    break
                continue
            now = self.core.k * self.dt_ns
            cmds = np.zeros((len(self.names), 2))
            for i, latest in enumerate(self._latest):
                if latest is not None and now - latest[0] <= timeout_ns:
                    cmds[i] = (latest[1], latest[2])
            self.core.step(cmds)
            self.flood.reached(self.core.k)
            self._publish()
            if self.finished:
                break

    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "rate":
                value = float(p.value)
                if not 0.0 < value <= 1000.0:
                    return SetParametersResult(successful=False,
                                               reason="rate: allowed (0, 1000]")
                if self.external and self.odom_time == "wall" and value != 1.0:
                    return SetParametersResult(
                        successful=False, reason="rate: odom_time 'wall' needs rate 1.0 "
                        "(wall-clock odometry stamps map onto step times one to one)")
                self.rate = value
                if self.started:
                    self._rebase()
                    self._timer.timer_period_ns = int(self.scenario.time.dt / value * 1e9)
                    self._timer.reset()
        return SetParametersResult(successful=True)


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run(PlantNode, "plant", args))


if __name__ == "__main__":
    main()
