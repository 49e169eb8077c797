"""The observer node: the Galerkin estimator fed by every sensor's measurement.

For each stamp t_k it waits for every ``/<sensor>/measurement`` and the true ``/plant/field``
(the simulation's ground truth, used only to form the error), brings the estimate to t_k
(hazard_core.Observer) and publishes ``/observer/estimate``, ``/observer/error`` and
``/observer/l2_error`` stamped t_k.

Every input is validated first (:mod:`hazard_msgs_py.validate`); a bad one is dropped, counted
and reported (the node's status ``observer`` on ``/diagnostics``). A sensor whose processed
reading was NaN is inoperative for good (the plant never revives it), so a later finite
reading from it is rejected. Every input must come from the plant (or the bag player) alone
(:mod:`hazard_msgs_py.peers`, checked every 0.5 s; with ``peer_check`` ``fail`` another
publisher makes the node exit 1 naming it).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from hazard_core.observer import Observer
from hazard_msgs_py import codecs, peers, qos, validate
from hazard_msgs_py.codecs import FieldData, Measurement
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


class ObserverNode(Node):
    def __init__(self) -> None:
        super().__init__("observer")
        scenario, settings = configure(self, "observer")
        self.scenario = scenario
        self.core = Observer(scenario)
        self.mesh = self.core.disc.mesh
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        self.sync: StampSync[Measurement | FieldData] = StampSync([*self.names, FIELD])
        ev = {"event_callbacks": quiet_pub()}
        self.pub_est = self.create_publisher(PointCloud2, rel(Topics.OBSERVER_ESTIMATE),
                                             qos.FIELDS, **ev)
        self.pub_err = self.create_publisher(PointCloud2, rel(Topics.OBSERVER_ERROR), qos.FIELDS,
                                             **ev)
        self.pub_l2 = self.create_publisher(Vector3Stamped, rel(Topics.OBSERVER_L2_ERROR),
                                            qos.STREAM, **ev)
        for n in self.names:
            self.create_subscription(PointCloud2, rel(Topics.measurement(n)),
                                     lambda msg, n=n: self._on_measurement(n, msg), qos.LOCKSTEP,
                                     event_callbacks=quiet_sub())
        self.create_subscription(PointCloud2, rel(Topics.PLANT_FIELD), self._on_field,
                                 qos.FIELDS, event_callbacks=quiet_sub())
        self.expected = validate.Expected.from_scenario(scenario, self.mesh.x_nodes,
                                                        self.mesh.y_nodes)
        self.dead: set[str] = set()
        self.reporter = RejectionReporter(self, "observer", lambda: self.sync.last_done or 0)
        self.intake = validate.SyncIntake(self.sync, self.dt_ns, lambda: sim_now_ns(self),
                                          self.reporter.reject,
                                          max_ahead=int(settings["max_steps_ahead"]))
        sim_time = bool(self.get_parameter("use_sim_time").value)
        self.peers = peers.PeerWatch(self, peers.inputs("observer", self.names, sim_time),
                                     str(settings["peer_check"]), self.reporter,
                                     NodeFailedError)
        self.waiting = WaitNotice(self, "observer", self.sync, {
            **{n: self.resolve_topic_name(rel(Topics.measurement(n))) for n in self.names},
            FIELD: self.resolve_topic_name(rel(Topics.PLANT_FIELD)) + " (the true field)"})
        self.get_logger().info(f"observer: {self.core.disc.n} states, {len(self.names)} sensor(s)")

    def _on_measurement(self, name: str, msg: PointCloud2) -> None:
        operative = name not in self.dead
        got = self.intake.offer(Topics.measurement(name), name,
                                lambda w: validate.check_measurement(msg, self.expected, name, w,
                                                                     operative))
        if got is not None:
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
            try:
                out = self.core.update(k, positions, values, field.values)
            except ValueError as exc:  # validated inputs: should not happen
                self.get_logger().error(f"observer: step {k} failed: {exc}")
                continue
            self.dead.update(n for n, m in zip(self.names, meas, strict=True)
                             if isinstance(m, Measurement) and not m.has_reading)
            self.pub_est.publish(codecs.encode_field(self.mesh.x_nodes, self.mesh.y_nodes,
                                                     out.estimate, stamp))
            assert out.error is not None
            self.pub_err.publish(codecs.encode_field(self.mesh.x_nodes, self.mesh.y_nodes,
                                                     out.error, stamp))
            self.pub_l2.publish(codecs.encode_l2(stamp, out.l2_error, out.estimate_norm,
                                                 out.truth_norm))


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run(ObserverNode, "observer", args))


if __name__ == "__main__":
    main()
