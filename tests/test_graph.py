"""Integration tests of the three-process node graph (plant, observer, guidance).

Every test here starts real node processes on a ROS domain of its own (localhost discovery),
waits on conditions with deadlines (an rclpy executor spun in the test, or a polled process),
and stops what it started. The references are hazard_core's in-process runs: the lockstep graph
must reproduce them to 1e-9 (design.md section 2).

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_graph.py
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2, PointField

from graph_helpers import (
    TIMEOUT,
    Launcher,
    NodeProcess,
    Probe,
    by_stamp,
    find_processes,
    hazard_executable,
    next_domain_id,
    p,
    ros_env,
)
from hazard_core.galerkin import TensorMesh
from hazard_core.observer import Observer
from hazard_core.plant import Plant
from hazard_core.scenario import Scenario, load_scenario, scenario_from_dict
from hazard_core.simulation import TrajectoryRecorder, simulate
from hazard_core.study import run_policy
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.codecs import DIAGNOSTIC_PREFIX
from hazard_msgs_py.names import Frames, Topics

pytestmark = [
    pytest.mark.ros,
    # rosidl's parser imports lark, which imports the deprecated sre_parse (first message use).
    pytest.mark.filterwarnings(r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning"),
]

POLICIES = ("binary", "ternary")
TOL = 1e-9
MODES = ("sensitive", "neutral", "averse", "inoperative")


def _dt_ns(scn: Scenario) -> int:
    return codecs.ns_from_seconds(scn.time.dt)


def _all_stamps(scn: Scenario) -> set[int]:
    return {k * _dt_ns(scn) for k in range(scn.time.steps + 1)}


def _write_scenario(path: Path, scn: Scenario) -> Path:
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    return path


def _hazard_run(launcher: Launcher, domain: int, args: Sequence[str],
                timeout: float = 150.0) -> tuple[int, str, str]:
    """``hazard run <args> --domain-id <domain>``: (exit code, stdout, stderr)."""
    proc = launcher.start("hazard", [hazard_executable(), "run", *args,
                                     "--domain-id", str(domain)], ros_env(domain))
    code = proc.wait(timeout)
    return code, proc.stdout(), proc.stderr()


def _assert_close(got: Sequence[float], want: Sequence[float], what: str) -> None:
    assert len(got) == len(want), f"{what}: {len(got)} samples, core has {len(want)}"
    np.testing.assert_allclose(np.asarray(got, float), np.asarray(want, float), rtol=0,
                               atol=TOL, err_msg=what)


def _assert_events_equal(got: Sequence[Mapping[str, Any]], want: Sequence[Mapping[str, Any]],
                         what: str) -> None:
    assert [e["mode"] for e in got] == [e["mode"] for e in want], f"{what}: modes differ"
    _assert_close([e["t"] for e in got], [e["t"] for e in want], f"{what}: event times")
    _assert_close([e["m"] for e in got], [e["m"] for e in want], f"{what}: event masses")


def _assert_run_equal(got: Mapping[str, Any], want: Mapping[str, Any], what: str) -> None:
    _assert_events_equal(got["events"], want["events"], what)
    _assert_close(got["mass"]["t"], want["mass"]["t"], f"{what}: mass t")
    _assert_close(got["mass"]["m"], want["mass"]["m"], f"{what}: mass")
    _assert_close(got["l2_error"]["t"], want["l2_error"]["t"], f"{what}: l2_error t")
    _assert_close(got["l2_error"]["e"], want["l2_error"]["e"], f"{what}: l2_error")


# ---------------------------------------------------------------------------------------------
# 1. Lockstep paper scenario = the core
# ---------------------------------------------------------------------------------------------


def test_lockstep_paper_run_equals_the_core_run(domain_id: int, launcher: Launcher) -> None:
    code, out, err = _hazard_run(launcher, domain_id, ["paper", "--json"])
    assert code == 0, f"hazard run exited {code}:\n{err[-3000:]}"
    doc = json.loads(out)
    scn = load_scenario("paper")
    assert set(doc["runs"]) == set(POLICIES)
    for policy in POLICIES:
        want = run_policy(scn, policy)
        assert want["events"], f"the core's {policy} run has no events: a vacuous comparison"
        _assert_run_equal(doc["runs"][policy], want, f"paper {policy}")


# ---------------------------------------------------------------------------------------------
# 2. Field messages: shape, geometry, frames, error = field - estimate
# ---------------------------------------------------------------------------------------------


def test_field_messages_have_the_scenario_grid_and_frames(domain_id: int, launcher: Launcher,
                                                          probe: Probe) -> None:
    scn = load_scenario("paper").with_overrides({"time.t_end": 0.3})
    sensor = scn.sensors[0].name
    topics = {
        "field": (Topics.PLANT_FIELD, PointCloud2),
        "estimate": (Topics.OBSERVER_ESTIMATE, PointCloud2),
        "error": (Topics.OBSERVER_ERROR, PointCloud2),
        "meas": (Topics.measurement(sensor), PointCloud2),
        "odom": (Topics.odom(sensor), Odometry),
    }
    recs = {k: probe.record(t, typ, qos.LOCKSTEP) for k, (t, typ) in topics.items()}
    # The probe may be discovered after the first cycles went out; qos.LOCKSTEP is
    # TRANSIENT_LOCAL with depth 100, so every one of the 31 cycles must still reach it.
    procs = launcher.graph(domain_id, common=[*p("scenario", "paper"), *p("time.t_end", 0.3)])
    want = _all_stamps(scn)

    def complete() -> bool:
        return all(r.stamps >= want for r in recs.values())

    probe.spin_until(complete, what="31 stamps of every field/measurement/odom topic",
                     procs=procs.values(), status=probe.stamp_summary)

    nx, ny = scn.mesh.nx, scn.mesh.ny
    x_nodes = np.linspace(0.0, scn.domain.lx, nx + 1)
    y_nodes = np.linspace(0.0, scn.domain.ly, ny + 1)
    fields = {k: by_stamp(recs[k].messages, codecs.decode_field)
              for k in ("field", "estimate", "error")}
    for kind, per_stamp in fields.items():
        for stamp, f in per_stamp.items():
            assert f.values.shape == (nx + 1, ny + 1), f"{kind} at {stamp} ns"
            np.testing.assert_array_equal(f.x_nodes, x_nodes, err_msg=f"{kind} x_nodes")
            np.testing.assert_array_equal(f.y_nodes, y_nodes, err_msg=f"{kind} y_nodes")
            assert f.frame_id == Frames.MAP, f"{kind} frame {f.frame_id!r}"
    for stamp in want:
        f, e, err = (fields[k][stamp].values for k in ("field", "estimate", "error"))
        np.testing.assert_array_equal(err, f - e, err_msg=f"error != field - estimate at {stamp}")
    # The first true field is the core's initial field, bit for bit.
    np.testing.assert_array_equal(fields["field"][0].values, Plant(scn).field())

    meas = by_stamp(recs["meas"].messages, codecs.decode_measurement)
    raw_odom = by_stamp(recs["odom"].messages, lambda x: x)
    for stamp in want:
        mz, od = meas[stamp], raw_odom[stamp]
        assert mz.frame_id == Frames.MAP
        assert od.header.frame_id == Frames.MAP
        assert od.child_frame_id == f"{sensor}/base_link"
        state = codecs.decode_odom(od)
        assert (mz.x, mz.y) == (state.x, state.y), f"measurement vs odom position at {stamp}"
    assert (meas[0].x, meas[0].y) == tuple(scn.sensors[0].position)


# ---------------------------------------------------------------------------------------------
# 3 + 4. Commands and diagnostics through all modes (small masses, 3 s)
# ---------------------------------------------------------------------------------------------

MODE_OVERRIDES = {"guidance.m_max": 1.2, "guidance.m_thresh": 0.6, "guidance.eps": 0.2,
                  "time.t_end": 3.0}


@dataclass
class ModeRun:
    """One lockstep run recorded by stamp (int ns)."""

    scenario: Scenario
    cmds: dict[int, Any]
    meas: dict[int, Any]
    error: dict[int, Any]
    diag: dict[int, Any]
    raw_diag: dict[int, Any]


def _record_mode_run(policy: str, workdir: Path) -> ModeRun:
    scn = load_scenario("paper").with_overrides({**MODE_OVERRIDES, "guidance.policy": policy})
    path = _write_scenario(workdir / f"modes_{policy}.yaml", scn)
    sensor = scn.sensors[0].name
    domain = next_domain_id()
    launcher = Launcher(workdir / "logs")
    probe = Probe(domain)
    try:
        cmd = probe.record(Topics.cmd_vel(sensor), TwistStamped, qos.COMMANDS)
        meas = probe.record(Topics.measurement(sensor), PointCloud2, qos.LOCKSTEP)
        err = probe.record(Topics.OBSERVER_ERROR, PointCloud2, qos.LOCKSTEP)
        diag = probe.record(Topics.DIAGNOSTICS, DiagnosticArray, qos.DIAGNOSTICS)
        probe.record(Topics.CLOCK, Clock, qos.CLOCK)  # the plant starts once we listen
        # 301 steps outlast the writers' history (100): start the plant only once this probe
        # is matched with the observer's and the guidance's outputs, and (its start gate,
        # min_clock_subscribers) has discovered the probe too.
        common = [*p("scenario", str(path)), *p("use_sim_time", True)]
        # cmd_vel is volatile: the guidance holds its commands for the plant and this probe
        procs = {n: launcher.node(n, domain, [*common, *(p("min_command_subscribers", 2)
                                                         if n == "guidance" else [])])
                 for n in ("observer", "guidance")}
        probe.wait_matched([Topics.OBSERVER_ERROR, Topics.cmd_vel(sensor), Topics.DIAGNOSTICS],
                           procs=procs.values())
        procs["plant"] = launcher.node("plant", domain, [
            *p("scenario", str(path)), *p("min_clock_subscribers", 3)])
        want = _all_stamps(scn)
        probe.spin_until(
            lambda: diag.stamps >= want and err.stamps >= want,
            what=f"the {policy} run's diagnostics and error of all {len(want)} steps",
            procs=procs.values(), status=probe.stamp_summary)
        # Commands (one per sensor and step, zero once inoperative) go out before the step's
        # diagnostics; wait for all of them too.
        probe.spin_until(lambda: cmd.stamps >= want, timeout=10.0,
                         what="the commands of every step", status=probe.stamp_summary)
        return ModeRun(
            scenario=scn,
            cmds=by_stamp(cmd.messages, codecs.decode_cmd_vel),
            meas=by_stamp(meas.messages, codecs.decode_measurement),
            error=by_stamp(err.messages, codecs.decode_field),
            diag=by_stamp(diag.messages, codecs.decode_diagnostics),
            raw_diag=by_stamp(diag.messages, lambda x: x),
        )
    finally:
        launcher.close()
        probe.close()


@pytest.fixture(scope="module")
def mode_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, ModeRun]:
    """Both policies through the graph with masses small enough for every mode in 3 s."""
    return {policy: _record_mode_run(policy, tmp_path_factory.mktemp(f"modes_{policy}"))
            for policy in POLICIES}


@pytest.mark.parametrize("policy", POLICIES)
def test_commands_have_the_policy_signs(mode_runs: dict[str, ModeRun], policy: str) -> None:
    run = mode_runs[policy]
    scn = run.scenario
    spec = scn.sensors[0]
    dirichlet = frozenset(s for s, b in scn.boundary.items() if b.kind == "dirichlet")
    mesh = TensorMesh(scn.domain.lx, scn.domain.ly, scn.mesh.nx, scn.mesh.ny, dirichlet)
    stamps = sorted(run.diag)
    dead = [s for s in stamps if run.diag[s][0].mode == "inoperative"]
    assert dead, f"the {policy} sensor never became inoperative within {scn.time.t_end} s"
    k_dead = dead[0]
    assert sorted(run.cmds) == stamps, (
        "a command must come for every step (zero once the sensor is inoperative, so the "
        "lockstep cycle still closes)")
    for stamp in stamps:
        if stamp >= k_dead:
            c = run.cmds[stamp]
            assert (c.vx, c.vy) == (0.0, 0.0), f"inoperative sensor moved at {stamp / 1e9:g} s"

    checked = {mode: 0 for mode in MODES}
    for stamp in stamps:
        if stamp >= k_dead:
            break
        health = run.diag[stamp][0]
        cmd = np.array([run.cmds[stamp].vx, run.cmds[stamp].vy])
        meas = run.meas[stamp]
        gradient_at = (mesh.smoothed_gradient_at if spec.guidance.gradient == "smoothed"
                       else mesh.gradient_at)
        grad = np.array(gradient_at(run.error[stamp].values, meas.x, meas.y))
        v = min(max(1.0 - health.mass / health.m_max, 0.0), 1.0) * spec.vehicle.v_max
        where = f"{policy} t = {stamp / 1e9:g} s, mode {health.mode}, cmd {cmd}, grad {grad}"
        if health.mode == "sensitive":
            np.testing.assert_array_equal(np.sign(cmd), np.sign(grad), err_msg=where)
        elif health.mode == "averse":
            np.testing.assert_array_equal(np.sign(cmd), -np.sign(grad), err_msg=where)
        elif health.mode == "neutral":
            assert policy == "ternary", where
            assert abs(cmd @ grad) <= 1e-12 * (np.linalg.norm(cmd) * np.linalg.norm(grad)
                                               + 1e-300), f"not along the level set: {where}"
            if np.linalg.norm(grad) > 0:
                assert math.isclose(np.linalg.norm(cmd), v, rel_tol=1e-12), where
        else:
            pytest.fail(f"unexpected mode before death: {where}")
        if health.mode != "neutral":  # eq. (13) per axis for the sign law
            np.testing.assert_allclose(np.abs(cmd), v * np.abs(np.sign(grad)), rtol=0,
                                       atol=1e-12, err_msg=where)
        checked[health.mode] += 1
    wanted = {"sensitive", "averse"} | ({"neutral"} if policy == "ternary" else set())
    assert all(checked[mode] > 0 for mode in wanted), f"{policy}: commands checked {checked}"


def test_diagnostics_levels_follow_the_modes(mode_runs: dict[str, ModeRun]) -> None:
    levels = {"sensitive": DiagnosticStatus.OK, "neutral": DiagnosticStatus.WARN,
              "averse": DiagnosticStatus.ERROR, "inoperative": DiagnosticStatus.STALE}
    seen: dict[str, set[str]] = {}
    for policy, run in mode_runs.items():
        scn = run.scenario
        g = scn.sensors[0].guidance
        # The core's mode at every step is what the diagnostics must report.
        rec = TrajectoryRecorder(every=1)
        simulate(scn, [rec])
        core_modes = [modes[0] for modes in rec.modes]
        seen[policy] = set()
        for k, stamp in enumerate(sorted(run.raw_diag)):
            msg = run.raw_diag[stamp]
            [status] = msg.status
            assert status.name == DIAGNOSTIC_PREFIX + scn.sensors[0].name
            values = {kv.key: kv.value for kv in status.values}
            missing = {"mass", "m_thresh", "m_max", "mode", "life_left"} - set(values)
            assert not missing, f"{policy} t = {stamp / 1e9:g} s lacks {missing}"
            mode = values["mode"]
            assert isinstance(status.level, bytes)
            assert status.level == levels[mode], f"{policy} t = {stamp / 1e9:g} s: {mode}"
            assert float(values["m_thresh"]) == g.m_thresh
            assert float(values["m_max"]) == g.m_max
            mass = float(values["mass"])
            assert math.isclose(float(values["life_left"]), max(0.0, 1.0 - mass / g.m_max),
                                rel_tol=0, abs_tol=1e-15)
            assert mode == core_modes[k], f"{policy} step {k}: graph {mode}, core {core_modes[k]}"
            seen[policy].add(mode)
    assert "neutral" not in seen["binary"], "the binary policy (Table I) has no neutral band"
    assert set().union(*seen.values()) == set(MODES), f"modes seen per policy: {seen}"


# ---------------------------------------------------------------------------------------------
# 5. Three sensors, two of them on Robin edges
# ---------------------------------------------------------------------------------------------


def _boundary_scenario() -> Scenario:
    data = load_scenario("paper").to_dict()
    robin = {"type": "robin", "b": "1", "c": "-1", "f": "sin(t)"}
    data["boundary"]["top"] = dict(robin)
    data["boundary"]["right"] = dict(robin)
    data["guidance"].update(m_max=0.8, m_thresh=0.4, eps=0.1)
    lx, ly = data["domain"]["lx"], data["domain"]["ly"]
    vehicle = {"model": "kinematic", "v_max": 0.3}
    data["sensors"] = {
        "inner": {"edge": "interior", "position": [0.5, 0.5], "vehicle": dict(vehicle)},
        "top": {"edge": "top", "position": [0.3, ly], "vehicle": dict(vehicle)},
        "right": {"edge": "right", "position": [lx, 0.4], "vehicle": dict(vehicle)},
    }
    return scenario_from_dict(data)


def test_three_sensors_with_boundary_sensors_equal_the_core(domain_id: int, launcher: Launcher,
                                                            tmp_path: Path) -> None:
    path = _write_scenario(tmp_path / "boundary.yaml", _boundary_scenario())
    code, out, err = _hazard_run(launcher, domain_id,
                                 [str(path), "--policy", "ternary", "--duration", "1", "--json"])
    assert code == 0, f"hazard run exited {code}:\n{err[-3000:]}"
    got = json.loads(out)["runs"]["ternary"]
    want = run_policy(load_scenario(path).with_overrides({"time.t_end": 1.0}), "ternary")
    assert any(s["events"] for s in want["sensors"].values()), "no events: vacuous comparison"
    assert "sensors" in got, "a multi-sensor run record must carry 'sensors'"
    assert list(got["sensors"]) == list(want["sensors"]) == ["inner", "top", "right"]
    for name, rec in want["sensors"].items():
        _assert_events_equal(got["sensors"][name]["events"], rec["events"], name)
        _assert_close(got["sensors"][name]["mass"]["t"], rec["mass"]["t"], f"{name} mass t")
        _assert_close(got["sensors"][name]["mass"]["m"], rec["mass"]["m"], f"{name} mass")
    _assert_run_equal(got, want, "3-sensor ternary")


# ---------------------------------------------------------------------------------------------
# 6. Realtime: rate, and a clean stop on SIGINT
# ---------------------------------------------------------------------------------------------


def test_realtime_run_keeps_the_requested_rate(domain_id: int, launcher: Launcher) -> None:
    code, out, err = _hazard_run(launcher, domain_id, [
        "paper", "--mode", "realtime", "--rate", "2", "--duration", "3", "--policy", "ternary",
        "--json"])
    assert code == 0, f"hazard run exited {code}:\n{err[-3000:]}"
    rate = json.loads(out)["timing"]["ternary"]["rate"]
    assert abs(rate - 2.0) <= 0.2, f"measured rate {rate} sim s per wall s, asked 2"


def test_realtime_nodes_stop_cleanly_on_sigint(domain_id: int, launcher: Launcher,
                                               probe: Probe) -> None:
    clock = probe.record(Topics.CLOCK, Clock, qos.CLOCK)
    sim = p("use_sim_time", True)
    procs = launcher.graph(domain_id, common=p("scenario", "paper"),
                           plant=[*p("mode", "realtime"), *p("rate", 1.0)],
                           observer=sim, guidance=sim)
    probe.spin_until(lambda: any(codecs.decode_clock(c) > 500_000_000 for c in clock.messages),
                     what="/clock past 0.5 s", procs=procs.values())
    for proc in procs.values():
        proc.interrupt()
    deadline = time.monotonic() + 5.0
    codes = {}
    for name, proc in procs.items():
        codes[name] = proc.wait(max(0.0, deadline - time.monotonic()))
    assert codes == {"plant": 0, "observer": 0, "guidance": 0}, (
        f"exit codes {codes}; stderr:\n"
        + "\n".join(f"--- {n}\n{pr.stderr()[-1500:]}" for n, pr in procs.items()))
    for proc in procs.values():
        assert "Traceback" not in proc.output(), proc.output()[-2000:]


# ---------------------------------------------------------------------------------------------
# 7. A killed observer ends `hazard run` with a message that names it
# ---------------------------------------------------------------------------------------------


def test_killed_observer_fails_the_run_and_leaves_nothing(domain_id: int, launcher: Launcher,
                                                          probe: Probe) -> None:
    clock = probe.record(Topics.CLOCK, Clock, qos.CLOCK)
    run = launcher.start("hazard", [
        hazard_executable(), "run", "paper", "--duration", "60", "--mode", "realtime",
        "--policy", "binary", "--domain-id", str(domain_id), "--partition", "none"],
        ros_env(domain_id))  # the probe listens in the default partition
    observers: list[int] = []

    def observer_found() -> bool:
        observers[:] = find_processes("hazard_observer", domain_id)
        return bool(observers)

    probe.spin_until(lambda: observer_found() and any(
        codecs.decode_clock(c) > 200_000_000 for c in clock.messages),
        what="the observer process and /clock past 0.2 s", procs=[run])
    assert len(observers) == 1, f"observer processes on domain {domain_id}: {observers}"
    os.kill(observers[0], signal.SIGKILL)
    t0 = time.monotonic()
    code = run.wait(10.0)
    assert time.monotonic() - t0 <= 10.0
    assert code == 1, f"hazard run exited {code}; stderr:\n{run.stderr()[-2000:]}"
    assert "observer" in run.stderr(), run.stderr()[-2000:]
    assert "Traceback" not in run.stderr(), run.stderr()[-2000:]
    for node in ("hazard_plant", "hazard_guidance", "hazard_observer"):
        left = find_processes(node, domain_id)
        assert not left, f"{node} processes left on domain {domain_id}: {left}"


# ---------------------------------------------------------------------------------------------
# 9. The observer survives bad messages and keeps its state
# ---------------------------------------------------------------------------------------------


@dataclass
class ObserverRig:
    """The observer alone, fed by the test."""

    proc: NodeProcess
    meas_pub: Any
    field_pub: Any
    error: Any
    scn: Scenario


def _observer_rig(domain: int, launcher: Launcher, probe: Probe) -> ObserverRig:
    scn = load_scenario("paper")
    sensor = scn.sensors[0].name
    meas_pub = probe.publisher(Topics.measurement(sensor), PointCloud2, qos.LOCKSTEP)
    field_pub = probe.publisher(Topics.PLANT_FIELD, PointCloud2, qos.LOCKSTEP)
    error = probe.record(Topics.OBSERVER_ERROR, PointCloud2, qos.LOCKSTEP)
    proc = launcher.node("observer", domain, p("scenario", "paper"))
    probe.spin_until(lambda: meas_pub.get_subscription_count() > 0
                     and field_pub.get_subscription_count() > 0
                     and probe.node.count_publishers(Topics.OBSERVER_ERROR) > 0,
                     what="the observer's subscriptions and error publisher", procs=[proc])
    return ObserverRig(proc, meas_pub, field_pub, error, scn)


def _error_at(rig: ObserverRig, probe: Probe, stamp: int, timeout: float = TIMEOUT) -> Any:
    probe.spin_until(lambda: stamp in rig.error.stamps, timeout=timeout,
                     what=f"/observer/error stamped {stamp} ns", procs=[rig.proc],
                     status=probe.stamp_summary)
    return by_stamp(rig.error.messages, codecs.decode_field)[stamp]


def test_observer_survives_bad_messages_and_loses_no_state(domain_id: int, launcher: Launcher,
                                                           probe: Probe) -> None:
    rig = _observer_rig(domain_id, launcher, probe)
    plant = Plant(rig.scn)
    meas = plant.measurements()
    x, y = (float(v) for v in meas.positions[0])
    mesh = plant.disc.mesh

    bad_meas = codecs.encode_measurement(x, y, float(meas.values[0]), 0)
    bad_meas.fields[3].datatype = PointField.FLOAT32  # 'value' no longer FLOAT64
    coarse = np.linspace(0.0, 1.0, 11)
    bad_field = codecs.encode_field(coarse, coarse, np.ones((11, 11)), 0)  # wrong grid size
    rig.meas_pub.publish(bad_meas)
    rig.field_pub.publish(bad_field)
    probe.spin_until(lambda: "dropped a bad message" in rig.proc.output(),
                     what="the observer to log a dropped message", procs=[rig.proc])

    # Reliable, in-order delivery from one writer: the good messages arrive after the bad.
    field0 = plant.field()
    rig.meas_pub.publish(codecs.encode_measurement(x, y, float(meas.values[0]), 0))
    rig.field_pub.publish(codecs.encode_field(mesh.x_nodes, mesh.y_nodes, field0, 0))
    err = _error_at(rig, probe, 0)
    assert err.values.shape == field0.shape
    np.testing.assert_array_equal(err.values, field0, err_msg="e(0) = u(0) - u_hat(0) = u(0)")
    assert rig.proc.running(), "the observer must keep running after bad messages"
    assert "Traceback" not in rig.proc.output()


def test_observer_does_not_stall_on_a_lost_stamp(domain_id: int, launcher: Launcher,
                                                 probe: Probe) -> None:
    """Realtime runs lose messages (KEEP_LAST writers overwrite what a slow reader has not
    taken); a stamp that never completes must not block every later stamp forever."""
    rig = _observer_rig(domain_id, launcher, probe)
    plant = Plant(rig.scn)
    mesh = plant.disc.mesh
    dt_ns = _dt_ns(rig.scn)
    ref = Observer(rig.scn, plant.disc)
    for k in range(3):
        meas = plant.measurements()
        x, y = (float(v) for v in meas.positions[0])
        rig.meas_pub.publish(codecs.encode_measurement(x, y, float(meas.values[0]), k * dt_ns))
        if k != 1:  # the field of step 1 is lost
            rig.field_pub.publish(codecs.encode_field(mesh.x_nodes, mesh.y_nodes,
                                                      plant.field(), k * dt_ns))
            want = ref.update(k, meas.positions, meas.values, plant.field())
        plant.step(np.zeros((1, 2)))
    np.testing.assert_array_equal(_error_at(rig, probe, 0).values, Plant(rig.scn).field())
    err2 = _error_at(rig, probe, 2 * dt_ns, timeout=15.0)
    assert want.error is not None
    np.testing.assert_allclose(err2.values, want.error, rtol=0, atol=TOL)

