"""The guidance node: each sensor's accumulated mass, mode and velocity command.

For each stamp t_k it waits for every ``/<sensor>/measurement`` and ``/observer/error``, runs
hazard_core.Guidance (mass of eq. (8), Table I or II, eqs. (10)-(14)) and publishes
``/<sensor>/cmd_vel`` stamped t_k for every sensor (zero for an inoperative one: its vehicle
holds still, and the lockstep cycle still closes when every sensor is inoperative) and the
sensors' health on ``/diagnostics``: level OK when
sensitive, WARN neutral, ERROR averse, STALE inoperative, with mass, m_thresh, m_max, mode,
life left and the step's located events.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from hazard_core.guidance import Guidance
from hazard_core.policy import Mode
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.codecs import CodecError, FieldData, Measurement, SensorHealth
from hazard_msgs_py.names import Topics
from hazard_msgs_py.runtime import configure, quiet_pub, quiet_sub, run
from hazard_msgs_py.sync import StampSync

ERROR = "/error"


class GuidanceNode(Node):
    def __init__(self) -> None:
        super().__init__("guidance")
        scenario, _ = configure(self, "guidance")
        self.scenario = scenario
        self.core = Guidance(scenario)
        self.mesh = self.core.mesh
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        self.sync: StampSync[Measurement | FieldData] = StampSync([*self.names, ERROR])
        self.pub_cmd = [self.create_publisher(TwistStamped, Topics.cmd_vel(n), qos.LOCKSTEP,
                                              event_callbacks=quiet_pub()) for n in self.names]
        self.pub_diag = self.create_publisher(DiagnosticArray, Topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS, event_callbacks=quiet_pub())
        for n in self.names:
            self.create_subscription(PointCloud2, Topics.measurement(n),
                                     lambda msg, n=n: self._on_measurement(n, msg), qos.LOCKSTEP,
                                     event_callbacks=quiet_sub())
        self.create_subscription(PointCloud2, Topics.OBSERVER_ERROR, self._on_error, qos.FIELDS,
                                 event_callbacks=quiet_sub())
        self.bad_messages = 0
        self.get_logger().info(
            f"guidance: {len(self.names)} sensor(s), policy {scenario.guidance.policy}")

    def _bad(self, topic: str, exc: Exception) -> None:
        self.bad_messages += 1
        self.get_logger().warn(f"dropped a bad message on {topic}: {exc}",
                               throttle_duration_sec=5.0)

    def _on_measurement(self, name: str, msg: PointCloud2) -> None:
        try:
            m = codecs.decode_measurement(msg)
            self.mesh.locate(m.x, m.y)
        except (CodecError, ValueError) as exc:
            self._bad(Topics.measurement(name), exc)
            return
        self._process(self.sync.add(name, m.stamp_ns, m))

    def _on_error(self, msg: PointCloud2) -> None:
        try:
            f = codecs.decode_field(msg, self.mesh.full_shape)
        except CodecError as exc:
            self._bad(Topics.OBSERVER_ERROR, exc)
            return
        self._process(self.sync.add(ERROR, f.stamp_ns, f))

    def _process(self, ready: list[tuple[int, dict[str, Measurement | FieldData]]]) -> None:
        for stamp, items in ready:
            k = round(stamp / self.dt_ns)
            meas = [items[n] for n in self.names]
            err = items[ERROR]
            assert isinstance(err, FieldData)
            positions = np.array([[m.x, m.y] for m in meas if isinstance(m, Measurement)])
            values = np.array([m.value for m in meas if isinstance(m, Measurement)])
            try:
                out = self.core.update(k, positions, values, err.values)
            except ValueError as exc:
                self._bad("measurements", exc)
                continue
            for i, pub in enumerate(self.pub_cmd):  # inoperative sensors get zero: hold still
                vx, vy = out.commands[i]
                pub.publish(codecs.encode_cmd_vel(float(vx), float(vy), stamp))
            events: dict[str, list[tuple[float, str, float]]] = {n: [] for n in self.names}
            for name, ev in out.events:
                events[name].append((ev.t, ev.mode.value, ev.m))
            healths = [SensorHealth(h.name, h.mode.value, h.mass, h.m_thresh, h.m_max,
                                    tuple(events[h.name])) for h in out.health]
            self.pub_diag.publish(codecs.encode_diagnostics(healths, stamp))
            for name, ev in out.events:
                log = self.get_logger().warn if ev.mode is not Mode.SENSITIVE else \
                    self.get_logger().info
                log(f"{name}: {ev.mode.value} at t = {ev.t:.4f} s (m = {ev.m:.4g})")


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run(GuidanceNode, "guidance", args))


if __name__ == "__main__":
    main()
