"""The plant node: true process + vehicles, driven by velocity commands.

Publishes, at every step k (stamp t_k = k dt, sim time): ``/clock``, each sensor's
``/<sensor>/measurement`` (one-point PointCloud2 at its pose, NaN when inoperative) and
``/<sensor>/odom``, and the true field ``/plant/field``. Subscribes ``/<sensor>/cmd_vel``.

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
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from hazard_core.plant import Plant
from hazard_msgs_py import codecs, peers, qos, validate
from hazard_msgs_py.names import Topics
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

rel = Topics.relative  # every endpoint is relative to the node's namespace


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant")
        scenario, settings = configure(self, "plant")
        self.scenario = scenario
        self.mode = str(settings["mode"])
        self.rate = float(settings["rate"])
        self.command_timeout = float(settings["command_timeout"])
        self.odom_every = int(settings["odom_every"])
        self.min_clock_subscribers = int(settings["min_clock_subscribers"])
        self.peer_timeout = float(settings["peer_timeout"])
        self.wait_log_period = float(settings["wait_log_period"])
        self.core = Plant(scenario)
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        self.steps = scenario.time.steps
        mesh = self.core.disc.mesh
        self._x_nodes, self._y_nodes = mesh.x_nodes, mesh.y_nodes
        ev = {"event_callbacks": quiet_pub()}
        self.pub_clock = self.create_publisher(Clock, rel(Topics.CLOCK), qos.CLOCK, **ev)
        self.pub_field = self.create_publisher(PointCloud2, rel(Topics.PLANT_FIELD), qos.FIELDS,
                                               **ev)
        self.pub_meas = [self.create_publisher(PointCloud2, rel(Topics.measurement(n)),
                                               qos.LOCKSTEP, **ev) for n in self.names]
        self.pub_odom = [self.create_publisher(Odometry, rel(Topics.odom(n)), qos.LOCKSTEP, **ev)
                         for n in self.names]
        # Latest command per sensor: (stamp ns, vx, vy); lockstep keeps them by stamp.
        self._latest: list[tuple[int, float, float] | None] = [None] * len(self.names)
        self._by_stamp: list[dict[int, tuple[float, float]]] = [{} for _ in self.names]
        self._cmd_subs = [
            self.create_subscription(TwistStamped, rel(Topics.cmd_vel(n)),
                                     lambda msg, i=i: self._on_cmd(i, msg), qos.LOCKSTEP,
                                     event_callbacks=quiet_sub())
            for i, n in enumerate(self.names)]
        self.expected = validate.Expected.from_scenario(scenario, self._x_nodes, self._y_nodes)
        self._cmd_topics = [Topics.cmd_vel(n) for n in self.names]
        self.reporter = RejectionReporter(self, "plant", lambda: self.core.k * self.dt_ns)
        self.flood = validate.FloodGate()
        self.peers = peers.PeerWatch(self, peers.inputs("plant", self.names),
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
            f"{mesh.n_dofs} states, dt {scenario.time.dt} s, {self.steps} steps, {self.mode}")

    # ---------------------------------------------------------------- start gate
    def _check_gate(self) -> None:
        """Start once the graph is connected: a publisher on every cmd_vel (the guidance), a
        subscriber on the field (the observer) and ``min_clock_subscribers`` on /clock. Late
        joiners of the lockstep topics still get the first cycles (TRANSIENT_LOCAL), but a
        volatile /clock listener would miss them."""
        ready = (all(sub.get_publisher_count() > 0 for sub in self._cmd_subs)
                 and self.pub_field.get_subscription_count() > 0
                 and self.pub_clock.get_subscription_count() >= self.min_clock_subscribers)
        if not ready:
            waited = (self.get_clock().now() - self._gate_since).nanoseconds / 1e9
            if waited > 5.0:
                self._gate_since = self.get_clock().now()
                self.get_logger().info("plant: waiting for the guidance (cmd_vel publishers) "
                                       "and the observer (/plant/field subscriber)")
            return
        self._gate.cancel()
        self.peers.poll()  # the graph as it starts: fail before the first step
        self.started = True
        self._progress = self._logged = time.monotonic()
        if self.mode == "lockstep":
            self._watchdog = self.create_timer(min(0.1, self.wait_log_period),
                                               self._watch_peers)
        self._publish()
        if self.mode == "realtime":
            self._rebase()
            self._timer = self.create_timer(self.scenario.time.dt / self.rate, self._on_timer)

    def _rebase(self) -> None:
        self._wall0, self._k0 = time.monotonic(), self.core.k

    # ---------------------------------------------------------------- publishing
    def _publish(self) -> None:
        """Step k's outputs. The lockstep inputs go first (measurements, then the field the
        observer waits for), then /clock and odometry, which nobody in the cycle waits on."""
        k = self.core.k
        stamp = k * self.dt_ns
        meas = self.core.measurements()
        for i, pub in enumerate(self.pub_meas):
            x, y = meas.positions[i]
            pub.publish(codecs.encode_measurement(float(x), float(y), float(meas.values[i]),
                                                  stamp))
        self.pub_field.publish(codecs.encode_field(self._x_nodes, self._y_nodes,
                                                   self.core.field(), stamp))
        self.pub_clock.publish(codecs.encode_clock(stamp))
        if k % self.odom_every == 0 or k == self.steps:
            for i, pub in enumerate(self.pub_odom):
                x, y = meas.positions[i]
                vx, vy = meas.velocities[i]
                pub.publish(codecs.encode_odom(self.names[i], float(x), float(y), float(vx),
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
            now = self.core.k * self.dt_ns
            cmds = np.zeros((len(self.names), 2))
            for i, latest in enumerate(self._latest):
                if latest is not None and now - latest[0] <= timeout_ns:
                    cmds[i] = (latest[1], latest[2])
            self.core.step(cmds)
            self.flood.reached(self.core.k)
            self._publish()
            if self.done:
                break

    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "rate":
                value = float(p.value)
                if not 0.0 < value <= 1000.0:
                    return SetParametersResult(successful=False,
                                               reason="rate: allowed (0, 1000]")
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
