"""Batched readings (issue 12 point 1): every sensor's reading of a step in one
``/plant/readings`` message, taken by the observer and the guidance with ``intake`` batch.

The codec and the checks are tested without ROS against the per-sensor path they replace (the
same Measurements, the same rejections, named by sensor); the node settings that go together;
and the graph: ``hazard run`` with per-sensor readings equals the in-process core, as with
batched ones (its default: tests/test_graph.py), so the batch changes the messages, not the
result.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from hazard_core.scenario import load_scenario
from hazard_msgs_py import codecs, peers
from hazard_msgs_py.codecs import CodecError, Measurement
from hazard_msgs_py.intake import SensorReadings
from hazard_msgs_py.names import Topics
from hazard_msgs_py.sync import StampSync
from hazard_msgs_py.validate import (
    LOCKSTEP_STEPS_AHEAD,
    Expected,
    Reasons,
    Rejection,
    SyncIntake,
    check_measurement,
    decode_readings,
    window_after,
)

NAMES = ["s1", "s2", "s3"]
DT_NS = 10_000_000


def expected() -> Expected:
    grid = np.linspace(0.0, 1.0, 5)
    return Expected(dt_ns=DT_NS, lx=1.0, ly=1.0, x_nodes=grid, y_nodes=grid,
                    edges={n: "interior" for n in NAMES})


POSITIONS = np.array([[0.1, 0.2], [0.5, 0.5], [0.9, 0.3]])
VALUES = np.array([0.25, -1.5, math.nan])  # s3 is inoperative: no reading


def test_a_batch_decodes_to_the_measurements_each_sensor_would_send() -> None:
    msg = codecs.encode_readings(POSITIONS, VALUES, 7 * DT_NS)
    assert (msg.height, msg.width, msg.is_dense) == (1, 3, False)
    got = codecs.decode_readings(msg)
    for i, m in enumerate(got):
        alone = codecs.decode_measurement(codecs.encode_measurement(
            POSITIONS[i, 0], POSITIONS[i, 1], VALUES[i], 7 * DT_NS))
        assert (m.stamp_ns, m.frame_id, m.x, m.y) == (alone.stamp_ns, alone.frame_id,
                                                      alone.x, alone.y)
        assert m.value == alone.value or (math.isnan(m.value) and math.isnan(alone.value))
    assert codecs.encode_readings(POSITIONS, [1.0, 2.0, 3.0], 0).is_dense


@pytest.mark.parametrize(("positions", "values", "match"), [
    (POSITIONS, [1.0, 2.0], r"\(n, 2\) positions and \(n,\) values"),
    (np.zeros((0, 2)), [], "n >= 1"),
    ([[0.1, math.inf], [0.5, 0.5]], [1.0, 2.0], r"position \[0.1, inf\] is not finite"),
    ([[0.1, 0.2], [0.5, 0.5]], [1.0, -math.inf], "finite or NaN"),
])
def test_a_bad_batch_is_not_encoded(positions: Any, values: Any, match: str) -> None:
    with pytest.raises(CodecError, match=match):
        codecs.encode_readings(positions, values, 0)


def test_a_batch_of_the_wrong_size_or_layout_is_rejected_as_a_whole() -> None:
    msg = codecs.encode_readings(POSITIONS[:2], VALUES[:2], 0)
    got = decode_readings(msg, 3)
    assert isinstance(got, Rejection) and got.reason == Reasons.SIZE
    assert "1 x 2 points, expected 1 x 3 (one per sensor)" in got.detail
    bad = codecs.encode_readings(POSITIONS, VALUES, 0)
    bad.point_step = 16  # the value field no longer fits
    got = decode_readings(bad, 3)
    assert isinstance(got, Rejection) and got.reason == Reasons.MALFORMED


class FakeNode:
    """What SensorReadings needs of a node: it subscribes, and names topics."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Callable[[Any], None]] = {}

    def create_subscription(self, _type: Any, topic: str, callback: Callable[[Any], None],
                            _qos: Any, **_kw: Any) -> None:
        self.callbacks[topic] = callback

    def resolve_topic_name(self, topic: str) -> str:
        return "/robot1/" + topic


class Reporter:
    def __init__(self) -> None:
        self.rejected: list[tuple[str, str]] = []

    def reject(self, topic: str, rejection: Rejection) -> None:
        self.rejected.append((topic, rejection.reason))


def _readings(batch: bool, dead: frozenset[str] = frozenset()
              ) -> tuple[FakeNode, Reporter, list[tuple[str, Measurement]]]:
    node, reporter, filed = FakeNode(), Reporter(), []
    sync: StampSync[Any] = StampSync([*NAMES, "field"])  # the field has not come: held

    def on_grid(name: str, m: Measurement) -> None:  # as the nodes do: file it in the sync
        filed.append((name, m))
        sync.add(name, m.stamp_ns, m)

    intake = SyncIntake(sync, DT_NS, lambda: 0, reporter.reject,
                        max_ahead=LOCKSTEP_STEPS_AHEAD)
    SensorReadings(node, NAMES, expected(), intake, reporter, on_grid=on_grid,
                   operative=lambda n: n not in dead, batch=batch)
    return node, reporter, filed


def test_the_batch_intake_files_what_the_per_sensor_intake_files() -> None:
    node, reporter, filed = _readings(batch=True, dead=frozenset({"s3"}))
    assert list(node.callbacks) == ["plant/readings"]  # one subscription, relative
    node.callbacks["plant/readings"](codecs.encode_readings(POSITIONS, VALUES, 0))
    alone_node, _, alone = _readings(batch=False, dead=frozenset({"s3"}))
    assert list(alone_node.callbacks) == [f"{n}/measurement" for n in NAMES]
    for i, n in enumerate(NAMES):
        alone_node.callbacks[f"{n}/measurement"](codecs.encode_measurement(
            POSITIONS[i, 0], POSITIONS[i, 1], VALUES[i], 0))
    assert [n for n, _ in filed] == [n for n, _ in alone] == NAMES
    for (_, a), (_, b) in zip(filed, alone, strict=True):
        assert (a.stamp_ns, a.x, a.y) == (b.stamp_ns, b.x, b.y)
        assert a.value == b.value or (math.isnan(a.value) and math.isnan(b.value))
    assert reporter.rejected == []


def test_a_bad_point_is_rejected_for_its_sensor_alone_and_named_by_it() -> None:
    node, reporter, filed = _readings(batch=True)
    values = VALUES.copy()
    values[2] = 4.0
    positions = POSITIONS.copy()
    positions[1] = (1.5, 0.5)  # outside the domain
    node.callbacks["plant/readings"](codecs.encode_readings(positions, values, 0))
    assert [n for n, _ in filed] == ["s1", "s3"]
    assert reporter.rejected == [("/plant/readings (s2)", Reasons.OUTSIDE_DOMAIN)]
    # the same point alone is rejected for the same reason
    alone = check_measurement(codecs.encode_measurement(1.5, 0.5, 1.0, 0), expected(), "s2",
                              window_after(None, DT_NS, max_ahead=LOCKSTEP_STEPS_AHEAD))
    assert isinstance(alone, Rejection) and alone.reason == Reasons.OUTSIDE_DOMAIN


def test_a_second_batch_of_a_step_and_a_malformed_one_are_rejected() -> None:
    node, reporter, filed = _readings(batch=True)
    msg = codecs.encode_readings(POSITIONS, [1.0, 2.0, 3.0], 0)
    node.callbacks["plant/readings"](msg)
    node.callbacks["plant/readings"](msg)
    short = codecs.encode_readings(POSITIONS[:2], [1.0, 2.0], DT_NS)
    node.callbacks["plant/readings"](short)
    assert len(filed) == 3
    assert reporter.rejected == [(f"/plant/readings ({n})", Reasons.DUPLICATE) for n in NAMES] \
        + [("/plant/readings", Reasons.SIZE)]


def test_batch_needs_the_grid_intake() -> None:
    from hazard_msgs_py.intake import LatestReadings

    with pytest.raises(ValueError, match="batch readings are a grid intake"):
        SensorReadings(FakeNode(), NAMES, expected(), None, Reporter(),
                       sink=LatestReadings(NAMES, 0, 0), batch=True)


def test_the_peer_rules_follow_the_batch() -> None:
    def topics(node: str, batch: bool) -> set[str]:
        return {r.topic for r in peers.inputs(node, ["s1", "s2"], sim_time=False, batch=batch)}

    assert topics("observer", True) == {Topics.PLANT_READINGS, Topics.PLANT_FIELD}
    assert topics("guidance", True) == {Topics.PLANT_READINGS, Topics.OBSERVER_ERROR}
    assert topics("observer", False) == {"/s1/measurement", "/s2/measurement",
                                         Topics.PLANT_FIELD}
    monitor = topics("monitor", True)
    assert Topics.PLANT_READINGS in monitor and "/s1/measurement" in monitor
    assert peers.graph_publishers(["s1"], batch=True)[Topics.PLANT_READINGS] == ("plant",)
    assert Topics.type_of("/robot1/plant/readings") == "sensor_msgs/msg/PointCloud2"
    assert Topics.PLANT_READINGS not in Topics.graph(["s1"])
    assert Topics.graph(["s1"], batch=True)[Topics.PLANT_READINGS] == \
        "sensor_msgs/msg/PointCloud2"


# ---------------------------------------------------------------------------------------------
# Settings that go together
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("node", "overrides", "match"), [
    ("plant", {"readings": "batch", "vehicles": "external", "mode": "realtime"},
     "parameter 'readings' = 'batch' needs parameter 'vehicles' = 'simulated'"),
    ("plant", {"readings": "all"}, "parameter 'readings' = 'all': allowed per_sensor, batch, "
                                   "both"),
    ("guidance", {"time_source": "inputs", "intake": "stamped"},
     "parameter 'time_source' = 'inputs' needs parameter 'intake' = 'grid' or 'batch'"),
    ("guidance", {"odometry": False, "command_frame": "base_link"},
     "parameter 'odometry' = false needs parameter 'command_frame' = 'map'"),
    ("guidance", {"odometry": "no"}, "parameter 'odometry' = 'no': allowed true, false"),
    ("observer", {"intake": "batches"}, "allowed grid, batch, stamped"),
])
def test_settings_that_do_not_go_together_fail_naming_them(node: str, overrides: dict[str, Any],
                                                           match: str) -> None:
    from hazard_msgs_py.params import ParameterError, resolve

    with pytest.raises(ParameterError, match=re.escape(match)):
        resolve(node, {"scenario": "paper", **overrides})


# ---------------------------------------------------------------------------------------------
# The graph
# ---------------------------------------------------------------------------------------------


# batched readings are hazard run's default, which tests/test_graph.py checks against the core
@pytest.mark.ros
def test_hazard_run_with_per_sensor_readings_equals_the_core(domain_id: int,
                                                              launcher: Any) -> None:
    readings = "per-sensor"
    from graph_helpers import hazard_executable, ros_env
    from hazard_core.study import run_policy

    proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--policy", "ternary",
                                     "--duration", "1.5", "--json", "--domain-id",
                                     str(domain_id), "--readings", readings],
                          ros_env(domain_id))
    assert proc.wait(150.0) == 0, proc.stderr()[-2000:]
    got = json.loads(proc.stdout())["runs"]["ternary"]
    want = run_policy(load_scenario("paper").with_overrides({"time.t_end": 1.5}), "ternary")
    np.testing.assert_allclose(got["mass"]["m"], want["mass"]["m"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["l2_error"]["e"], want["l2_error"]["e"], rtol=0, atol=1e-9)
    assert [e["mode"] for e in got["events"]] == [e["mode"] for e in want["events"]]
