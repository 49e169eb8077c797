"""The observer node: the Galerkin estimator fed by every sensor's measurement.

Three intakes (setting ``intake``):

* ``grid`` (default; the plant's graph, lockstep or realtime): for each stamp t_k it waits for
  every ``<sensor>/measurement`` and the true ``plant/field`` (the simulation's ground truth,
  used only to form the error), brings the estimate to t_k (hazard_core.Observer) and publishes
  ``observer/estimate``, ``observer/error`` and ``observer/l2_error`` stamped t_k.
* ``batch`` (hazard run): as grid, with every sensor's reading of t_k in one
  ``plant/readings`` message (the plant's ``readings`` batch or both): one wake per step
  instead of one per sensor.
* ``stamped`` (real sensors, no plant needed): readings come at any rate and stamp from any
  source (the measurement message carries the pose at its stamp); the node steps on its own
  clock, sim or wall, at dt, and closes step k ``max_latency`` after t_k, injecting each
  reading in its step (:mod:`hazard_msgs_py.intake`). ``observer/error`` and
  ``observer/l2_error`` go out only for a step whose true field came (a plant is running).
  A sensor silent for ``reading_gap`` s is reported on /diagnostics.

With a tracked covariance (a Kalman filter, or a sensor guided by a truth-free measure) it also
publishes ``observer/variance``: the variance and the neighbour covariances from which the
guidance computes sigma^2 and its gradient exactly (hazard_core.covariance.ElementCovariance).
All topics are relative to the node's namespace.

Every input is validated first (:mod:`hazard_msgs_py.validate`); a bad one is dropped, counted
and reported (the node's status ``observer`` on ``/diagnostics``). On the grid intake a sensor
whose processed reading was NaN is inoperative for good (the plant never revives it), so a
later finite reading from it is rejected. Every input must come from the plant (or the bag
player) alone (:mod:`hazard_msgs_py.peers`, checked every 0.5 s; with ``peer_check`` ``fail``
another publisher makes the node exit 1 naming it); the stamped intake takes readings from
any publisher. A node missing inputs says which every 5 s.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from functools import partial

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import ROSClock
from sensor_msgs.msg import PointCloud2

from hazard_core.covariance import local_covariance
from hazard_core.observer import Observer
from hazard_msgs_py import codecs, peers, qos, validate, wire
from hazard_msgs_py.codecs import FieldData, Measurement
from hazard_msgs_py.intake import SensorReadings, StampedReadings
from hazard_msgs_py.lifecycle import ManagedNode
from hazard_msgs_py.names import Topics
from hazard_msgs_py.runtime import (
    NodeFailedError,
    RejectionReporter,
    WaitNotice,
    configure,
    quiet_pub,
    quiet_sub,
    run,
    sim_now_ns,
)
from hazard_msgs_py.sync import StampSync

FIELD = "/field"

rel = Topics.relative  # every endpoint is relative to the node's namespace


class ObserverNode(ManagedNode):
    def __init__(self) -> None:
        super().__init__("observer")

    def build(self) -> None:
        """Configure (hazard_msgs_py.lifecycle): the scenario, the estimator, the endpoints."""
        scenario, settings = configure(self, "observer")
        self.scenario = scenario
        self.core = Observer(scenario)
        self.mesh = self.core.disc.mesh
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        self.stamped = str(settings["intake"]) == "stamped"
        self.sync: StampSync[Measurement | FieldData] = StampSync([*self.names, FIELD])
        self.pub_est = self.create_publisher(PointCloud2, rel(Topics.OBSERVER_ESTIMATE),
                                             qos.FIELDS, event_callbacks=quiet_pub())
        self.pub_err = self.create_publisher(PointCloud2, rel(Topics.OBSERVER_ERROR), qos.FIELDS,
                                             event_callbacks=quiet_pub())
        self.pub_l2 = self.create_publisher(Vector3Stamped, rel(Topics.OBSERVER_L2_ERROR),
                                            qos.STREAM, event_callbacks=quiet_pub())
        self.pub_var = (self.create_publisher(PointCloud2, rel(Topics.OBSERVER_VARIANCE),
                                              qos.FIELDS, event_callbacks=quiet_pub())
                        if self.core.covariance() is not None or self.core.kind == "kalman"
                        else None)
        # the per-step messages pre-serialized (hazard_msgs_py.wire), static parts built once
        self._wire_field = wire.FieldWire(self.mesh.x_nodes, self.mesh.y_nodes)
        self._wire_var = wire.VarianceWire(self.mesh.x_nodes, self.mesh.y_nodes)
        self._wire_l2 = wire.L2Wire()
        self.create_subscription(PointCloud2, rel(Topics.PLANT_FIELD),
                                 self._on_truth if self.stamped else self._on_field,
                                 qos.FIELDS, event_callbacks=quiet_sub())
        self.expected = validate.Expected.from_scenario(scenario, self.mesh.x_nodes,
                                                        self.mesh.y_nodes)
        self.dead: set[str] = set()
        self.reporter = RejectionReporter(self, "observer", self._progress_ns)
        self.intake = validate.SyncIntake(self.sync, self.dt_ns, lambda: sim_now_ns(self),
                                          self.reporter.reject,
                                          max_ahead=int(settings["max_steps_ahead"]))
        sim_time = bool(self.get_parameter("use_sim_time").value)
        batch = str(settings["intake"]) == "batch"  # the grid's readings in one message
        rules = peers.inputs("observer", self.names, sim_time, batch=batch)
        if self.stamped:  # readings may come from any source; the truth only from a plant
            rules = tuple(r for r in rules if Topics.sensor_of(r.topic) is None)
        self.peers = peers.PeerWatch(self, rules, str(settings["peer_check"]), self.reporter,
                                     NodeFailedError)
        self.readings = StampedReadings(
            self.names, self.dt_ns, codecs.ns_from_seconds(settings["max_latency"]),
            codecs.ns_from_seconds(settings["reading_hold"]),
            codecs.ns_from_seconds(settings["future_tolerance"]),
            codecs.ns_from_seconds(settings["reading_gap"]), once=self.core.kind == "kalman")
        # the one input path of the sensors' readings (hazard_msgs_py.intake), either intake
        self.sensors = SensorReadings(
            self, self.names, self.expected, self.intake, self.reporter,
            sink=self.readings if self.stamped else None,
            on_grid=None if self.stamped else self._on_measurement,
            operative=lambda n: n not in self.dead,
            batch=batch)
        topics = self.topics = self.sensors.topics
        if self.stamped:
            self.truth: dict[int, FieldData] = {}
            self.create_timer(scenario.time.dt, self._tick)  # on the node clock, sim or wall
            self.create_timer(0.5, partial(self.sensors.check_gaps, "observer",
                                           "the estimate runs on the model there"))
        else:
            self.waiting = WaitNotice(self, "observer", self.sync, {
                **topics,
                FIELD: self.resolve_topic_name(rel(Topics.PLANT_FIELD)) + " (the true field)"})
        self.get_logger().info(
            f"observer: {self.core.disc.n} states, {len(self.names)} sensor(s), "
            f"{self.core.kind}, intake {settings['intake']}"
            + (", publishing its variance" if self.pub_var is not None else ""))

    def _progress_ns(self) -> int:
        if self.stamped:
            return max(self.readings.closed_ns or 0, 0)
        return self.sync.last_done or 0

    # ------------------------------------------------------------------ grid intake
    def _on_measurement(self, name: str, got: Measurement) -> None:
        self._process(self.sync.add(name, got.stamp_ns, got))

    def _on_field(self, msg: PointCloud2) -> None:
        got = self.intake.offer(Topics.PLANT_FIELD, FIELD, lambda w: validate.check_field(
            msg, self.expected, w, "field"))
        if got is not None:
            self._process(self.sync.add(FIELD, got.stamp_ns, got))

    def _process(self, ready: list[tuple[int, dict[str, Measurement | FieldData]]]) -> None:
        for stamp, items in ready:
            k = round(stamp / self.dt_ns)
            meas = [items[n] for n in self.names]
            field = items[FIELD]
            assert isinstance(field, FieldData)
            positions = np.array([[m.x, m.y] for m in meas if isinstance(m, Measurement)])
            values = np.array([m.value for m in meas if isinstance(m, Measurement)])
            if self._step(k, stamp, positions, values, field):
                self.dead.update(n for n, m in zip(self.names, meas, strict=True)
                                 if isinstance(m, Measurement) and not m.has_reading)

    def _step(self, k: int, stamp: int, positions: np.ndarray, values: np.ndarray,
              truth: FieldData | None) -> bool:
        """Bring the estimate to step k and publish it (with the error when ``truth``)."""
        try:
            out = self.core.update(k, positions, values,
                                   truth.values if truth is not None else None)
        except ValueError as exc:  # validated inputs: should not happen
            self.get_logger().error(f"observer: step {k} failed: {exc}")
            return False
        self.pub_est.publish(self._wire_field.encode(out.estimate, stamp))
        if self.pub_var is not None and out.covariance is not None:
            self.pub_var.publish(self._wire_var.encode(local_covariance(out.covariance), stamp))
        if out.error is not None:
            self.pub_err.publish(self._wire_field.encode(out.error, stamp))
            self.pub_l2.publish(self._wire_l2.encode(stamp, out.l2_error, out.estimate_norm,
                                                     out.truth_norm))
        return True

    # ------------------------------------------------------------------ stamped intake
    def _now_ns(self) -> int:
        now: int = self.get_clock().now().nanoseconds
        return now

    def _on_truth(self, msg: PointCloud2) -> None:
        """The plant's true field, kept by stamp for the step it belongs to (optional)."""
        got = validate.check_field(msg, self.expected, validate.Window(0, 2**62), "field")
        if isinstance(got, validate.Rejection):
            self.reporter.reject(Topics.PLANT_FIELD, got)
            return
        closed = self.readings.closed_ns
        if closed is None or got.stamp_ns > closed:
            self.truth[got.stamp_ns] = got
            while len(self.truth) > 1000:
                del self.truth[min(self.truth)]

    def _tick(self) -> None:
        now = self._now_ns()
        clock = self.get_clock()
        sim = isinstance(clock, ROSClock) and clock.ros_time_is_active
        if sim and now == 0 and self.readings.origin_ns is None:
            return  # on sim time, before the first /clock
        self.readings.start(now, sim)
        for step in self.readings.due(now):
            truth = self.truth.pop(step.stamp_ns, None)
            for old in [t for t in self.truth if t < step.stamp_ns]:
                del self.truth[old]
            self._step(step.k, step.stamp_ns, step.positions, step.values, truth)



def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run(ObserverNode, "observer", args))


if __name__ == "__main__":
    main()
