"""Readings at any stamp, from any source: the ``stamped`` intake of the observer and guidance.

The ``grid`` intake (:class:`hazard_msgs_py.validate.SyncIntake` and
:class:`hazard_msgs_py.sync.StampSync`) pairs the plant's readings stamped exactly k dt. A real
sensor (a gas-sensor driver, a vehicle stack, :mod:`hazard_observer.reading_adapter`) stamps
its readings whenever it takes them. :class:`StampedReadings` turns such a stream into the
readings of each estimator step, by these rules:

* **Steps.** The estimator steps at t_k = origin + k dt on the node's clock: origin 0 on sim
  time (the scenario's time origin, as the plant's), the node's start floored to dt on wall
  time. Step k is closed once the clock passes t_k + ``latency``: the estimate trails the
  clock by that bound, so a reading delayed up to ``latency`` still counts.
* **Injection at the stamp.** A reading stamped s belongs to the step k with t_(k-1) < s <= t_k
  and is injected there at its own pose (the pose at its stamp: the measurement message
  carries it). The newest reading of a sensor in a step is used (a sensor faster than 1/dt is
  decimated).
* **Hold.** The Luenberger observer injects continuously: a sensor's newest reading is held
  (zero-order) for at most ``hold`` s, then the sensor drops out of the injection until it
  reads again. A Kalman filter takes each reading once (``once``): a held reading is not new
  information.
* **Rejected** (counted per reason, never moving the estimate): a stamp at or before a closed
  step (``stale``: later than ``latency``), more than ``future`` s after the clock
  (``future``), a non-finite value or pose (``non_finite``: a stamped source that has no
  reading sends nothing), another frame than ``map``, a pose outside the domain.
* **Gaps.** A sensor without an accepted reading for more than ``gap`` s is in a gap
  (:meth:`gaps`): the node reports it on /diagnostics and in its log, once per episode.

Pure Python: no rclpy; the node passes its clock's time in.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from sensor_msgs.msg import PointCloud2

from hazard_msgs_py.codecs import Measurement
from hazard_msgs_py.validate import (
    Expected,
    Reasons,
    Rejection,
    check_measurement,
    check_reading,
    decode_one_point,
    decode_readings,
    frame_problem,
    position_problem,
)

__all__ = ["GapWatch", "LatestReadings", "SensorReadings", "StampedReading", "StampedReadings",
           "StepReadings", "check_stamped_measurement"]

MAX_PER_SENSOR = 1000
"""Readings kept per sensor while their step is open (a flood beyond it drops the oldest)."""


@dataclass(frozen=True, slots=True)
class StampedReading:
    """One accepted reading: sensor index, stamp (int ns, the node's clock), pose (m, map),
    value."""

    index: int
    stamp_ns: int
    x: float
    y: float
    value: float


@dataclass(frozen=True, slots=True)
class StepReadings:
    """The readings of one closed step: t_k (int ns), the step index k (from the origin),
    poses (N, 2) m and values (N,), NaN for a sensor without a reading in this step (held
    readings included). ``fresh[i]``: sensor i read within this step."""

    stamp_ns: int
    k: int
    positions: np.ndarray
    values: np.ndarray
    fresh: tuple[bool, ...]


def check_stamped_measurement(msg: PointCloud2, expected: Expected, sensor: str
                              ) -> Measurement | Rejection:
    """A measurement message (the contract's one-point PointCloud2) from any source: one
    point in ``map`` inside the domain, a finite reading, any stamp (the window is the
    intake's). NaN is refused here: a stamped source without a reading sends nothing."""
    m = decode_one_point(msg)
    if isinstance(m, Rejection):
        return m
    if not math.isfinite(m.value):
        return Rejection(Reasons.NON_FINITE, f"reading {m.value!r} is not finite")
    return (frame_problem(m.frame_id, "measurement", sensor)
            or position_problem(m.x, m.y, expected, expected.edges.get(sensor, "interior"))
            or m)


class GapWatch:
    """Which sensors are in a gap: no accepted reading for more than ``gap_ns``. A sensor that
    never read counts from ``since_ns`` (the intake's start; no gap before it)."""

    def __init__(self, names: Sequence[str], gap_ns: int) -> None:
        self.names, self.gap_ns = list(names), gap_ns
        self.in_gap: set[str] = set()

    def update(self, now_ns: int, last_seen: Sequence[int | None],
               since_ns: int | None) -> tuple[list[str], list[str]]:
        """(entered, left) since the last call, from each sensor's newest reading stamp."""
        entered, left = [], []
        for name, seen in zip(self.names, last_seen, strict=True):
            ref = seen if seen is not None else since_ns
            gap = ref is not None and now_ns - ref > self.gap_ns
            if gap and name not in self.in_gap:
                self.in_gap.add(name)
                entered.append(name)
            elif not gap and name in self.in_gap:
                self.in_gap.discard(name)
                left.append(name)
        return entered, left


class StampedReadings:
    """The stamped intake of N sensors (rules in the module docstring).

    Args:
        names: the sensors, in scenario order.
        dt_ns: the estimator step (int ns).
        latency_ns: how long a step stays open after its time (>= 0).
        hold_ns: how long a reading is held (ignored with ``once``).
        future_ns: how far after the clock a stamp may be.
        gap_ns: no accepted reading for longer than this is a gap.
        once: each reading is used in its own step only (Kalman).
    """

    def __init__(self, names: Sequence[str], dt_ns: int, latency_ns: int, hold_ns: int,
                 future_ns: int, gap_ns: int, once: bool = False) -> None:
        if dt_ns <= 0 or min(latency_ns, hold_ns, future_ns, gap_ns) < 0:
            raise ValueError("dt must be > 0 and the latency, hold, future and gap >= 0")
        self.names = list(names)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.dt_ns, self.latency_ns, self.hold_ns = dt_ns, latency_ns, hold_ns
        self.future_ns, self.gap_ns, self.once = future_ns, gap_ns, once
        self.origin_ns: int | None = None
        self.closed_ns: int | None = None
        """t of the last closed step (None before :meth:`start`)."""
        self._open: list[deque[StampedReading]] = [deque() for _ in self.names]
        self._held: list[StampedReading | None] = [None] * len(self.names)
        self._last_seen: list[int | None] = [None] * len(self.names)
        self._gaps = GapWatch(self.names, gap_ns)

    def start(self, now_ns: int, sim_time: bool) -> None:
        """Fix the origin (0 on sim time, ``now_ns`` floored to dt on wall time); the first
        step is the one at ``now_ns`` floored to dt, and what came before it is stale."""
        if self.origin_ns is None:
            floor = max(now_ns, 0) - max(now_ns, 0) % self.dt_ns
            self.origin_ns = 0 if sim_time else floor
            self.closed_ns = floor - self.dt_ns
            for i, box in enumerate(self._open):  # filed before the start, now stale
                self._open[i] = deque(r for r in box if r.stamp_ns > self.closed_ns)

    def offer(self, sensor: str, m: Measurement, now_ns: int) -> Rejection | None:
        """File a checked measurement of ``sensor``; a Rejection for a stale or future one."""
        i = self.index[sensor]
        if self.closed_ns is not None and m.stamp_ns <= self.closed_ns:
            return Rejection(Reasons.STALE, f"stamp {m.stamp_ns / 1e9:.9g} s is at or before "
                                            f"the last closed step t = {self.closed_ns / 1e9:.9g}"
                                            f" s (more than the latency "
                                            f"{self.latency_ns / 1e9:g} s late)")
        if m.stamp_ns > now_ns + self.future_ns:
            return _future(m.stamp_ns, now_ns, self.future_ns)
        box = self._open[i]
        if len(box) >= MAX_PER_SENSOR:
            box.popleft()
        box.append(StampedReading(i, m.stamp_ns, m.x, m.y, m.value))
        seen = self._last_seen[i]
        self._last_seen[i] = m.stamp_ns if seen is None else max(seen, m.stamp_ns)
        return None

    def due(self, now_ns: int) -> list[StepReadings]:
        """Close every step whose time plus the latency has passed, in order."""
        if self.origin_ns is None:
            return []
        out: list[StepReadings] = []
        horizon = now_ns - self.latency_ns
        while True:
            assert self.closed_ns is not None
            t = self.closed_ns + self.dt_ns
            if t > horizon:
                return out
            out.append(self._close(t))

    def _close(self, t: int) -> StepReadings:
        n = len(self.names)
        positions = np.zeros((n, 2))
        values = np.full(n, np.nan)
        fresh: list[bool] = []
        for i, box in enumerate(self._open):
            newest: StampedReading | None = None
            while box and box[0].stamp_ns <= t:
                r = box.popleft()
                if newest is None or r.stamp_ns >= newest.stamp_ns:
                    newest = r
            fresh.append(newest is not None)
            if newest is not None:
                self._held[i] = newest
            held = self._held[i]
            use = newest if self.once else (
                held if held is not None and t - held.stamp_ns <= self.hold_ns else None)
            if use is not None:
                positions[i] = (use.x, use.y)
                values[i] = use.value
            elif held is not None:
                positions[i] = (held.x, held.y)  # where it was last: NaN value, no injection
        self.closed_ns = t
        assert self.origin_ns is not None
        return StepReadings(t, (t - self.origin_ns) // self.dt_ns, positions, values,
                            tuple(fresh))

    def gaps(self, now_ns: int) -> tuple[list[str], list[str]]:
        """(sensors that entered a gap, sensors that left one) since the last call; the
        current gaps are :attr:`in_gap`. A sensor that never read is in a gap once the intake
        has run for ``gap`` s."""
        return self._gaps.update(now_ns, self._last_seen, self.origin_ns)

    @property
    def in_gap(self) -> set[str]:
        return self._gaps.in_gap

    def last_reading(self, sensor: str) -> StampedReading | None:
        """The newest reading of ``sensor`` used in a closed step (held or not)."""
        return self._held[self.index[sensor]]


class LatestReadings:
    """The guidance's side of the stamped intake: each sensor's readings (pose and value at
    their stamps) kept until a step of the estimator asks for them.

    The guidance steps on the observer's outputs, stamped t_k. For each sensor it takes the
    newest reading stamped at or before t_k: the pose there (for the gradient) and the value
    (the dose rate, integrated on the steps' grid, eq. (8)). A sensor that has not read since
    is held at its newest reading, so its dose keeps accumulating at the last known rate, and
    the gap is reported (:meth:`StampedReadings.gaps` rules); one that has never read
    holds the step back (:meth:`at` returns None). Readings stamped at or before the last
    step used are stale; ``future`` as in :class:`StampedReadings`.
    """

    def __init__(self, names: Sequence[str], future_ns: int, gap_ns: int) -> None:
        self.names = list(names)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.future_ns, self.gap_ns = future_ns, gap_ns
        self._box: list[deque[StampedReading]] = [deque(maxlen=MAX_PER_SENSOR)
                                                  for _ in self.names]
        self._newest: list[StampedReading | None] = [None] * len(self.names)
        self.used_ns: int | None = None
        self._started_ns: int | None = None
        self._gaps = GapWatch(self.names, gap_ns)

    def offer(self, sensor: str, m: Measurement, now_ns: int) -> Rejection | None:
        i = self.index[sensor]
        if self._started_ns is None:
            self._started_ns = now_ns
        if self.used_ns is not None and m.stamp_ns <= self.used_ns:
            return Rejection(Reasons.STALE, f"stamp {m.stamp_ns / 1e9:.9g} s is at or before "
                                            f"the last guidance step t = "
                                            f"{self.used_ns / 1e9:.9g} s")
        if m.stamp_ns > now_ns + self.future_ns:
            return _future(m.stamp_ns, now_ns, self.future_ns)
        box = self._box[i]
        if box and m.stamp_ns < box[-1].stamp_ns:  # out of order: keep the box sorted
            items = sorted([*box, StampedReading(i, m.stamp_ns, m.x, m.y, m.value)],
                           key=lambda r: r.stamp_ns)
            box.clear()
            box.extend(items)
        else:
            box.append(StampedReading(i, m.stamp_ns, m.x, m.y, m.value))
        return None

    def at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Poses (N, 2) and values (N,) for the step at ``t_ns``; None while a sensor has no
        reading at or before it."""
        for i, box in enumerate(self._box):
            while box and box[0].stamp_ns <= t_ns:
                self._newest[i] = box.popleft()
        if any(r is None for r in self._newest):
            return None
        self.used_ns = t_ns
        positions = np.array([[r.x, r.y] for r in self._newest if r is not None])
        values = np.array([r.value for r in self._newest if r is not None])
        return positions, values

    def waiting_for(self) -> list[str]:
        """The sensors that have not read yet."""
        return [n for n, r, box in zip(self.names, self._newest, self._box, strict=True)
                if r is None and not box]

    def gaps(self, now_ns: int) -> tuple[list[str], list[str]]:
        """(entered, left) gaps since the last call, as :meth:`StampedReadings.gaps`."""
        seen = [box[-1].stamp_ns if box else (newest.stamp_ns if newest else None)
                for newest, box in zip(self._newest, self._box, strict=True)]
        return self._gaps.update(now_ns, seen, self._started_ns)

    @property
    def in_gap(self) -> set[str]:
        return self._gaps.in_gap


def _future(stamp_ns: int, now_ns: int, future_ns: int) -> Rejection:
    """A stamped reading more than ``future_ns`` after the node clock (both intakes' sinks)."""
    return Rejection(Reasons.FUTURE, f"stamp {stamp_ns / 1e9:.9g} s is more than "
                                     f"{future_ns / 1e9:g} s after the clock "
                                     f"({now_ns / 1e9:.9g} s)")


class SensorReadings:
    """The one input path of the observer and the guidance for the sensors' readings, on either
    intake: it subscribes every ``<sensor>/measurement`` (relative), checks each message and
    hands it on.

    * ``grid`` (``sink`` None): the plant's readings, on :data:`qos.LOCKSTEP`, through the
      node's :class:`~hazard_msgs_py.validate.SyncIntake` (flood gate, stamp window, duplicate)
      and :func:`~hazard_msgs_py.validate.check_measurement`; an accepted one goes to
      ``on_grid(sensor, measurement)`` (the node files it in its StampSync).
    * ``batch`` (``on_grid`` and ``batch``): as grid, but every sensor's reading of a step
      comes in one ``/plant/readings`` message (:func:`~hazard_msgs_py.validate.
      decode_readings`: one wake and one decode per step instead of one per sensor, issue 12);
      each point then passes the SyncIntake as its sensor's reading
      (:func:`~hazard_msgs_py.validate.check_reading`), named ``/plant/readings (<sensor>)``.
    * ``stamped`` (``sink`` a :class:`StampedReadings` or :class:`LatestReadings`): readings
      from any source, on :data:`qos.READINGS`, through the flood gate and
      :func:`check_stamped_measurement`, then filed in ``sink`` at the node clock's time.

    A rejected message goes to the node's reporter, counted per reason.
    """

    def __init__(self, node: Any, names: Sequence[str], expected: Expected, intake: Any,
                 reporter: Any, *, sink: StampedReadings | LatestReadings | None = None,
                 on_grid: Callable[[str, Measurement], None] | None = None,
                 operative: Callable[[str], bool] = lambda _name: True,
                 batch: bool = False) -> None:
        from hazard_msgs_py import qos
        from hazard_msgs_py.names import Topics
        from hazard_msgs_py.runtime import quiet_sub

        if (sink is None) == (on_grid is None):
            raise ValueError("SensorReadings needs a sink (stamped) or on_grid (grid)")
        if batch and sink is not None:
            raise ValueError("SensorReadings: batch readings are a grid intake (on_grid)")
        self._node, self._expected, self._intake = node, expected, intake
        self._reporter, self._sink, self._on_grid, self._operative = (reporter, sink, on_grid,
                                                                      operative)
        self.topics = {n: node.resolve_topic_name(Topics.relative(Topics.measurement(n)))
                       for n in names}
        """Each sensor's measurement topic as the node resolved it (for logs)."""
        self._contract = {n: Topics.measurement(n) for n in names}
        if batch:
            resolved = node.resolve_topic_name(Topics.relative(Topics.PLANT_READINGS))
            self.topics = {n: f"{resolved} ({n})" for n in names}
            self._contract = {n: f"{Topics.PLANT_READINGS} ({n})" for n in names}
            self._names = list(names)
            self._batch_topic = Topics.PLANT_READINGS
            node.create_subscription(PointCloud2, Topics.relative(Topics.PLANT_READINGS),
                                     self._on_batch_msg, qos.LOCKSTEP,
                                     event_callbacks=quiet_sub())
            return
        handler = self._on_grid_msg if sink is None else self._on_stamped_msg
        profile = qos.LOCKSTEP if sink is None else qos.READINGS
        for n in names:
            node.create_subscription(PointCloud2, Topics.relative(Topics.measurement(n)),
                                     partial(handler, n), profile, event_callbacks=quiet_sub())

    def check_gaps(self, who: str, meaning: str) -> None:
        """Stamped intake: log a sensor entering or leaving a gap (``meaning``: what the gap
        does to the node) and put the current gaps in the node's status on /diagnostics."""
        assert self._sink is not None
        now: int = self._node.get_clock().now().nanoseconds
        entered, left = self._sink.gaps(now)
        gap_s = self._sink.gap_ns / 1e9
        for name in entered:
            self._node.get_logger().warning(f"{who}: no reading on {self.topics[name]} for more "
                                            f"than {gap_s:g} s: {meaning}")
        for name in left:
            self._node.get_logger().info(f"{who}: readings on {self.topics[name]} again")
        if entered or left:
            self._reporter.report_gaps([f"{self.topics[n]}: no reading for > {gap_s:g} s"
                                        for n in sorted(self._sink.in_gap)])

    def _on_grid_msg(self, name: str, msg: PointCloud2) -> None:
        operative = self._operative(name)
        got = self._intake.offer(self._contract[name], name, lambda w: check_measurement(
            msg, self._expected, name, w, operative))
        if got is not None and self._on_grid is not None:
            self._on_grid(name, got)

    def _on_batch_msg(self, msg: PointCloud2) -> None:
        topic = self._batch_topic
        got = self._intake.flood.admit(topic) or decode_readings(msg, len(self._names))
        if isinstance(got, Rejection):
            self._reporter.reject(topic, got)
            return
        for name, m in zip(self._names, got, strict=True):
            operative = self._operative(name)
            accepted = self._intake.offer(self._contract[name], name, partial(
                check_reading, m, self._expected, name, operative=operative))
            if accepted is not None and self._on_grid is not None:
                self._on_grid(name, accepted)

    def _on_stamped_msg(self, name: str, msg: PointCloud2) -> None:
        topic = self.topics[name]
        got = (self._intake.flood.admit(topic)
               or check_stamped_measurement(msg, self._expected, name))
        now: int = self._node.get_clock().now().nanoseconds
        assert self._sink is not None
        problem = self._sink.offer(name, got, now) if isinstance(got, Measurement) else got
        if problem is not None:
            self._reporter.reject(topic, problem)
