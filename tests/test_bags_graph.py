"""Bags of the running graph: the recorder loses nothing in lockstep and stops cleanly; the
player reproduces a run into fresh nodes; the committed reference bag is reproduced exactly
by the current code (any change to the numerics or the messages fails here first).

Every test starts real processes on a ROS domain of its own and waits on conditions.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from graph_helpers import (
    INSTALL,
    ROOT,
    Launcher,
    NodeProcess,
    Probe,
    hazard_executable,
    next_domain_id,
    p,
    ros_env,
)
from hazard_bag.reader import Bag, open_bag
from hazard_bag.series import bag_scenario, load_run
from hazard_core.scenario import Scenario, load_scenario
from hazard_core.simulation import simulate
from hazard_core.study import run_policy
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.names import Topics

pytestmark = [pytest.mark.ros, pytest.mark.filterwarnings(
    r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")]

REFERENCE = ROOT / "bags" / "reference"
WIDE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""A probe subscription that keeps a whole run (the writers' TRANSIENT_LOCAL history too)."""
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


class CoreTrace:
    """Recorder of the in-process run: error field, commands and readings per step."""

    def __init__(self) -> None:
        self.error: dict[int, np.ndarray] = {}
        self.commands: dict[int, np.ndarray] = {}
        self.readings: dict[int, np.ndarray] = {}

    def record(self, meas: Any, obs: Any, guid: Any) -> None:
        self.error[meas.k] = obs.error.copy()
        self.commands[meas.k] = guid.commands.copy()
        self.readings[meas.k] = np.array(meas.values, dtype=float)


def _recorded_errors(bag: Bag) -> dict[int, np.ndarray]:
    out: dict[int, np.ndarray] = {}
    for _, msg in bag.decoded([Topics.OBSERVER_ERROR]):
        f = codecs.decode_field(msg)
        out.setdefault(f.stamp_ns, f.values)
    return out


def _recorded_commands(bag: Bag, sensor: str) -> dict[int, tuple[float, float]]:
    out: dict[int, tuple[float, float]] = {}
    for _, msg in bag.decoded([Topics.cmd_vel(sensor)]):
        c = codecs.decode_cmd_vel(msg)
        out.setdefault(c.stamp_ns, (c.vx, c.vy))
    return out


def _scenario_file(bag: Bag, tmp: Path) -> Path:
    scn = bag_scenario(bag)
    assert scn is not None, "the bag carries no scenario"
    path = tmp / "scenario.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    return path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Bag, Scenario]]:
    """A lockstep binary run of the paper scenario (1.6 s, past the averse switch at 1.23 s)
    recorded by ``hazard run --record``."""
    tmp = tmp_path_factory.mktemp("recorded")
    launcher = Launcher(tmp / "logs")
    domain = next_domain_id()
    try:
        proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--policy",
                                         "binary", "--duration", "1.6", "--record",
                                         str(tmp / "run"), "--domain-id", str(domain)],
                              ros_env(domain))
        assert proc.wait(120) == 0, proc.stderr()[-3000:]
    finally:
        launcher.close()
    scn = load_scenario("paper").with_policy("binary").with_overrides({"time.t_end": 1.6})
    yield open_bag(tmp / "run"), scn


# ---------------------------------------------------------------------------------------------
# Recorder
# ---------------------------------------------------------------------------------------------


def test_lockstep_recording_has_every_published_message(recorded: tuple[Bag, Scenario]
                                                        ) -> None:
    bag, scn = recorded
    assert bag.damage is None
    steps = scn.time.steps + 1  # each node publishes once per step k = 0..N on each topic
    want_topics = set(Topics.graph([s.name for s in scn.sensors]))
    assert set(bag.topics) == want_topics
    dt = codecs.ns_from_seconds(scn.time.dt)
    every = {k * dt for k in range(steps)}
    stamps: dict[str, list[int]] = {}
    for m, msg in bag.decoded():
        if m.topic == Topics.CLOCK:
            stamps.setdefault(m.topic, []).append(codecs.decode_clock(msg))
        elif m.topic == Topics.DIAGNOSTICS:  # the sensors' health; node statuses may be extra
            if codecs.decode_diagnostics(msg):
                stamps.setdefault(m.topic, []).append(codecs.ns_from_stamp(msg.header.stamp))
        else:
            stamps.setdefault(m.topic, []).append(codecs.ns_from_stamp(msg.header.stamp))
    for name in want_topics:
        got = stamps.get(name, [])
        assert len(got) == steps and set(got) == every, (
            f"{name}: recorded {len(got)} messages, {len(set(got))} stamps; published {steps}")
    with open(bag.file, "rb") as fh:  # finalized: summary with statistics
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == bag.message_count


def test_recorded_run_equals_the_core(recorded: tuple[Bag, Scenario]) -> None:
    bag, scn = recorded
    run = load_run(bag)
    assert run.scenario is not None and run.scenario.to_dict() == scn.to_dict()
    got, want = run.record(), run_policy(scn, "binary")
    assert [e["mode"] for e in got["events"]] == [e["mode"] for e in want["events"]] == [
        "averse"]
    np.testing.assert_allclose([e["t"] for e in got["events"]],
                               [e["t"] for e in want["events"]], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["mass"]["m"], want["mass"]["m"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["l2_error"]["e"], want["l2_error"]["e"], rtol=0, atol=1e-9)


def test_recorder_stopped_by_sigint_leaves_a_finalized_bag(tmp_path: Path, domain_id: int,
                                                           launcher: Launcher,
                                                           probe: Probe) -> None:
    exe = INSTALL / "hazard_bag" / "lib" / "hazard_bag" / "recorder"
    rec = launcher.start("recorder", [str(exe), "--ros-args", *p("output", tmp_path / "b"),
                                      "-p", "topics:=[/probe/value]"], ros_env(domain_id))
    pub = probe.publisher("/probe/value", Vector3Stamped, WIDE)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, what="the recorder's match",
                     procs=[rec])
    for k in range(50):
        pub.publish(codecs.encode_l2(k * 1000, float(k), 0.0, 0.0))
    rec.interrupt()  # Ctrl-C right after publishing: the drain must still take all 50
    assert rec.wait(40) == 0, rec.output()[-2000:]
    bag = open_bag(tmp_path / "b")
    assert bag.damage is None and bag.topics["/probe/value"].count == 50
    assert [msg.vector.x for _, msg in bag.decoded()] == [float(k) for k in range(50)]
    meta = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["message_count"] == 50


def test_recorder_rejects_bad_parameters(tmp_path: Path, domain_id: int,
                                         launcher: Launcher) -> None:
    exe = str(INSTALL / "hazard_bag" / "lib" / "hazard_bag" / "recorder")
    (tmp_path / "exists").mkdir()
    cases = {
        "parameter 'output' is required": [],
        "parameter 'compression' = 'gzip': allowed none, zstd, lz4":
            [*p("output", tmp_path / "a"), *p("compression", "gzip")],
        "already exists": [*p("output", tmp_path / "exists")],
        "parameter 'scenario'": [*p("output", tmp_path / "c"), *p("scenario", "/no/such.yaml")],
    }
    for text, params in cases.items():
        proc = launcher.start("recorder", [exe, "--ros-args", *params], ros_env(domain_id))
        assert proc.wait(30) == 2
        err = proc.stderr().strip().splitlines()
        assert len(err) == 1 and text in err[0] and "Traceback" not in proc.stderr(), err


# ---------------------------------------------------------------------------------------------
# Player: replays into fresh nodes
# ---------------------------------------------------------------------------------------------


def _play(launcher: Launcher, domain: int, bag: Path, args: Sequence[str]) -> NodeProcess:
    return launcher.start("player", [hazard_executable(), "bag", "play", str(bag), *args,
                                     "--domain-id", str(domain)], ros_env(domain))


def _replay(bag: Bag, tmp: Path, domain: int, launcher: Launcher, probe: Probe,
            nodes: Sequence[str], listen: dict[str, type]) -> dict[str, Any]:
    """Start ``nodes`` with the bag's scenario, play the plant's topics into them, and
    return what the probe heard on ``listen`` once every stamp of the run is in."""
    scn = bag_scenario(bag)
    assert scn is not None
    path = _scenario_file(bag, tmp)
    procs = [launcher.node(n, domain, [*p("scenario", path), *p("use_sim_time", True)])
             for n in nodes]
    recs = {t: probe.record(t, cls, qos.for_topic(t) if t.endswith('/cmd_vel') else WIDE)
            for t, cls in listen.items()}  # cmd_vel is volatile: no transient-local reader
    probe.wait_matched(list(listen), procs)  # else the first cycles may pass it by
    if "guidance" in nodes:  # and the guidance must hear the observer from its first field
        want = 1 + (Topics.OBSERVER_ERROR in listen)  # the guidance (and the probe)
        probe.spin_until(lambda: probe.node.count_subscribers(Topics.OBSERVER_ERROR) >= want
                         and probe.node.count_publishers(Topics.OBSERVER_ERROR) >= 1, 60,
                         "the guidance's match with the observer", procs)
    names = [s.name for s in scn.sensors]
    played = [Topics.PLANT_FIELD, *[Topics.measurement(n) for n in names]]
    waits = ["1", *[f"{Topics.measurement(n)}={len(nodes)}" for n in names]]
    # A quarter of the recorded pace: the lockstep recording runs at 2-3 ms a step, so played
    # at its own pace the replayed nodes answer in a burst, and the probe, once it trails the
    # observer's writer by more than its KEEP_LAST 100 history (qos.FIELDS), loses samples (a
    # fresh-clone run heard 156 of 161 error fields)
    player = _play(launcher, domain, bag.file, ["--topics", *played, "--rate", "0.25",
                                                "--wait-for-subscribers", *waits])
    n = scn.time.steps + 1
    probe.spin_until(lambda: all(len(r.stamps) >= n for r in recs.values()), 90,
                     "the replayed run's outputs", procs, probe.stamp_summary)
    assert player.wait(30) == 0, player.output()[-2000:]
    return recs


def test_replay_into_a_fresh_observer_reproduces_the_error_field(
        recorded: tuple[Bag, Scenario], tmp_path: Path, domain_id: int, launcher: Launcher,
        probe: Probe) -> None:
    bag, _ = recorded
    recs = _replay(bag, tmp_path, domain_id, launcher, probe, ["observer"],
                   {Topics.OBSERVER_ERROR: PointCloud2})
    want = _recorded_errors(bag)
    got = {codecs.ns_from_stamp(m.header.stamp): codecs.decode_field(m).values
           for m in recs[Topics.OBSERVER_ERROR].messages}
    assert set(got) == set(want)
    worst = max(float(np.max(np.abs(got[k] - want[k]))) for k in want)
    assert worst <= 1e-9, f"replayed error field differs by {worst:g}"


def test_replay_into_observer_and_guidance_recomputes_the_commands(
        recorded: tuple[Bag, Scenario], tmp_path: Path, domain_id: int, launcher: Launcher,
        probe: Probe) -> None:
    bag, scn = recorded
    sensor = scn.sensors[0].name
    recs = _replay(bag, tmp_path, domain_id, launcher, probe, ["observer", "guidance"],
                   {Topics.cmd_vel(sensor): TwistStamped})
    want = _recorded_commands(bag, sensor)
    got: dict[int, tuple[float, float]] = {}
    for m in recs[Topics.cmd_vel(sensor)].messages:
        c = codecs.decode_cmd_vel(m)
        got.setdefault(c.stamp_ns, (c.vx, c.vy))
    assert set(got) == set(want)
    assert any(v != (0.0, 0.0) for v in want.values())
    worst = max(abs(a - b) for k in want for a, b in zip(got[k], want[k], strict=True))
    assert worst <= 1e-9, f"replayed commands differ by {worst:g}"


def test_player_options(domain_id: int, launcher: Launcher, probe: Probe) -> None:
    bag = open_bag(REFERENCE)
    l2 = probe.record(Topics.OBSERVER_L2_ERROR, Vector3Stamped, WIDE)
    clock = probe.record(Topics.CLOCK, Clock, CLOCK_QOS)
    field = probe.record(Topics.PLANT_FIELD, PointCloud2, WIDE)
    arrival: list[float] = []
    sub_cb = l2.subscription.callback
    l2.subscription.callback = lambda m: (arrival.append(time.monotonic()), sub_cb(m))
    msgs = list(bag.messages([Topics.OBSERVER_L2_ERROR]))
    offset = 0.2  # s into the bag
    t0 = next(iter(bag.messages())).log_time_ns + int(offset * 1e9)
    expected = [m for m in msgs if m.log_time_ns >= t0]
    rate = 0.25
    player = _play(launcher, domain_id, REFERENCE, [
        "--topics", Topics.OBSERVER_L2_ERROR, "--rate", str(rate), "--start-offset",
        str(offset), "--wait-for-subscribers", "1"])
    probe.spin_until(lambda: not player.running() and len(l2.messages) >= len(expected), 60,
                     "the player to finish", status=probe.stamp_summary)
    assert player.popen.returncode == 0, player.output()[-2000:]
    # --topics: only the chosen topic and /clock; --start-offset: from 0.2 s on
    assert len(field.messages) == 0 and len(clock.messages) > 0
    got_stamps = [codecs.ns_from_stamp(m.header.stamp) for m in l2.messages]
    want_stamps = [codecs.ns_from_stamp(deserialize_message(m.data, Vector3Stamped).header.stamp)
                   for m in expected]
    assert got_stamps == want_stamps
    # --rate: the recorded spacing stretched by 1 / rate
    span_rec = (expected[-1].log_time_ns - expected[0].log_time_ns) / 1e9
    span_got = arrival[-1] - arrival[0]
    assert span_got == pytest.approx(span_rec / rate, rel=0.15), (span_got, span_rec)
    # --loop: plays again until Ctrl-C, which ends it cleanly
    l2.messages.clear()
    looping = _play(launcher, domain_id, REFERENCE, [
        "--topics", Topics.OBSERVER_L2_ERROR, "--rate", "10", "--loop"])
    probe.spin_until(lambda: len(l2.messages) > 2 * len(msgs), 60, "two loops",
                     [looping], probe.stamp_summary)
    looping.interrupt()
    assert looping.wait(20) == 0


# ---------------------------------------------------------------------------------------------
# The committed reference bag
# ---------------------------------------------------------------------------------------------


def test_reference_bag_is_reproduced_by_the_core_exactly() -> None:
    bag = open_bag(REFERENCE)
    assert bag.damage is None and bag.is_ours
    scn = bag_scenario(bag)
    assert scn is not None
    trace = CoreTrace()
    simulate(scn, [trace])
    dt = codecs.ns_from_seconds(scn.time.dt)
    errors = _recorded_errors(bag)
    assert sorted(errors) == [k * dt for k in range(scn.time.steps + 1)]
    for stamp, values in errors.items():
        np.testing.assert_array_equal(values, trace.error[stamp // dt], err_msg=f"t={stamp}")
    sensor = scn.sensors[0].name
    for stamp, cmd in _recorded_commands(bag, sensor).items():
        assert cmd == tuple(trace.commands[stamp // dt][0]), f"command at t={stamp}"
    run = load_run(bag)
    assert [e["mode"] for e in run.sensors[sensor].events] == ["neutral"]


def test_reference_bag_replay_reproduces_it_exactly(tmp_path: Path, domain_id: int,
                                                    launcher: Launcher, probe: Probe) -> None:
    src = tmp_path / "reference"
    shutil.copytree(REFERENCE, src)
    bag = open_bag(src)
    scn = bag_scenario(bag)
    assert scn is not None
    sensor = scn.sensors[0].name
    recs = _replay(bag, tmp_path, domain_id, launcher, probe, ["observer", "guidance"],
                   {Topics.OBSERVER_ERROR: PointCloud2, Topics.cmd_vel(sensor): TwistStamped})
    want_err, want_cmd = _recorded_errors(bag), _recorded_commands(bag, sensor)
    got_err = {codecs.ns_from_stamp(m.header.stamp): codecs.decode_field(m).values
               for m in recs[Topics.OBSERVER_ERROR].messages}
    assert set(got_err) == set(want_err)
    for k, v in want_err.items():
        np.testing.assert_array_equal(got_err[k], v)
    got_cmd = {}
    for m in recs[Topics.cmd_vel(sensor)].messages:
        c = codecs.decode_cmd_vel(m)
        got_cmd.setdefault(c.stamp_ns, (c.vx, c.vy))
    assert got_cmd == want_cmd
