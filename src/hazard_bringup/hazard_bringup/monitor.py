"""The run monitor: a small node inside ``hazard run`` that records what the study reports.

It listens to ``/diagnostics`` (mass, mode and located events of every sensor, each step),
``/observer/l2_error`` and ``/clock``, and assembles the same run record as
``hazard_core.study`` (events, mass and L2 error sampled every 0.1 s). A run is complete when
the diagnostics of the last step (t_end) have arrived.
"""

from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from hazard_core.scenario import Scenario
from hazard_core.simulation import sample_every
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.codecs import CodecError
from hazard_msgs_py.names import Topics
from hazard_msgs_py.runtime import quiet_sub


class RunMonitor(Node):
    def __init__(self, scenario: Scenario, sample_period: float = 0.1) -> None:
        # An internal listener: no parameter services, no QoS-event handlers (less work per
        # executor wake, which competes with the three nodes for the cores).
        super().__init__("hazard_run_monitor", start_parameter_services=False)
        self.scenario = scenario
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        self.end_ns = scenario.time.steps * self.dt_ns
        self.every = sample_every(scenario.time.dt, sample_period)
        self.events: dict[str, list[dict[str, Any]]] = {n: [] for n in self.names}
        self.mass: dict[int, list[float]] = {}
        self.l2: dict[int, float] = {}
        self.clock_ns = -1
        self.first_clock_wall: float | None = None
        self._first_clock = self._last_clock = (0.0, 0)
        self.clock_wall: list[float] = []  # wall time of each new /clock tick (one per step)
        self.done_wall: float | None = None
        self.bad = 0
        ev = {"event_callbacks": quiet_sub()}
        self.create_subscription(DiagnosticArray, Topics.DIAGNOSTICS, self._on_diag,
                                 qos.DIAGNOSTICS, **ev)
        self.create_subscription(Vector3Stamped, Topics.OBSERVER_L2_ERROR, self._on_l2,
                                 qos.STREAM, **ev)
        self.create_subscription(Clock, Topics.CLOCK, self._on_clock, qos.CLOCK, **ev)

    @property
    def done(self) -> bool:
        return self.done_wall is not None and self.scenario.time.steps in self.l2

    def _on_clock(self, msg: Clock) -> None:
        ns = codecs.decode_clock(msg)
        now = time.monotonic()
        if self.first_clock_wall is None:
            self.first_clock_wall = now
            self._first_clock = (now, ns)
        if ns > self.clock_ns:
            self.clock_ns = ns
            self._last_clock = (now, ns)
            self.clock_wall.append(now)

    @property
    def rate(self) -> float:
        """Measured sim seconds per wall second between the first and the latest /clock."""
        if self.first_clock_wall is None:
            return math.nan
        (w0, c0), (w1, c1) = self._first_clock, self._last_clock
        return (c1 - c0) / 1e9 / (w1 - w0) if w1 > w0 else math.nan

    def _on_l2(self, msg: Vector3Stamped) -> None:
        try:
            l2 = codecs.decode_l2(msg)
        except CodecError:
            self.bad += 1
            return
        k = round(l2.stamp_ns / self.dt_ns)
        if k % self.every == 0 or l2.stamp_ns == self.end_ns:
            self.l2[k] = l2.error

    def _on_diag(self, msg: DiagnosticArray) -> None:
        try:
            healths = codecs.decode_diagnostics(msg)
            stamp = codecs.ns_from_stamp(msg.header.stamp)
        except CodecError:
            self.bad += 1
            return
        by_name = {h.sensor: h for h in healths}
        if set(by_name) != set(self.names):
            return
        k = round(stamp / self.dt_ns)
        if k in self.mass:
            return  # replayed
        for n in self.names:
            for t, mode, m in by_name[n].events:
                self.events[n].append({"t": t, "mode": mode, "m": m})
        self.mass[k] = [by_name[n].mass for n in self.names]
        if stamp >= self.end_ns:
            self.done_wall = time.monotonic()

    def missing(self) -> list[int]:
        """Steps whose health (or sampled L2 error) never arrived; a complete record has none."""
        n = self.scenario.time.steps
        return [k for k in range(n + 1)
                if k not in self.mass or ((k % self.every == 0 or k == n) and k not in self.l2)]

    def record(self) -> dict[str, Any]:
        """The run record in hazard_core.study's schema."""
        ks = sorted(k for k in self.mass if k % self.every == 0)
        dt = self.scenario.time.dt
        ts = [k * dt for k in ks]
        first = self.names[0]
        run: dict[str, Any] = {
            "events": self.events[first],
            "mass": {"t": ts, "m": [self.mass[k][0] for k in ks]},
            "l2_error": {"t": [k * dt for k in ks if k in self.l2],
                         "e": [self.l2[k] for k in ks if k in self.l2]},
        }
        if len(self.names) > 1:
            run["sensors"] = {n: {"events": self.events[n],
                                  "mass": {"t": ts, "m": [self.mass[k][i] for k in ks]}}
                              for i, n in enumerate(self.names)}
        return run
