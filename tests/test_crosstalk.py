"""Cross-talk and forgery on one ROS domain (issue 11): a run ends in a clear error or in its
undisturbed result, never in a wrong result with exit 0.

The rules themselves are tested without ROS: who may publish what (hazard_msgs_py.peers),
the look-ahead of a stamp, the flood gate, the node status that reports a foreign publisher,
and the monitor's own integration of the mass against the core. The graph tests start
``hazard run`` on an explicit domain with ``--partition none`` (so the run shares the default
partition with the intruder: the partition, another defence, would otherwise keep it out) next
to a leftover graph, a forger of commands or of /diagnostics, and a flood of readings from a
process of its own (``tests/bad_publisher.py --forge``).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hazard_core.scenario import load_scenario
from hazard_core.simulation import simulate
from hazard_msgs_py import peers
from hazard_msgs_py.names import Topics
from hazard_msgs_py.peers import Endpoint, PeerCheck, Rule, check_topic
from hazard_msgs_py.validate import (
    LOCKSTEP_STEPS_AHEAD,
    MAX_STEPS_AHEAD,
    FloodGate,
    Reasons,
    stamp_problem,
    window_after,
)

HERE = Path(__file__).resolve().parent
GID_A = "01" * 12 + "00" * 8
GID_B = "02" * 12 + "00" * 8
GID_C = "03" * 12 + "00" * 8


def ep(node: str, gid: str = GID_A, ns: str = "/") -> Endpoint:
    return Endpoint(node, ns, gid)


# ---------------------------------------------------------------------------------------------
# Who may publish what
# ---------------------------------------------------------------------------------------------


def test_the_graph_table_names_one_publisher_per_topic_and_three_on_diagnostics() -> None:
    table = peers.graph_publishers(["s1", "s2"])
    assert set(table) == set(Topics.graph(["s1", "s2"], variance=True))
    assert table[Topics.cmd_vel("s2")] == ("guidance",)
    assert table[Topics.measurement("s1")] == ("plant",)
    assert table[Topics.OBSERVER_ERROR] == ("observer",)
    assert table[Topics.DIAGNOSTICS] == ("plant", "observer", "guidance")


def test_each_node_checks_exactly_its_inputs() -> None:
    def topics(node: str, sim_time: bool = True) -> set[str]:
        return {r.topic for r in peers.inputs(node, ["s1", "s2"], sim_time)}

    assert topics("plant") == {"/s1/cmd_vel", "/s2/cmd_vel"}
    assert topics("observer") == {"/s1/measurement", "/s2/measurement", "/plant/field",
                                  "/clock"}
    assert topics("observer", sim_time=False) == {"/s1/measurement", "/s2/measurement",
                                                  "/plant/field"}
    assert topics("guidance") == {"/s1/measurement", "/s2/measurement", "/observer/error",
                                  "/clock"}
    assert topics("monitor") == set(Topics.graph(["s1", "s2"], variance=True))
    assert all(r.stand_in == "player" for r in peers.inputs("observer", ["s1"]))
    assert all(r.stand_in is None for r in peers.inputs("monitor", ["s1"]))
    with pytest.raises(ValueError, match="unknown node 'recorder'"):
        peers.inputs("recorder", ["s1"])


PLANT_RULE = Rule("/s1/measurement", ("plant",), "player")


@pytest.mark.parametrize("endpoints", [
    [ep("plant")],                                  # the graph
    [ep("player")],                                 # a replay into a fresh observer
    [],                                             # nobody yet
    [ep("plant"), ep("_NODE_NAME_UNKNOWN_", GID_B)],  # another partition, or not yet named
])
def test_the_expected_publisher_or_the_player_alone_is_no_problem(
        endpoints: list[Endpoint]) -> None:
    problems, _ = check_topic(PLANT_RULE, endpoints)
    assert problems == []


def test_a_foreign_publisher_is_named_with_its_gid() -> None:
    problems, _ = check_topic(PLANT_RULE, [ep("plant"), ep("bad_publisher", GID_B)])
    assert [(p.kind, p.endpoint.node) for p in problems] == [("foreign", "bad_publisher")]
    assert str(problems[0]) == (f"/s1/measurement: publisher of foreign node '/bad_publisher' "
                                f"(gid {GID_B[:32]}); only 'plant' may publish it")


def test_a_second_plant_is_a_problem_told_apart_by_gid() -> None:
    problems, _ = check_topic(PLANT_RULE, [ep("plant", GID_B), ep("plant", GID_A)])
    assert [(p.kind, p.endpoint.gid) for p in problems] == [("second", GID_B)]
    assert str(problems[0]) == (f"/s1/measurement: 2 publishers of node '/plant' (gids "
                                f"{GID_A[:32]}, {GID_B[:32]}): a second graph (a leftover run?)"
                                " on this ROS domain")


def test_a_player_beside_a_live_plant_is_a_problem() -> None:
    problems, _ = check_topic(PLANT_RULE, [ep("player", GID_A), ep("plant", GID_B)])
    assert [(p.kind, p.endpoint.node) for p in problems] == [("second", "player")]
    assert "beside '/plant'" in str(problems[0])


def test_the_namespace_counts_and_unknown_nodes_are_counted_apart() -> None:
    problems, unknown = check_topic(PLANT_RULE, [ep("plant", ns="/robot2"),
                                                 ep("_NODE_NAME_UNKNOWN_", GID_B)], "/robot1")
    assert [(p.kind, p.endpoint.fqn) for p in problems] == [("foreign", "/robot2/plant")]
    assert unknown == 1


def test_diagnostics_take_one_publisher_from_each_node() -> None:
    rule = Rule(Topics.DIAGNOSTICS, ("plant", "observer", "guidance"))
    ok = [ep("plant", GID_A), ep("observer", GID_B), ep("guidance", GID_C)]
    assert check_topic(rule, ok)[0] == []
    bad, _ = check_topic(rule, [*ok, ep("guidance", "04" * 12 + "00" * 8)])
    assert [(p.kind, p.endpoint.node) for p in bad] == [("second", "guidance")]
    forged, _ = check_topic(rule, [*ok, ep("player", "05" * 16)])
    assert [p.kind for p in forged] == ["foreign"]  # no stand-in for the monitor's inputs


def test_a_peer_check_reports_each_problem_once_and_keeps_the_current_ones() -> None:
    graph: dict[str, list[Endpoint]] = {"/s1/cmd_vel": [ep("guidance")]}
    check = PeerCheck(peers.inputs("plant", ["s1"]))
    assert check.poll(lambda t: graph.get(t, [])) == []
    graph["/s1/cmd_vel"].append(ep("forger", GID_B))
    first = check.poll(lambda t: graph.get(t, []))
    assert [p.endpoint.node for p in first] == ["forger"]
    assert check.poll(lambda t: graph.get(t, [])) == []  # reported already ...
    assert [p.endpoint.node for p in check.current] == ["forger"]  # ... and still there
    graph["/s1/cmd_vel"].pop()
    check.poll(lambda t: graph.get(t, []))
    assert check.current == []


def test_a_node_status_with_a_foreign_publisher_is_an_error_naming_it() -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    from hazard_msgs_py.node_status import (
        decode_node_peers,
        decode_node_status,
        encode_node_status,
    )

    line = "/s1/cmd_vel: publisher of foreign node '/forger' (gid 02); only 'guidance' may"
    msg = encode_node_status("plant", {Reasons.STALE: 2}, 0, [line])
    status = msg.status[0]
    assert status.level == DiagnosticStatus.ERROR
    assert status.message.startswith(f"1 unexpected publisher(s): {line}")
    assert decode_node_peers(msg) == {"plant": [line]}
    assert decode_node_status(msg)["plant"][Reasons.STALE] == 2  # the counts are unchanged
    clean = encode_node_status("plant", {}, 0)
    assert clean.status[0].level == DiagnosticStatus.OK and decode_node_peers(clean) == {
        "plant": []}


# ---------------------------------------------------------------------------------------------
# Look-ahead and flood
# ---------------------------------------------------------------------------------------------


def test_in_lockstep_a_stamp_more_than_two_steps_ahead_is_future() -> None:
    dt = 10_000_000
    assert (LOCKSTEP_STEPS_AHEAD, MAX_STEPS_AHEAD) == (2, 100)  # hazard run's lockstep, default
    window = window_after(5 * dt, dt, max_ahead=LOCKSTEP_STEPS_AHEAD)
    assert stamp_problem(6 * dt, dt, window) is None
    assert stamp_problem(7 * dt, dt, window) is None  # a restarted guidance's catch-up
    for k in (8, 50, 105):  # readings stamped up to 100 steps ahead were taken first
        got = stamp_problem(k * dt, dt, window)
        assert got is not None and got.reason == Reasons.FUTURE, k
    # a node behind the sim clock (realtime) may take up to 2 steps after the clock
    assert stamp_problem(42 * dt, dt, window_after(5 * dt, dt, 40 * dt, 2)) is None
    assert stamp_problem(105 * dt, dt, window_after(5 * dt, dt)) is None  # realtime, replay


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_the_flood_gate_passes_a_burst_then_per_step_and_per_second() -> None:
    clock = FakeClock()
    gate = FloodGate(burst=5, per_step=2, per_s=10.0, clock=clock)
    assert [gate.admit("/a") for _ in range(5)] == [None] * 5
    flood = gate.admit("/a")
    assert flood is not None and flood.reason == Reasons.FLOOD
    assert gate.admit("/b") is None  # per topic
    gate.reached(1)
    assert [gate.admit("/a") is None for _ in range(3)] == [True, True, False]
    gate.reached(1)  # the same step again: nothing
    assert gate.admit("/a") is not None
    clock.t = 0.1  # 10 per s: one more
    assert [gate.admit("/a") is None for _ in range(2)] == [True, False]
    clock.t = 100.0
    assert sum(gate.admit("/a") is None for _ in range(10)) == 5  # never more than the burst


def test_the_intake_counts_a_flood_before_decoding() -> None:
    from hazard_msgs_py.sync import StampSync
    from hazard_msgs_py.validate import SyncIntake

    rejected: list[str] = []
    decoded: list[int] = []
    sync: StampSync[Any] = StampSync(["a"])
    now = [0]
    intake = SyncIntake(sync, 10, lambda: now[0], lambda t, r: rejected.append(r.reason),
                        FloodGate(burst=3, per_step=1, per_s=0.0, clock=FakeClock()),
                        max_ahead=LOCKSTEP_STEPS_AHEAD)

    class Msg:
        def __init__(self, stamp_ns: int) -> None:
            self.stamp_ns = stamp_ns

    def check(w: Any) -> Any:
        decoded.append(1)
        return Msg(0)

    for _ in range(5):
        intake.offer("/a", "a", check)
    assert rejected == [Reasons.FLOOD, Reasons.FLOOD]
    assert len(decoded) == 3  # a flood is dropped before its check (decoding) runs
    now[0] = 20  # the sim clock moved on by two steps (realtime): two more tokens
    for _ in range(3):
        intake.offer("/a", "a", check)
    assert rejected == [Reasons.FLOOD] * 3 and len(decoded) == 5


# ---------------------------------------------------------------------------------------------
# The monitor's own mass
# ---------------------------------------------------------------------------------------------


class Readings:
    """Recorder of the in-process run: every step's readings and reported masses."""

    def __init__(self) -> None:
        self.values: list[list[float]] = []
        self.mass: list[list[float]] = []

    def record(self, meas: Any, obs: Any, guid: Any) -> None:
        self.values.append([float(v) for v in meas.values])
        self.mass.append([h.mass for h in guid.health])


def _core_run() -> tuple[Any, Readings]:
    from bad_publisher import reliability_scenario

    scn = reliability_scenario(1.0)  # sensor_1 dies at 0.41 s: NaN readings after
    rec = Readings()
    simulate(scn, [rec])
    return scn, rec


def test_the_mass_audit_agrees_with_the_core_and_finds_a_forged_mass() -> None:
    from hazard_bringup.monitor import MassAudit

    scn, rec = _core_run()
    names = [s.name for s in scn.sensors]
    readings = np.asarray(rec.values, float)
    audit = MassAudit(scn)
    for k in range(scn.time.steps + 1):
        for i, n in enumerate(names):
            assert audit.reading(n, k, float(readings[k][i])) is None
        assert audit.report(k, [float(m) for m in rec.mass[k]]) is None, k
    assert audit.checked == scn.time.steps + 1
    assert any(math.isnan(v) for v in readings[-1]), "sensor_1 never died: a vacuous test"
    forged = MassAudit(scn)
    for i, n in enumerate(names):
        forged.reading(n, 0, float(readings[0][i]))
        forged.reading(n, 1, float(readings[1][i]))
    assert forged.report(0, [0.0, 0.0]) is None
    what = forged.report(1, [0.0, 0.0])
    assert forged.report(1, [0.0, 0.0]) is None  # a repeat: the monitor compares those
    assert what is not None and what.startswith("the guidance reports mass 0.0 for sensor_0 "
                                                "at t = 0.01 s, but its readings integrate to")
    assert forged.reading(names[0], 1, 0.123) == (
        f"two different readings of sensor_0 for step 1 ({float(readings[1][0])!r} and 0.123)")


def test_the_mass_audit_bridges_a_step_the_guidance_skipped() -> None:
    from hazard_bringup.monitor import MassAudit

    scn, _ = _core_run()
    names = [s.name for s in scn.sensors]
    z = {0: 0.5, 1: 7.0, 2: 1.5}  # the skipped step's reading must not count
    dt = scn.time.dt
    bridged = (z[0] + z[2]) / 2 * 2 * dt  # the guidance's trapezoid across the gap

    def audit(mass: float) -> str | None:
        a = MassAudit(scn)
        for k, v in z.items():
            for n in names:
                assert a.reading(n, k, v) is None
        assert a.report(0, [0.0, 0.0]) is None
        return a.report(2, [mass, mass])

    assert audit(bridged) is None
    assert audit(bridged + 1e-6) is not None


# ---------------------------------------------------------------------------------------------
# The graph: hazard run beside intruders on its domain
# ---------------------------------------------------------------------------------------------

graph = pytest.mark.ros
DURATION = "1.0"


def _hazard_run(launcher: Any, domain: int, extra: Sequence[str] = (),
                timeout: float = 150.0) -> tuple[int, str, str]:
    from graph_helpers import hazard_executable, ros_env

    proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--policy", "binary",
                                     "--duration", DURATION, "--json", "--domain-id",
                                     str(domain), "--partition", "none", *extra],
                          ros_env(domain))
    code = proc.wait(timeout)
    return code, proc.stdout(), proc.stderr()


def _forger(launcher: Any, domain: int, what: str, rate: float = 20.0,
            name: str = "forger") -> Any:
    from graph_helpers import ros_env

    proc = launcher.start(name, [sys.executable, str(HERE / "bad_publisher.py"), "paper",
                                 "--forge", what, "--rate", str(rate), "--name", name],
                          ros_env(domain))
    proc.wait_for_output(f"forging {what}")
    return proc


def _assert_failed_naming(code: int, out: str, err: str, *texts: str) -> None:
    assert code == 1, f"exit {code}; stdout {out[-500:]!r}; stderr {err[-2000:]}"
    assert out == "", f"a failed run printed a result: {out[:500]}"
    assert "Traceback" not in err, err[-3000:]
    assert "hazard run: error:" in err, err[-2000:]
    for text in texts:
        assert text in err, f"{text!r} not in: {err[-2000:]}"


def _undisturbed(out: str) -> None:
    from hazard_core.study import run_policy

    got = json.loads(out)["runs"]["binary"]
    want = run_policy(load_scenario("paper").with_overrides(
        {"time.t_end": float(DURATION)}), "binary")
    np.testing.assert_allclose(got["mass"]["m"], want["mass"]["m"], rtol=0, atol=1e-9)
    assert [e["mode"] for e in got["events"]] == [e["mode"] for e in want["events"]]


@graph
def test_a_leftover_graph_on_the_domain_fails_the_run(domain_id: int, launcher: Any) -> None:
    from graph_helpers import p

    # What a killed `hazard run` leaves: a whole graph, done with its own run, still there.
    left = launcher.graph(domain_id, [*p("scenario", "paper"), *p("time.t_end", 0.2)],
                          observer=p("use_sim_time", True), guidance=p("use_sim_time", True))
    left["plant"].wait_for_output("plant: reached t_end")
    code, out, err = _hazard_run(launcher, domain_id)
    if code == 0:  # the run ended before discovery named the leftover's endpoints: then
        _undisturbed(out)  # nothing of it may have reached the result (the rule)
    elif "unexpected publisher" in err:
        _assert_failed_naming(code, out, err, "publishers of node '/")
    else:  # the leftover's nodes answer (or swallow) hazard run's lifecycle requests before
        # discovery names their publishers: a clear error, no result, either way
        _assert_failed_naming(code, out, err)


@graph
def test_a_forged_cmd_vel_for_the_current_step_fails_the_run_naming_the_forger(
        domain_id: int, launcher: Any) -> None:
    forger = _forger(launcher, domain_id, "cmd_vel", rate=200.0)
    code, out, err = _hazard_run(launcher, domain_id)
    assert forger.running()
    if code == 0:  # discovery (slow on a loaded machine: a fresh-clone CI run) never connected
        _undisturbed(out)  # the forger during the run: then none of its commands got in either
    else:
        _assert_failed_naming(code, out, err, "foreign node '/forger'")


@graph
def test_a_forged_diagnostics_stream_fails_the_run(domain_id: int, launcher: Any) -> None:
    _forger(launcher, domain_id, "diagnostics", rate=5.0, name="guidance_health")
    code, out, err = _hazard_run(launcher, domain_id)
    if code == 0:  # discovery (slow on a loaded machine) never showed the forger: then none
        _undisturbed(out)  # of its records may have reached the result either
    else:
        _assert_failed_naming(code, out, err, "/diagnostics", "'/guidance_health'")


@graph
@pytest.mark.parametrize("rate", [1000.0, 10000.0])
def test_a_flood_of_readings_ends_in_a_clear_error_or_the_undisturbed_result(
        domain_id: int, launcher: Any, rate: float) -> None:
    flood = _forger(launcher, domain_id, "measurement", rate=rate, name="flooder")
    code, out, err = _hazard_run(launcher, domain_id, ["--stall-timeout", "20"])
    assert flood.running(), flood.output()[-2000:]
    if code == 0:
        _undisturbed(out)
    else:
        # the flooder is named once discovered; a forged reading seen before that is caught
        # by the monitor as a second, different reading of one step: a clear error either way
        _assert_failed_naming(code, out, err)
        assert "'/flooder'" in err or "the run contradicts itself" in err, err[-2000:]


@graph
def test_the_undisturbed_run_passes_its_own_checks(domain_id: int, launcher: Any) -> None:
    """The control: the same run without an intruder gives the core's result, exit 0."""
    code, out, err = _hazard_run(launcher, domain_id)
    assert code == 0, err[-3000:]
    assert "unexpected publisher" not in err
    _undisturbed(out)
