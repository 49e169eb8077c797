"""Input validation (hazard_msgs_py.validate) and the nodes' rejection counts
(hazard_msgs_py.node_status), on real message objects without ``rclpy.init()``.

Every kind of bad message that ``tests/bad_publisher.py`` sends into the graph is checked here
the way its receiving node checks it, and must be rejected with the reason the graph test
expects; the messages the nodes themselves publish must pass.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from bad_publisher import KINDS, Context, reliability_scenario
from hazard_core.plant import Plant
from hazard_core.scenario import Scenario
from hazard_msgs_py import codecs
from hazard_msgs_py.codecs import Command, FieldData, Measurement, SensorHealth
from hazard_msgs_py.names import Frames, Topics
from hazard_msgs_py.node_status import (
    RejectionCounter,
    decode_node_status,
    encode_node_status,
)
from hazard_msgs_py.validate import (
    MAX_STEPS_AHEAD,
    Expected,
    Reasons,
    Rejection,
    Window,
    check_command,
    check_field,
    check_in_window,
    check_measurement,
    frame_problem,
    position_problem,
    reading_problem,
    stamp_problem,
    window_after,
    window_at,
)

pytestmark = pytest.mark.filterwarnings(r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")

DT = 10_000_000  # ns, the paper's 0.01 s
NOW = 30 * DT


@pytest.fixture(scope="module")
def scn() -> Scenario:
    return reliability_scenario()


@pytest.fixture(scope="module")
def expected(scn: Scenario) -> Expected:
    mesh = Plant(scn).disc.mesh
    return Expected.from_scenario(scn, mesh.x_nodes, mesh.y_nodes)


def _verdict(kind_name: str, node: str, ctx: Context, expected: Expected,
             last_done: int | None) -> object:
    """What ``node`` makes of the kind's message: the decoded value or a Rejection."""
    kind = KINDS[kind_name]
    msg = kind.build(ctx)
    topic = kind.topic(ctx)
    if node == "plant":
        return check_command(msg, expected, ctx.sensor, window_at(ctx.now_ns))
    window = window_after(last_done, expected.dt_ns)
    if topic.endswith("/measurement"):
        sensor = topic.split("/")[1]
        return check_measurement(msg, expected, sensor, window, operative=not kind.dead)
    return check_field(msg, expected, window)


CASES = [(name, node) for name, kind in KINDS.items() for node in kind.rejected_by]


@pytest.mark.parametrize(("name", "node"), CASES, ids=[f"{n}-{k}" for n, k in CASES])
def test_each_bad_kind_is_rejected_with_its_reason(name: str, node: str, scn: Scenario,
                                                   expected: Expected) -> None:
    kind = KINDS[name]
    # As in the graph: "start" kinds before the run (nothing processed), all kinds mid-run.
    phases = [(NOW, NOW)] if kind.run_only else [(0, None), (NOW, NOW)]
    for now, last_done in phases:
        ctx = Context(scn, now, "sensor_0", "sensor_1")
        got = _verdict(name, node, ctx, expected, last_done)
        assert isinstance(got, Rejection), f"{name} at {now} ns accepted by the {node}: {got}"
        assert got.reason == kind.rejected_by[node], f"{name}: {got}"
        assert "\n" not in got.detail and got.detail, got


def test_the_nodes_own_messages_pass(scn: Scenario, expected: Expected) -> None:
    plant = Plant(scn)
    mesh = plant.disc.mesh
    meas = plant.measurements()
    window = window_after(None, DT)
    for i, s in enumerate(scn.sensors):
        x, y = (float(v) for v in meas.positions[i])
        msg = codecs.encode_measurement(x, y, float(meas.values[i]), 0)
        got = check_measurement(msg, expected, s.name, window)
        assert isinstance(got, Measurement) and (got.x, got.y) == (x, y)
        nan = codecs.encode_measurement(x, y, math.nan, 0)  # no reading: fine, dead or alive
        assert isinstance(check_measurement(nan, expected, s.name, window, True), Measurement)
        assert isinstance(check_measurement(nan, expected, s.name, window, False), Measurement)
    field = codecs.encode_field(mesh.x_nodes, mesh.y_nodes, plant.field(), 0)
    got_f = check_field(field, expected, window)
    assert isinstance(got_f, FieldData)
    np.testing.assert_array_equal(got_f.values, plant.field())
    cmd = codecs.encode_cmd_vel(0.3, -0.2, NOW)
    got_c = check_command(cmd, expected, "sensor_0", window_at(NOW))
    assert got_c == Command(NOW, 0.3, -0.2)


def test_edge_sensors_must_be_on_their_edge(expected: Expected) -> None:
    lx, ly = expected.lx, expected.ly
    assert position_problem(0.3, ly, expected, "top") is None
    assert position_problem(lx, 0.3, expected, "right") is None
    for x, y, edge in ((0.3, ly - 1e-12, "top"), (lx - 1e-12, 0.3, "right")):
        got = position_problem(x, y, expected, edge)
        assert got is not None and got.reason == Reasons.OUTSIDE_DOMAIN, got
    got = position_problem(-1e-12, 0.5, expected)
    assert got is not None and got.reason == Reasons.OUTSIDE_DOMAIN
    got = position_problem(math.inf, 0.5, expected)
    assert got is not None and got.reason == Reasons.NON_FINITE


def test_readings() -> None:
    assert reading_problem(1.0) is None
    assert reading_problem(math.nan) is None
    assert reading_problem(math.nan, operative=False) is None
    for value, operative, reason in ((math.inf, True, Reasons.NON_FINITE),
                                     (-math.inf, False, Reasons.NON_FINITE),
                                     (0.0, False, Reasons.DEAD_SENSOR)):
        got = reading_problem(value, operative)
        assert got is not None and got.reason == reason


def test_frames() -> None:
    assert frame_problem(Frames.MAP, "x", "s0") is None
    cases = {("odom", "s0"): Reasons.FRAME, ("", None): Reasons.FRAME,
             ("s0/base_link", "s0"): Reasons.FRAME,  # its own body frame: not the contract's
             ("s0/base_link", None): Reasons.FRAME,
             ("s1/base_link", "s0"): Reasons.UNKNOWN_SENSOR,
             ("/base_link", "s0"): Reasons.UNKNOWN_SENSOR}
    for (frame, sensor), reason in cases.items():
        got = frame_problem(frame, "cmd_vel", sensor)
        assert got is not None and got.reason == reason, (frame, sensor, got)


def test_stamp_windows() -> None:
    w = window_after(None, DT)
    assert w == Window(0, MAX_STEPS_AHEAD * DT)
    w = window_after(NOW, DT)
    assert (w.first_ns, w.last_ns) == (NOW + 1, NOW + MAX_STEPS_AHEAD * DT)
    assert stamp_problem(NOW + DT, DT, w) is None
    assert stamp_problem(NOW + MAX_STEPS_AHEAD * DT, DT, w) is None
    for stamp, reason in ((NOW, Reasons.STALE), (0, Reasons.STALE),
                          (NOW + (MAX_STEPS_AHEAD + 1) * DT, Reasons.FUTURE),
                          (NOW + DT + 1, Reasons.OFF_GRID)):
        got = stamp_problem(stamp, DT, w)
        assert got is not None and got.reason == reason, (stamp, got)
    # The sim clock moves the far end (a realtime node that lags its inputs keeps up).
    assert window_after(NOW, DT, now_ns=10 * NOW).last_ns == 10 * NOW + MAX_STEPS_AHEAD * DT
    plant = window_at(NOW)
    assert stamp_problem(NOW, DT, plant) is None
    for stamp, reason in ((NOW - DT, Reasons.STALE), (NOW + DT, Reasons.FUTURE)):
        got = stamp_problem(stamp, DT, plant)
        assert got is not None and got.reason == reason


def test_future_verdicts_are_rechecked_against_the_clock_only_then(scn: Scenario,
                                                                   expected: Expected) -> None:
    x, y = scn.sensors[0].position
    ahead = NOW + 2 * MAX_STEPS_AHEAD * DT
    msg = codecs.encode_measurement(x, y, 1.0, ahead)
    reads: list[int] = []

    def clock(value: int) -> int:
        reads.append(value)
        return value

    def check(w: Window) -> Measurement | Rejection:
        return check_measurement(msg, expected, "sensor_0", w)

    got = check_in_window(check, NOW, DT, lambda: clock(0))  # no sim clock
    assert isinstance(got, Rejection) and got.reason == Reasons.FUTURE
    got = check_in_window(check, NOW, DT, lambda: clock(ahead - DT))  # the clock is there
    assert isinstance(got, Measurement)
    near = codecs.encode_measurement(x, y, 1.0, NOW + DT)
    reads.clear()
    assert isinstance(check_in_window(
        lambda w: check_measurement(near, expected, "sensor_0", w), NOW, DT,
        lambda: clock(0)), Measurement)
    assert reads == [], "the clock must not be read for a stamp inside the window"


def test_the_sync_tells_what_it_holds() -> None:
    from hazard_msgs_py.sync import StampSync

    sync: StampSync[int] = StampSync(["a", "b"])
    sync.add("a", DT, 1)
    assert sync.holds("a", DT) and not sync.holds("b", DT) and not sync.holds("a", 2 * DT)
    sync.add("b", DT, 2)
    assert not sync.holds("a", DT)  # completed and handed out


# ---------------------------------------------------------------------------------------------
# node_status
# ---------------------------------------------------------------------------------------------


def test_counter_throttles_per_topic_and_reason() -> None:
    t = [0.0]
    counter = RejectionCounter("observer", throttle_s=5.0, clock=lambda: t[0])
    frame = Rejection(Reasons.FRAME, "frame_id 'odom'")
    stale = Rejection(Reasons.STALE, "stamp 0 s")
    lines = [counter.add("/a", frame), counter.add("/a", frame), counter.add("/a", stale),
             counter.add("/b", frame)]
    assert [line is not None for line in lines] == [True, False, True, True]
    assert lines[0] == "dropped a bad message on /a: frame: frame_id 'odom'"
    t[0] = 5.0
    again = counter.add("/a", frame)
    assert again is not None and again.endswith("(1 more like it since the last warning)")
    assert counter.counts[Reasons.FRAME] == 4 and counter.counts[Reasons.STALE] == 1
    assert counter.total == 5 and counter.changed
    counter.status(0)
    assert not counter.changed


def test_node_status_round_trip_and_sensor_health_keep_apart() -> None:
    counts = {Reasons.FRAME: 2, Reasons.STALE: 1}
    msg = encode_node_status("plant", counts, 12 * DT)
    [status] = msg.status
    assert status.name == "plant" and status.level == DiagnosticStatus.WARN
    keys = [kv.key for kv in status.values]
    assert keys == [f"rejected_{r}" for r in Reasons.ALL] + ["rejected_total"]
    assert dict((kv.key, kv.value) for kv in status.values)["rejected_total"] == "3"
    assert "frame 2" in status.message and "stale 1" in status.message
    assert codecs.ns_from_stamp(msg.header.stamp) == 12 * DT
    assert decode_node_status(msg) == {"plant": {r: counts.get(r, 0) for r in Reasons.ALL}}
    assert encode_node_status("guidance", {}, 0).status[0].level == DiagnosticStatus.OK
    # The sensor-health decoder (run monitor, tests) skips node statuses, and vice versa.
    assert codecs.decode_diagnostics(msg) == []
    health = codecs.encode_diagnostics([SensorHealth("s0", "sensitive", 0.1, 2.5, 5.0)], 0)
    assert decode_node_status(health) == {}
    mixed = DiagnosticArray()
    mixed.status = [*health.status, status]
    assert [h.sensor for h in codecs.decode_diagnostics(mixed)] == ["s0"]
    assert list(decode_node_status(mixed)) == ["plant"]


def test_topics_of_the_bad_kinds_are_the_contract_topics(scn: Scenario) -> None:
    ctx = Context(scn, 0, "sensor_0", "sensor_1")
    topics = {KINDS[k].topic(ctx) for k in KINDS}
    assert topics == {Topics.measurement("sensor_0"), Topics.measurement("sensor_1"),
                      Topics.PLANT_FIELD, Topics.OBSERVER_ERROR, Topics.cmd_vel("sensor_0")}
    reasons = {r for k in KINDS.values() for r in k.rejected_by.values()}
    # a flood is many messages, not one bad kind: tests/test_crosstalk.py sends one
    assert reasons == set(Reasons.ALL) - {Reasons.DUPLICATE, Reasons.FLOOD}, \
        "a reason without a graph case"


def test_validation_imports_no_rclpy() -> None:
    code = ("import sys\n"
            "sys.modules['rclpy'] = None  # any import of rclpy now fails\n"
            "import hazard_msgs_py.validate, hazard_msgs_py.node_status\n"
            "print(sorted(m for m in sys.modules if m.startswith('rclpy')))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "['rclpy']", proc.stdout  # only the blocker itself
