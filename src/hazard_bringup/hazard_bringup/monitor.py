"""The run monitor: a small node inside ``hazard run`` that records what the study reports.

It listens to ``/diagnostics`` (mass, mode and located events of every sensor, each step),
every sensor's reading (``<sensor>/measurement``, or the one ``/plant/readings`` a step when
the graph batches them),
``/observer/l2_error`` and ``/clock``, and assembles the same run record as
``hazard_core.study`` (events, mass and L2 error sampled every 0.1 s). A run is complete when
the diagnostics of the last step (t_end) have arrived.

It does not take what it is told on trust (issue 11); the run fails (:class:`RunRejectedError`,
which ``hazard run`` reports with exit 1 and no result) when

* a topic of the graph has a publisher other than the graph's own node
  (:mod:`hazard_msgs_py.peers`: checked when the monitor starts, every 0.5 s and once more
  when the record is complete), e.g. a leftover graph or a forger on the same domain;
* two different records arrive for one step (``/diagnostics`` or ``l2_error``);
* the mass it is told contradicts the readings it is given: it integrates every sensor's
  ``measurement`` itself (the trapezoid of hazard_core.mass, with the scenario's dose rule)
  and compares at each step, to 1e-9 of m_max.
"""

from __future__ import annotations

import math
import time
from collections import deque
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock as WallClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from hazard_bringup.graph import GraphError
from hazard_core.mass import ExposureMeter
from hazard_core.scenario import Scenario
from hazard_core.simulation import sample_every
from hazard_msgs_py import codecs, peers, qos
from hazard_msgs_py.codecs import CodecError, SensorHealth
from hazard_msgs_py.names import Topics, status_prefix
from hazard_msgs_py.runtime import quiet_sub

MASS_RTOL = 1e-9
"""The monitor's mass and the guidance's may differ by this fraction of m_max (they run the
same code on the same readings, so they agree to rounding)."""


class RunRejectedError(GraphError):
    """The run's data cannot be trusted (a foreign publisher, a contradiction): no result."""


class MassAudit:
    """Each sensor's mass integrated from the readings the monitor hears, compared with the
    mass the guidance reports for the same step (pure: no rclpy).

    The guidance's reports come in step order (one writer, reliable); a step it never reports
    (realtime may skip one) is skipped here too, as the guidance's own trapezoid bridges it.
    Readings may come before or after their report: a report is checked once every sensor's
    reading of its step is in. Readings are kept for the last :data:`KEEP_STEPS` steps, so a
    second, different reading of a step is found.
    """

    KEEP_STEPS = 1000

    def __init__(self, scenario: Scenario) -> None:
        self.names = [s.name for s in scenario.sensors]
        self.dt = scenario.time.dt
        self.meters = [ExposureMeter(s.guidance.m_max, positive=s.guidance.dose == "positive")
                       for s in scenario.sensors]
        self.readings: dict[int, dict[str, float]] = {}
        self.pending: deque[tuple[int, list[float]]] = deque()
        self.last_report = -1
        self.checked = 0
        """Steps checked so far."""

    def reading(self, sensor: str, k: int, value: float) -> str | None:
        """Add a reading of step k; the contradiction found, or None."""
        got = self.readings.setdefault(k, {})
        if sensor in got:
            if not _same(got[sensor], value):
                return (f"two different readings of {sensor} for step {k} "
                        f"({got[sensor]!r} and {value!r})")
            return None
        got[sensor] = value
        return self._advance()

    def report(self, k: int, masses: list[float]) -> str | None:
        """Add the reported masses of step k (a step already reported is ignored: the
        monitor compares repeats itself); the contradiction found, or None."""
        if k > self.last_report:
            self.last_report = k
            self.pending.append((k, masses))
        return self._advance()

    def _advance(self) -> str | None:
        while self.pending and len(self.readings.get(self.pending[0][0], ())) == len(self.names):
            k, told = self.pending.popleft()
            values = self.readings[k]
            t = k * self.dt
            for name, meter, m in zip(self.names, self.meters, told, strict=True):
                z = values[name]
                if meter.alive and not math.isfinite(z):
                    meter.kill(t)
                elif meter.alive:
                    meter.update(t, z)
                if not abs(m - meter.m) <= MASS_RTOL * meter.m_max:
                    return (f"the guidance reports mass {m!r} for {name} at t = {t:g} s, but "
                            f"its readings integrate to {meter.m!r}")
            self.checked += 1
            if k % 100 == 0:  # prune now and then: each pass reads every kept step
                for old in [j for j in self.readings if j < k - self.KEEP_STEPS]:
                    del self.readings[old]
        return None


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


class RunMonitor(Node):
    def __init__(self, scenario: Scenario, sample_period: float = 0.1,
                 namespace: str = "/", clock_topic: str = Topics.CLOCK,
                 external: bool = False, batch: bool = False) -> None:
        # An internal listener: no parameter services, no QoS-event handlers (less work per
        # executor wake, which competes with the three nodes for the cores). It lives in the
        # run's namespace and follows the run's clock (``clock_topic``: /clock remapped).
        super().__init__("hazard_run_monitor", namespace=namespace,
                         start_parameter_services=False)
        self.status_prefix = status_prefix(self.get_namespace())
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
        self._final_checked = False
        self.bad = 0
        self.audit = MassAudit(scenario)
        self._diag_seen: dict[int, tuple[Any, ...]] = {}
        self._l2_seen: dict[int, tuple[float, float, float]] = {}
        rules = peers.resolved(peers.inputs(peers.MONITOR, self.names, external=external,
                                            batch=batch),
                               lambda t: clock_topic if t == Topics.CLOCK
                               else self.resolve_topic_name(t))
        self.peers = peers.PeerCheck(rules, self.get_namespace())
        self.create_subscription(DiagnosticArray, Topics.DIAGNOSTICS, self._on_diag,
                                 qos.DIAGNOSTICS, event_callbacks=quiet_sub())
        self.create_subscription(Vector3Stamped, Topics.relative(Topics.OBSERVER_L2_ERROR),
                                 self._on_l2, qos.STREAM, event_callbacks=quiet_sub())
        self.create_subscription(Clock, clock_topic, self._on_clock, qos.CLOCK,
                                 event_callbacks=quiet_sub())
        # the readings the observer and the guidance take: plant/readings with batch
        for n in self.names if not batch else ():
            self.create_subscription(PointCloud2, Topics.relative(Topics.measurement(n)),
                                     partial(self._on_measurement, n), qos.LOCKSTEP,
                                     event_callbacks=quiet_sub())
        if batch:
            self.create_subscription(PointCloud2, Topics.relative(Topics.PLANT_READINGS),
                                     self._on_readings, qos.LOCKSTEP,
                                     event_callbacks=quiet_sub())
        self.check_peers()
        self.create_timer(peers.POLL_S, self.check_peers,
                          clock=WallClock(clock_type=ClockType.STEADY_TIME))

    def check_peers(self) -> None:
        """Raise RunRejectedError if a topic of the graph has an unexpected publisher."""
        self.peers.poll(lambda t: [peers.Endpoint.from_info(i)
                                   for i in self.get_publishers_info_by_topic(t)])
        if self.peers.current:
            raise RunRejectedError(f"unexpected publisher: {self.peers.current[0]}; the run's "
                                   "data cannot be trusted, so no result")

    @property
    def done(self) -> bool:
        """The record is complete (the graph is checked once more when it first is)."""
        complete = self.done_wall is not None and self.scenario.time.steps in self.l2
        if complete and not self._final_checked:
            self._final_checked = True
            self.check_peers()
        return complete

    def _contradiction(self, what: str | None) -> None:
        if what is not None:
            self.check_peers()  # a forger already visible is the better explanation: name it
            raise RunRejectedError(f"the run contradicts itself: {what}; no result")

    def _on_measurement(self, sensor: str, msg: PointCloud2) -> None:
        try:
            m = codecs.decode_measurement(msg)
        except CodecError:
            self.bad += 1
            return
        self._audit(sensor, m)

    def _on_readings(self, msg: PointCloud2) -> None:
        try:
            got = codecs.decode_readings(msg)
        except CodecError:
            got = []
        if len(got) != len(self.names):
            self.bad += 1
            return
        for sensor, m in zip(self.names, got, strict=True):
            self._audit(sensor, m)

    def _audit(self, sensor: str, m: codecs.Measurement) -> None:
        if m.stamp_ns % self.dt_ns or not 0 <= m.stamp_ns <= self.end_ns:
            self.bad += 1
            return
        self._contradiction(self.audit.reading(sensor, m.stamp_ns // self.dt_ns, m.value))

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
        values = (l2.error, l2.estimate_norm, l2.truth_norm)
        seen = self._l2_seen.setdefault(k, values)
        if not all(_same(a, b) for a, b in zip(seen, values, strict=True)):
            self._contradiction(f"two different l2_error records for step {k} ({seen[0]!r} "
                                f"and {values[0]!r})")
        if k % self.every == 0 or l2.stamp_ns == self.end_ns:
            self.l2[k] = l2.error

    def _on_diag(self, msg: DiagnosticArray) -> None:
        try:
            healths = codecs.decode_diagnostics(msg, self.status_prefix)
            stamp = codecs.ns_from_stamp(msg.header.stamp)
        except CodecError:
            self.bad += 1
            return
        by_name = {h.sensor: h for h in healths}
        if set(by_name) != set(self.names):
            return
        k = round(stamp / self.dt_ns)
        content = _health_key([by_name[n] for n in self.names])
        seen = self._diag_seen.setdefault(k, content)
        if seen != content:
            self._contradiction(f"two different /diagnostics records for step {k}")
        if k in self.mass:
            return  # the same record again (a writer's history)
        self._contradiction(self.audit.report(k, [by_name[n].mass for n in self.names]))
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


def _health_key(healths: list[SensorHealth]) -> tuple[Any, ...]:
    """What makes two sensor-health records the same (NaN-safe: masses are finite)."""
    return tuple((h.sensor, h.mode, h.mass, h.events) for h in healths)
