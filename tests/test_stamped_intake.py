"""The stamped intake (issue 10, point 3): readings at any rate and stamp from any source.

The rules (hazard_msgs_py.intake) are tested without ROS; then the observer alone on wall
time, fed by a test probe at 20 Hz with ordinary clock stamps: every estimate it publishes
equals the pure intake plus the core observer replayed on the same readings (to 1e-9), no
error field goes out without a truth, bad readings are counted and dropped, and a silent
sensor is reported as a gap on /diagnostics.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from hazard_core.observer import Observer
from hazard_core.scenario import load_scenario
from hazard_msgs_py import codecs
from hazard_msgs_py.codecs import Measurement
from hazard_msgs_py.intake import LatestReadings, StampedReadings
from hazard_msgs_py.validate import Reasons, Rejection

MS = 1_000_000
DT = 10 * MS


def _m(stamp_ns: int, value: float, x: float = 0.5, y: float = 0.5) -> Measurement:
    return Measurement(stamp_ns=stamp_ns, frame_id="map", x=x, y=y, value=value)


def _intake(**kw: Any) -> StampedReadings:
    args = {"latency_ns": 50 * MS, "hold_ns": 25 * MS, "future_ns": 50 * MS,
            "gap_ns": 1000 * MS, "once": False, **kw}
    return StampedReadings(["a", "b"], DT, **args)


def test_a_reading_is_injected_in_the_step_of_its_stamp_at_its_pose() -> None:
    r = _intake()
    r.start(1_000 * MS + 3 * MS, sim_time=False)  # wall: origin at the start floored to dt
    assert r.origin_ns == 1_000 * MS
    assert r.offer("a", _m(1_004 * MS, 2.0, 0.2, 0.3), 1_005 * MS) is None
    assert r.offer("a", _m(1_009 * MS, 3.0, 0.25, 0.3), 1_009 * MS) is None  # newer, same step
    assert r.offer("b", _m(1_011 * MS, 5.0), 1_011 * MS) is None
    assert r.due(1_049 * MS) == []  # step 0 (t_0 = 1000 ms) closes at t_0 + latency
    steps = r.due(1_060 * MS)
    assert [s.k for s in steps] == [0, 1]
    s0, s1 = steps
    assert math.isnan(s0.values[0]) and math.isnan(s0.values[1])  # t_0 = 1000 ms: none yet
    assert s1.values[0] == 3.0 and tuple(s1.positions[0]) == (0.25, 0.3)  # newest of the step
    assert math.isnan(s1.values[1])  # b's reading (1011 ms) belongs to step 2
    assert s1.fresh == (True, False)


def test_the_hold_and_the_once_rule() -> None:
    held, once = _intake(), _intake(once=True)
    for r in (held, once):
        r.start(0, sim_time=True)
        r.offer("a", _m(5 * MS, 2.0), 5 * MS)
    h = [s.values[0] for s in held.due(100 * MS)]
    o = [s.values[0] for s in once.due(100 * MS)]
    # steps at 0, 10, 20, 30, 40 ms: the reading (5 ms) is in step 1, held 25 ms after its
    # stamp (to 30 ms, inclusive)
    assert [v == 2.0 for v in h[:5]] == [False, True, True, True, False]
    assert [v == 2.0 for v in o[:5]] == [False, True, False, False, False]


def test_stale_and_future_stamps_are_rejected_and_never_filed() -> None:
    r = _intake()
    r.start(0, sim_time=True)
    r.due(100 * MS)  # closes steps up to 50 ms
    late = r.offer("a", _m(40 * MS, 1.0), 100 * MS)
    assert isinstance(late, Rejection) and late.reason == Reasons.STALE
    ahead = r.offer("a", _m(151 * MS, 1.0), 100 * MS)
    assert isinstance(ahead, Rejection) and ahead.reason == Reasons.FUTURE
    assert all(math.isnan(s.values[0]) for s in r.due(400 * MS))


def test_a_sensor_silent_for_the_gap_time_is_in_a_gap_until_it_reads_again() -> None:
    r = _intake(gap_ns=200 * MS)
    r.start(0, sim_time=True)
    r.offer("a", _m(10 * MS, 1.0), 10 * MS)
    assert r.gaps(150 * MS) == ([], [])
    assert r.gaps(205 * MS) == (["b"], [])  # b never read: a gap once the intake ran 200 ms
    assert r.gaps(300 * MS) == (["a"], [])
    r.offer("a", _m(300 * MS, 1.0), 300 * MS)
    assert r.gaps(310 * MS) == ([], ["a"])
    assert r.in_gap == {"b"}


def test_a_reading_filed_before_the_start_and_stamped_before_it_is_never_injected() -> None:
    r = _intake(once=True)  # (held, it would be past its hold anyway)
    assert r.offer("a", _m(100 * MS, 7.0), 505 * MS) is None  # before start(): not yet known
    r.start(505 * MS, sim_time=True)  # the first step is 500 ms: 100 ms is long closed
    assert all(math.isnan(s.values[0]) for s in r.due(600 * MS))


def test_on_sim_time_the_origin_is_zero_and_earlier_steps_are_closed() -> None:
    r = _intake()
    r.start(505 * MS, sim_time=True)
    assert r.origin_ns == 0
    stale = r.offer("a", _m(400 * MS, 1.0), 505 * MS)
    assert isinstance(stale, Rejection) and stale.reason == Reasons.STALE
    assert [s.k for s in r.due(560 * MS)] == [50, 51]


def test_the_guidance_takes_each_sensors_newest_reading_at_or_before_the_step() -> None:
    r = LatestReadings(["a", "b"], future_ns=50 * MS, gap_ns=200 * MS)
    r.offer("a", _m(12 * MS, 1.0, 0.1, 0.2), 12 * MS)
    r.offer("a", _m(18 * MS, 2.0, 0.15, 0.2), 18 * MS)
    assert r.at(20 * MS) is None and r.waiting_for() == ["b"]  # b has not read: held back
    r.offer("b", _m(25 * MS, 7.0), 25 * MS)
    r.offer("a", _m(28 * MS, 3.0), 28 * MS)
    r.offer("a", _m(26 * MS, 9.0), 28 * MS)  # out of order: filed at its place
    got = r.at(30 * MS)
    assert got is not None
    positions, values = got
    assert list(values) == [3.0, 7.0]
    assert positions.tolist() == [[0.5, 0.5], [0.5, 0.5]]  # the newest readings' poses
    got = r.at(40 * MS)  # nothing new: both held at their newest
    assert got is not None and list(got[1]) == [3.0, 7.0]
    stale = r.offer("a", _m(35 * MS, 1.0), 41 * MS)
    assert isinstance(stale, Rejection) and stale.reason == Reasons.STALE
    ahead = r.offer("a", _m(200 * MS, 1.0), 41 * MS)
    assert isinstance(ahead, Rejection) and ahead.reason == Reasons.FUTURE
    assert r.gaps(240 * MS) == (["a", "b"], [])


# ---------------------------------------------------------------------------------------------
# The observer node on wall time, fed by a probe
# ---------------------------------------------------------------------------------------------


@pytest.mark.ros
def test_the_stamped_observer_equals_the_core_on_the_same_readings(
        domain_id: int, launcher: Any, probe: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2

    from graph_helpers import p
    from hazard_msgs_py import qos
    from hazard_msgs_py.names import Topics
    from hazard_msgs_py.node_status import decode_node_status

    scn = load_scenario("paper")
    name = scn.sensors[0].name
    latency, hold, gap = 1.0, 0.1, 1.0
    proc = launcher.node("observer", domain_id, [
        *p("scenario", "paper"), *p("intake", "stamped"), *p("max_latency", latency),
        *p("reading_hold", hold), *p("reading_gap", gap)])
    est = probe.record(Topics.OBSERVER_ESTIMATE, PointCloud2, qos.FIELDS)
    err = probe.record(Topics.OBSERVER_ERROR, PointCloud2, qos.FIELDS)
    diag = probe.record(Topics.DIAGNOSTICS, DiagnosticArray, qos.DIAGNOSTICS)
    pub = probe.publisher(Topics.measurement(name), PointCloud2, qos_profile_sensor_data)
    probe.spin_until(lambda: est.messages and pub.get_subscription_count() > 0, 60,
                     "the observer's first estimate and its reading subscription", [proc])
    clock = probe.node.get_clock()
    sent: list[Measurement] = []
    rng = np.random.default_rng(3)
    next_at = clock.now().nanoseconds
    while len(sent) < 40:  # 20 Hz for 2 s, wall stamps, a moving pose
        now = clock.now().nanoseconds
        if now >= next_at:
            x, y = 0.3 + 0.01 * len(sent), 0.6
            m = Measurement(now, "map", x, y, float(rng.uniform(0.5, 2.0)))
            pub.publish(codecs.encode_measurement(m.x, m.y, m.value, m.stamp_ns))
            sent.append(m)
            next_at += 50 * MS
        probe.executor.spin_once(timeout_sec=0.005)
    bad = [codecs.encode_measurement(0.5, 0.5, math.nan, clock.now().nanoseconds),
           codecs.encode_measurement(1.5, 0.5, 1.0, clock.now().nanoseconds),
           codecs.encode_measurement(0.5, 0.5, 1.0, clock.now().nanoseconds - 30 * 10**9),
           codecs.encode_measurement(0.5, 0.5, 1.0, clock.now().nanoseconds + 30 * 10**9)]
    other = codecs.encode_measurement(0.5, 0.5, 1.0, clock.now().nanoseconds)
    other.header.frame_id = "odom"
    for msg in [*bad, other]:
        pub.publish(msg)
    last_sent = sent[-1].stamp_ns
    dt = codecs.ns_from_seconds(scn.time.dt)

    def counts() -> dict[str, int]:
        out: dict[str, int] = {}
        for msg in diag.messages:
            out.update(decode_node_status(msg).get("observer", {}))
        return out

    def gap_reported() -> bool:
        return any(kv.key == "reading_gaps" for msg in diag.messages for st in msg.status
                   if st.name == "observer" for kv in st.values)

    want = {Reasons.NON_FINITE: 1, Reasons.OUTSIDE_DOMAIN: 1, Reasons.STALE: 1,
            Reasons.FUTURE: 1, Reasons.FRAME: 1}
    probe.spin_until(lambda: max(est.stamps) > last_sent + 2 * codecs.ns_from_seconds(latency)
                     and all(counts().get(k, 0) >= n for k, n in want.items())
                     and gap_reported(), 60,
                     "estimates past the last reading, the rejections and the gap", [proc])
    assert {k: counts()[k] for k in want} == want
    assert err.messages == []  # no truth, no error field
    # replay: the same intake rules and the core observer on the readings that were sent
    stamps = sorted(est.stamps)
    origin = stamps[0]
    assert all((b - a) == dt for a, b in itertools.pairwise(stamps)), "a gap"
    readings = StampedReadings([name], dt, codecs.ns_from_seconds(latency),
                               codecs.ns_from_seconds(hold), 50 * MS,
                               codecs.ns_from_seconds(gap))
    readings.start(origin, sim_time=False)
    for m in sent:
        assert readings.offer(name, m, m.stamp_ns) is None
    core = Observer(scn)
    got = {codecs.ns_from_stamp(m.header.stamp): codecs.decode_field(m).values
           for m in est.messages}
    injected = 0
    for step in readings.due(stamps[-1] + codecs.ns_from_seconds(latency)):
        out = core.update(step.k, step.positions, step.values)
        injected += int(np.isfinite(step.values[0]))
        np.testing.assert_allclose(got[step.stamp_ns], out.estimate, rtol=0, atol=1e-9,
                                   err_msg=f"step {step.k}")
    assert injected >= 40, injected  # each reading held over its following steps
