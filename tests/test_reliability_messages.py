"""Bad messages into a running lockstep graph change nothing and are counted (issue 5).

A separate process (``tests/bad_publisher.py``) publishes every kind of bad message it knows
(:data:`bad_publisher.KINDS`: non-finite numbers, wrong sizes and grids, unknown frames and
sensors, stamps off the grid, stale or far ahead, positions outside the domain, readings from
a dead sensor) on the plant's, observer's and guidance's input topics: once before the run
starts and once in the middle of it. The run must equal the in-process core run bit for bit
(per step: every sensor's mass and mode, the events, the L2 error, the trajectory), every node
must keep running, and each node's status on /diagnostics must count exactly the rejections
the kinds call for, with a warning naming the topic and the reason.

The bad publisher is also a foreign publisher on every topic it uses (hazard_msgs_py.peers).
The nodes run with the default ``peer_check`` ``warn``, so each reports it (an error status
on /diagnostics and an error line naming the topic and ``/bad_publisher``) and keeps going;
that is what lets the rejection counts be checked here. In ``hazard run`` (``peer_check``
``fail``) the same publisher stops the run: tests/test_crosstalk.py.

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_reliability_messages.py
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from bad_publisher import KINDS, Context, reliability_scenario
from graph_helpers import Launcher, NodeProcess, Probe, by_stamp, p, ros_env
from hazard_core.observer import Observer
from hazard_core.plant import Plant
from hazard_core.scenario import Scenario, load_scenario
from hazard_core.simulation import TrajectoryRecorder, simulate
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.names import Topics
from hazard_msgs_py.node_status import decode_node_peers, decode_node_status
from hazard_msgs_py.validate import Reasons

pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings(r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning"),
]

HERE = Path(__file__).resolve().parent
T_END = 2.0


def _write(path: Path, scn: Scenario) -> Path:
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    return path


def _latest_counts(messages: list[DiagnosticArray]) -> dict[str, dict[str, int]]:
    """Each node's last published rejection counts (reasons with a zero count left out)."""
    out: dict[str, dict[str, int]] = {}
    for msg in messages:
        for node, counts in decode_node_status(msg).items():
            out[node] = {r: n for r, n in counts.items() if n}
    return out


def test_bad_messages_change_nothing_and_are_counted(domain_id: int, launcher: Launcher,
                                                     probe: Probe, tmp_path: Path) -> None:
    scn = reliability_scenario(T_END)
    path = _write(tmp_path / "reliability.yaml", scn)
    names = [s.name for s in scn.sensors]
    diag = probe.record(Topics.DIAGNOSTICS, DiagnosticArray, qos.DIAGNOSTICS)
    l2 = probe.record(Topics.OBSERVER_L2_ERROR, Vector3Stamped, qos.STREAM)
    odom = probe.record(Topics.odom(names[0]), Odometry, qos.LOCKSTEP)
    probe.record(Topics.CLOCK, Clock, qos.CLOCK)
    common = [*p("scenario", str(path)), *p("use_sim_time", True)]
    procs: dict[str, NodeProcess] = {n: launcher.node(n, domain_id, common)
                                     for n in ("observer", "guidance")}
    probe.wait_matched([Topics.DIAGNOSTICS, Topics.OBSERVER_L2_ERROR], procs=procs.values())
    bad = launcher.start("bad_publisher", [
        sys.executable, str(HERE / "bad_publisher.py"), str(path), "--kinds", ",".join(KINDS),
        "--dead", names[1], "--mid-run-after", "0.2"], ros_env(domain_id))
    # The plant starts once the observer, the guidance, this probe and the bad publisher
    # listen to /clock; the publisher subscribes only after its first round of bad messages.
    procs["plant"] = launcher.node("plant", domain_id,
                                   [*p("scenario", str(path)), *p("min_clock_subscribers", 4)])
    steps = scn.time.steps
    dt_ns = codecs.ns_from_seconds(scn.time.dt)
    want = {k * dt_ns for k in range(steps + 1)}

    def sensor_stamps() -> set[int]:
        return {codecs.ns_from_stamp(m.header.stamp) for m in diag.messages
                if len(m.status) == len(names) and codecs.decode_diagnostics(m)}

    probe.spin_until(lambda: not bad.running(), what="the bad publisher to finish",
                     procs=procs.values(), status=probe.stamp_summary)
    assert bad.popen.returncode == 0, bad.output()[-3000:]
    probe.spin_until(lambda: sensor_stamps() >= want and l2.stamps >= want
                     and odom.stamps >= want, what=f"health, L2 error and odometry of all "
                     f"{len(want)} steps", procs=procs.values(), status=probe.stamp_summary)

    # What was sent, and what each node must have counted.
    sent = [line.split() for line in bad.stdout().splitlines() if line.startswith("published")]
    assert {kind for _, _, kind in sent} == set(KINDS), bad.stdout()
    mid_run = [int(line.split()[2]) for line in bad.stdout().splitlines()
               if line.startswith("done run")]
    assert mid_run and mid_run[0] < steps * dt_ns, (
        f"the second round went out at {mid_run} ns, not during the run (t_end {T_END} s): "
        "the test would not disturb a running cycle")
    expected: dict[str, Counter[str]] = {"plant": Counter(), "observer": Counter(),
                                         "guidance": Counter()}
    for _, _, kind in sent:
        for node, reason in KINDS[kind].rejected_by.items():
            expected[node][reason] += 1
    want_counts = {node: dict(c) for node, c in expected.items()}
    probe.spin_until(lambda: _latest_counts(diag.messages) == want_counts, timeout=10.0,
                     what="every node's rejection counts on /diagnostics", procs=procs.values(),
                     status=lambda: f"counted {_latest_counts(diag.messages)}, "
                                    f"expected {want_counts}")

    # The run is the in-process core run, bit for bit.
    rec = TrajectoryRecorder(every=1)
    core = simulate(scn, [rec])
    health = {s: h for s, h in by_stamp(
        [m for m in diag.messages if codecs.decode_diagnostics(m)],
        codecs.decode_diagnostics).items()}
    stamps = sorted(want)
    np.testing.assert_array_equal([[h.mass for h in health[s]] for s in stamps], rec.mass,
                                  err_msg="masses per step")
    assert [[h.mode for h in health[s]] for s in stamps] == rec.modes
    for i, name in enumerate(names):
        got_events = [e for s in stamps for e in health[s][i].events]
        want_events = [(e.t, e.mode.value, e.m) for e in core.events[name]]
        assert want_events, f"no {name} events in the core run: a vacuous comparison"
        assert got_events == want_events, f"{name} events"
    l2_by = by_stamp(l2.messages, codecs.decode_l2)
    np.testing.assert_array_equal([l2_by[s].error for s in stamps], rec.l2_error,
                                  err_msg="L2 error per step")
    pos = by_stamp(odom.messages, codecs.decode_odom)
    np.testing.assert_array_equal([[pos[s].x, pos[s].y] for s in stamps],
                                  [p_[0] for p_ in rec.position], err_msg="sensor_0 trajectory")

    # Every node reported the bad publisher as a foreign publisher of each of its topics.
    ctx = Context(scn, 0, names[0], names[1])
    topics_of = {node: {KINDS[k].topic(ctx) for _, _, k in sent if node in KINDS[k].rejected_by}
                 for node in expected}

    def peer_lines() -> dict[str, set[str]]:
        out: dict[str, set[str]] = {}
        for msg in diag.messages:
            for node, lines in decode_node_peers(msg).items():
                out.setdefault(node, set()).update(lines)
        return out

    def reported() -> bool:
        got = peer_lines()
        return all(any(line.startswith(f"{t}: publisher of foreign node '/bad_publisher'")
                       for line in got.get(node, ())) for node, ts in topics_of.items()
                   for t in ts)

    probe.spin_until(reported, timeout=10.0, what="every node's report of the foreign publisher",
                     procs=procs.values(), status=lambda: f"reported {peer_lines()}")

    # Every node kept running, warned once per topic and reason, and never crashed.
    for node, proc in procs.items():
        assert proc.running(), f"{node} exited: {proc.output()[-2000:]}"
        out = proc.output()
        assert "Traceback" not in out, out[-3000:]
        for kind in {k for _, _, k in sent if node in KINDS[k].rejected_by}:
            line = (f"dropped a bad message on {KINDS[kind].topic(ctx)}: "
                    f"{KINDS[kind].rejected_by[node]}: ")
            assert line in out, f"{node} did not warn {line!r} for {kind}"
        for topic in topics_of[node]:
            line = f"unexpected publisher: {topic}: publisher of foreign node '/bad_publisher'"
            assert line in out, f"{node} did not log {line!r}"


# ---------------------------------------------------------------------------------------------
# Duplicates: the first message of a stamp wins (a bad second one cannot replace it)
# ---------------------------------------------------------------------------------------------


def test_observer_keeps_the_first_of_two_measurements_of_a_stamp(
        domain_id: int, launcher: Launcher, probe: Probe) -> None:
    scn = load_scenario("paper")
    sensor = scn.sensors[0].name
    meas_pub = probe.publisher(Topics.measurement(sensor), PointCloud2, qos.LOCKSTEP)
    field_pub = probe.publisher(Topics.PLANT_FIELD, PointCloud2, qos.FIELDS)
    error = probe.record(Topics.OBSERVER_ERROR, PointCloud2, qos.FIELDS)
    diag = probe.record(Topics.DIAGNOSTICS, DiagnosticArray, qos.DIAGNOSTICS)
    proc = launcher.node("observer", domain_id, p("scenario", "paper"))
    probe.spin_until(lambda: meas_pub.get_subscription_count() > 0
                     and field_pub.get_subscription_count() > 0
                     and error.subscription.get_publisher_count() > 0,
                     what="the observer's subscriptions and error publisher", procs=[proc])
    plant = Plant(scn)
    mesh = plant.disc.mesh
    ref = Observer(scn, plant.disc)
    dt_ns = codecs.ns_from_seconds(scn.time.dt)
    for k in range(2):
        meas = plant.measurements()
        x, y = (float(v) for v in meas.positions[0])
        want = ref.update(k, meas.positions, meas.values, plant.field())
        meas_pub.publish(codecs.encode_measurement(x, y, float(meas.values[0]), k * dt_ns))
        if k == 1:
            # The second measurement of step 1 comes while the first waits for the field
            # (one writer: in order). Step 1's reading enters its implicit injection, so a
            # replaced reading would show in error(1).
            meas_pub.publish(codecs.encode_measurement(x, y, 100.0, k * dt_ns))
            probe.spin_until(lambda: _latest_counts(diag.messages).get("observer") == {
                Reasons.DUPLICATE: 1}, what="the duplicate counted", procs=[proc],
                status=lambda: f"counted {_latest_counts(diag.messages)}")
        field_pub.publish(codecs.encode_field(mesh.x_nodes, mesh.y_nodes, plant.field(),
                                              k * dt_ns))
        plant.step(np.zeros((1, 2)))
    probe.spin_until(lambda: dt_ns in error.stamps, what="error(1)", procs=[proc])
    got = by_stamp(error.messages, codecs.decode_field)[dt_ns]
    assert want.error is not None
    np.testing.assert_array_equal(got.values, want.error)


def test_plant_keeps_the_first_of_two_commands_of_a_step(domain_id: int, launcher: Launcher,
                                                         probe: Probe, tmp_path: Path) -> None:
    scn = reliability_scenario(T_END)
    names = [s.name for s in scn.sensors]
    cmd_pubs = {n: probe.publisher(Topics.cmd_vel(n), TwistStamped, qos.LOCKSTEP)
                for n in names}
    probe.record(Topics.PLANT_FIELD, PointCloud2, qos.FIELDS)  # the plant's start gate
    odom = probe.record(Topics.odom(names[0]), Odometry, qos.LOCKSTEP)
    diag = probe.record(Topics.DIAGNOSTICS, DiagnosticArray, qos.DIAGNOSTICS)
    path = _write(tmp_path / "two_sensors.yaml", scn)
    proc = launcher.node("plant", domain_id, p("scenario", str(path)))
    probe.spin_until(lambda: 0 in odom.stamps, what="the plant's first odometry", procs=[proc])
    cmd_pubs[names[0]].publish(codecs.encode_cmd_vel(0.2, -0.1, 0))
    cmd_pubs[names[0]].publish(codecs.encode_cmd_vel(-0.3, 0.3, 0))  # the duplicate
    # only then the other sensor's command, which lets the plant step: sent together, it could
    # overtake the duplicate (another topic), which would then be stale, not a duplicate
    probe.spin_until(lambda: _latest_counts(diag.messages).get("plant") == {
        Reasons.DUPLICATE: 1}, what="the duplicate counted", procs=[proc],
        status=lambda: f"counted {_latest_counts(diag.messages)}")
    cmd_pubs[names[1]].publish(codecs.encode_cmd_vel(0.0, 0.0, 0))
    dt_ns = codecs.ns_from_seconds(scn.time.dt)
    probe.spin_until(lambda: dt_ns in odom.stamps and _latest_counts(diag.messages).get(
        "plant") == {Reasons.DUPLICATE: 1}, what="odometry of step 1 and one duplicate counted",
        procs=[proc], status=lambda: f"counted {_latest_counts(diag.messages)}")
    ref = Plant(scn)
    ref.step(np.array([[0.2, -0.1], [0.0, 0.0]]))
    got = by_stamp(odom.messages, codecs.decode_odom)[dt_ns]
    assert (got.x, got.y) == tuple(float(v) for v in ref.measurements().positions[0])
