"""A recorded run as numeric series: what export writes and the report draws.

:func:`load_run` decodes a bag of the hazard graph (checked with
:meth:`~hazard_bag.reader.Bag.require_ours`) through the contract's codecs into numpy arrays,
one entry per stamp (sim time t_k, s): each sensor's mass, mode and located events (from
``/diagnostics``), pose (``/<s>/odom``), commands (``/<s>/cmd_vel``), readings
(``/<s>/measurement``), the L2 norms (``/observer/l2_error``) and, on request, the fields
(``/plant/field``, ``/observer/estimate``, ``/observer/error``) as (T, nx, ny) arrays. A stamp
recorded twice (history replayed by a restarted publisher) counts once, first copy kept.
Messages that do not deserialize or decode (and field messages on another grid than the
topic's first) are counted per topic in :attr:`RunSeries.bad` and left out, not fatal.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hazard_bag.errors import BagCorruptError
from hazard_bag.reader import Bag, load_yaml_bounded
from hazard_bag.writer import PROJECT_KEY
from hazard_core.arraytypes import FloatArray
from hazard_core.errors import HazardCoreError
from hazard_core.scenario import Scenario, scenario_from_dict
from hazard_core.study import SAMPLE_PERIOD
from hazard_msgs_py import codecs
from hazard_msgs_py.codecs import CodecError
from hazard_msgs_py.names import Topics

__all__ = ["FIELD_TOPICS", "FieldSeries", "RunSeries", "SensorSeries", "bag_scenario",
           "load_run"]

FIELD_TOPICS = (Topics.PLANT_FIELD, Topics.OBSERVER_ESTIMATE, Topics.OBSERVER_ERROR)


def _arr(values: Iterable[float]) -> FloatArray:
    return np.asarray(list(values), dtype=float)


@dataclass
class SensorSeries:
    """One sensor's series; times in s (sim), positions in m (map frame)."""

    name: str
    t: FloatArray = field(default_factory=lambda: _arr([]))
    mass: FloatArray = field(default_factory=lambda: _arr([]))
    mode: list[str] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    m_thresh: float = float("nan")
    m_max: float = float("nan")
    pose_t: FloatArray = field(default_factory=lambda: _arr([]))
    x: FloatArray = field(default_factory=lambda: _arr([]))
    y: FloatArray = field(default_factory=lambda: _arr([]))
    vx: FloatArray = field(default_factory=lambda: _arr([]))
    vy: FloatArray = field(default_factory=lambda: _arr([]))
    cmd_t: FloatArray = field(default_factory=lambda: _arr([]))
    cmd_vx: FloatArray = field(default_factory=lambda: _arr([]))
    cmd_vy: FloatArray = field(default_factory=lambda: _arr([]))
    reading_t: FloatArray = field(default_factory=lambda: _arr([]))
    reading: FloatArray = field(default_factory=lambda: _arr([]))

    def mode_at(self, t: FloatArray) -> list[str]:
        """The recorded mode at each time of ``t`` (the latest health at or before it)."""
        if not self.mode:
            return ["sensitive"] * len(t)
        idx = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.mode) - 1)
        return [self.mode[i] for i in idx]


@dataclass
class FieldSeries:
    """A field topic: stamps t (T,) s, grid nodes x (nx,), y (ny,) m, and values (T, nx, ny):
    ``values[k, i, j]`` is the field at (x_nodes[i], y_nodes[j]) at t[k], the layout of
    :func:`hazard_msgs_py.codecs.decode_field` and hazard_core (first index along x)."""

    topic: str
    t: FloatArray
    x_nodes: FloatArray
    y_nodes: FloatArray
    values: FloatArray


@dataclass
class RunSeries:
    bag: Bag
    scenario: Scenario | None
    policy: str
    sensors: dict[str, SensorSeries]
    l2_t: FloatArray
    l2_error: FloatArray
    l2_estimate: FloatArray
    l2_truth: FloatArray
    fields: dict[str, FieldSeries]
    bad: dict[str, int]

    def record(self, sample_period: float = SAMPLE_PERIOD) -> dict[str, Any]:
        """The run in hazard_core.study's JSON schema (events, mass and L2 error sampled every
        ``sample_period`` s), so the event table of the study can be drawn from a bag."""
        dt = self.scenario.time.dt if self.scenario else sample_period
        every = max(1, round(sample_period / dt))

        def sampled(t: FloatArray) -> np.ndarray:
            k = np.rint(t / dt).astype(int)
            last = k.max() if len(k) else 0
            return np.flatnonzero((k % every == 0) | (k == last))

        names = list(self.sensors)
        first = self.sensors[names[0]]
        i = sampled(first.t)
        j = sampled(self.l2_t)
        run: dict[str, Any] = {
            "events": first.events,
            "mass": {"t": first.t[i].tolist(), "m": first.mass[i].tolist()},
            "l2_error": {"t": self.l2_t[j].tolist(), "e": self.l2_error[j].tolist()},
        }
        if len(names) > 1:
            run["sensors"] = {}
            for n in names:
                s = self.sensors[n]
                ii = sampled(s.t)
                run["sensors"][n] = {"events": s.events,
                                     "mass": {"t": s.t[ii].tolist(), "m": s.mass[ii].tolist()}}
        return run


def bag_scenario(bag: Bag) -> Scenario | None:
    """The scenario stored in the bag by the recorder, or None; BagCorruptError (one line) if
    the stored text is damaged (see :mod:`hazard_bag.reader`) or no longer a valid scenario."""
    if bag.metadata_problem:
        raise BagCorruptError(bag.file, bag.metadata_problem)
    text = bag.custom.get(f"{PROJECT_KEY}.scenario")
    if not text:
        return None
    data = load_yaml_bounded(text, bag.file, "the stored scenario")
    if not isinstance(data, dict):
        raise BagCorruptError(bag.file, "the stored scenario is not a mapping")
    try:
        return scenario_from_dict(data)
    except (HazardCoreError, TypeError, ValueError, KeyError, AttributeError, OverflowError,
            RecursionError) as exc:  # a scenario written without a checksum may hold anything
        raise BagCorruptError(bag.file, "the stored scenario is not valid: "
                              + " ".join(str(exc).split())[:300]) from None


def load_run(bag: Bag, fields: bool | Iterable[str] = False,
             field_times: Iterable[float] | None = None) -> RunSeries:
    """Decode ``bag`` into series.

    ``fields``: False (none), True (all three field topics) or topic names to load.
    ``field_times``: only the field stamps nearest these sim times (s), e.g. for snapshots.
    Raises ForeignBagError for a bag not recorded from the hazard graph.
    """
    bag.require_ours()
    scenario = bag_scenario(bag)
    want_fields = set(FIELD_TOPICS if fields is True else (fields or ()))
    names = [s.name for s in scenario.sensors] if scenario else sorted(
        t.split("/")[1] for t in bag.topics if t.endswith("/measurement"))
    topic_of: dict[str, tuple[str, str]] = {}
    for n in names:
        topic_of[Topics.odom(n)] = ("odom", n)
        topic_of[Topics.cmd_vel(n)] = ("cmd", n)
        topic_of[Topics.measurement(n)] = ("meas", n)
    topics = [*topic_of, Topics.DIAGNOSTICS, Topics.OBSERVER_L2_ERROR, *want_fields]
    raw: dict[str, dict[str, dict[int, Any]]] = {n: {"health": {}, "odom": {}, "cmd": {},
                                                     "meas": {}} for n in names}
    l2: dict[int, codecs.L2Error] = {}
    grids: dict[str, dict[int, codecs.FieldData]] = {t: {} for t in want_fields}
    bad: dict[str, int] = {}
    wanted_ns = None
    if field_times is not None:
        wanted_ns = {codecs.ns_from_seconds(max(0.0, t)) for t in field_times}
    present = [t for t in topics if t in bag.topics]
    for m, msg in bag.decoded(present, bad=bad):
        try:
            if m.topic == Topics.DIAGNOSTICS:
                stamp = codecs.ns_from_stamp(msg.header.stamp)
                for h in codecs.decode_diagnostics(msg):
                    if h.sensor in raw:
                        raw[h.sensor]["health"].setdefault(stamp, h)
            elif m.topic == Topics.OBSERVER_L2_ERROR:
                e = codecs.decode_l2(msg)
                l2.setdefault(e.stamp_ns, e)
            elif m.topic in grids:
                stamp = codecs.ns_from_stamp(msg.header.stamp)
                if wanted_ns is None or _near(stamp, wanted_ns, scenario):
                    grids[m.topic].setdefault(stamp, codecs.decode_field(msg))
            else:
                kind, n = topic_of[m.topic]
                if kind == "odom":
                    v: Any = codecs.decode_odom(msg)
                elif kind == "cmd":
                    v = codecs.decode_cmd_vel(msg)
                else:
                    v = codecs.decode_measurement(msg)
                raw[n][kind].setdefault(v.stamp_ns, v)
        except CodecError:
            bad[m.topic] = bad.get(m.topic, 0) + 1
    sensors = {n: _sensor(n, raw[n]) for n in names}
    ks = sorted(l2)
    series = RunSeries(
        bag=bag, scenario=scenario,
        policy=bag.custom.get(f"{PROJECT_KEY}.policy", scenario.guidance.policy
                              if scenario else "unknown"),
        sensors=sensors,
        l2_t=_arr(k / 1e9 for k in ks), l2_error=_arr(l2[k].error for k in ks),
        l2_estimate=_arr(l2[k].estimate_norm for k in ks),
        l2_truth=_arr(l2[k].truth_norm for k in ks),
        fields={}, bad=bad)
    for topic, by_stamp in grids.items():
        if not by_stamp:
            continue
        stamps = sorted(by_stamp)
        first = by_stamp[stamps[0]]
        grid = (first.x_nodes.tolist(), first.y_nodes.tolist())
        other = [s for s in stamps if (by_stamp[s].x_nodes.tolist(),
                                        by_stamp[s].y_nodes.tolist()) != grid]
        if other:  # decodable, but not on the grid of the first: counted as bad
            bad[topic] = bad.get(topic, 0) + len(other)
            stamps = [s for s in stamps if s not in set(other)]
        series.fields[topic] = FieldSeries(
            topic, _arr(s / 1e9 for s in stamps), first.x_nodes, first.y_nodes,
            np.stack([by_stamp[s].values for s in stamps]))
    return series


def _near(stamp: int, wanted: set[int], scenario: Scenario | None) -> bool:
    half = codecs.ns_from_seconds(scenario.time.dt) // 2 if scenario else 5_000_000
    return any(abs(stamp - w) <= half for w in wanted)


def _sensor(name: str, raw: dict[str, dict[int, Any]]) -> SensorSeries:
    s = SensorSeries(name)
    hs = [raw["health"][k] for k in sorted(raw["health"])]
    s.t = _arr(k / 1e9 for k in sorted(raw["health"]))
    s.mass = _arr(h.mass for h in hs)
    s.mode = [h.mode for h in hs]
    s.events = [{"t": t, "mode": mode, "m": m} for h in hs for t, mode, m in h.events]
    if hs:
        s.m_thresh, s.m_max = hs[0].m_thresh, hs[0].m_max
    od = [raw["odom"][k] for k in sorted(raw["odom"])]
    s.pose_t = _arr(o.stamp_ns / 1e9 for o in od)
    s.x, s.y = _arr(o.x for o in od), _arr(o.y for o in od)
    s.vx, s.vy = _arr(o.vx for o in od), _arr(o.vy for o in od)
    cm = [raw["cmd"][k] for k in sorted(raw["cmd"])]
    s.cmd_t = _arr(c.stamp_ns / 1e9 for c in cm)
    s.cmd_vx, s.cmd_vy = _arr(c.vx for c in cm), _arr(c.vy for c in cm)
    me = [raw["meas"][k] for k in sorted(raw["meas"])]
    s.reading_t = _arr(r.stamp_ns / 1e9 for r in me)
    s.reading = _arr(r.value for r in me)
    return s
