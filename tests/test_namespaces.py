"""Relative names (issue 10, point 1): every topic is relative to the node's namespace, only
/clock and /diagnostics stay absolute, and graphs under different namespaces share a domain
(and a partition) without mixing their data.

The name rules are tested without ROS; the graph test runs two ``hazard run --namespace`` at
once on one domain in the default partition, with scenarios that give different results, and
gets each run's solo result (the core's, to 1e-9).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from hazard_core.scenario import load_scenario
from hazard_core.study import run_policy
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.codecs import SensorHealth
from hazard_msgs_py.names import Topics, status_prefix, validate_namespace
from hazard_msgs_py.peers import Endpoint, Rule, check_topic

GID_A = "01" * 12 + "00" * 8
GID_B = "02" * 12 + "00" * 8


def test_nodes_use_relative_names_except_clock_and_diagnostics() -> None:
    assert Topics.relative(Topics.PLANT_FIELD) == "plant/field"
    assert Topics.relative(Topics.cmd_vel("s1")) == "s1/cmd_vel"
    assert Topics.relative(Topics.OBSERVER_L2_ERROR) == "observer/l2_error"
    assert Topics.relative(Topics.CLOCK) == "/clock"
    assert Topics.relative(Topics.DIAGNOSTICS) == "/diagnostics"


def test_names_under_a_namespace_resolve_and_map_back_to_the_contract() -> None:
    assert Topics.in_namespace(Topics.OBSERVER_ERROR, "robot1") == "/robot1/observer/error"
    assert Topics.in_namespace(Topics.odom("s1"), "/fleet/r2") == "/fleet/r2/s1/odom"
    assert Topics.in_namespace(Topics.OBSERVER_ERROR, "/") == Topics.OBSERVER_ERROR
    assert Topics.in_namespace(Topics.DIAGNOSTICS, "robot1") == "/diagnostics"
    assert Topics.contract_name("/robot1/observer/error") == Topics.OBSERVER_ERROR
    assert Topics.contract_name("/robot1/clock") == Topics.CLOCK
    assert Topics.contract_name("/a/b/s1/cmd_vel") == Topics.cmd_vel("s1")
    assert Topics.contract_name("/robot1/chatter") is None
    assert Topics.type_of("/robot1/s1/cmd_vel") == "geometry_msgs/msg/TwistStamped"
    assert qos.for_topic("/robot1/plant/field") == qos.FIELDS
    assert qos.for_topic("/robot1/chatter") is None


@pytest.mark.parametrize("ns, want", [("", "/"), ("/", "/"), ("robot1", "/robot1"),
                                      ("/fleet/robot_2/", "/fleet/robot_2")])
def test_a_namespace_takes_its_absolute_form(ns: str, want: str) -> None:
    assert validate_namespace(ns) == want


@pytest.mark.parametrize("ns", ["1robot", "robot-1", "a//b", "a b"])
def test_a_bad_namespace_is_refused_naming_the_rule(ns: str) -> None:
    with pytest.raises(ValueError, match=r"invalid namespace .*A-Za-z"):
        validate_namespace(ns)


def test_each_namespace_decodes_only_its_own_sensor_statuses() -> None:
    health = SensorHealth("s1", "sensitive", 0.5, 3.0, 5.0, ())
    root = codecs.encode_diagnostics([health], 0)
    robot1 = codecs.encode_diagnostics([health], 0, status_prefix("/robot1"))
    assert root.status[0].name == "hazard_guidance/s1"  # the names of every earlier bag
    assert robot1.status[0].name == "robot1/hazard_guidance/s1"
    assert codecs.decode_diagnostics(root) == [health]
    assert codecs.decode_diagnostics(robot1) == []  # another graph's: ignored
    assert codecs.decode_diagnostics(robot1, "robot1/") == [health]
    assert codecs.decode_diagnostics(root, "robot1/") == []


def test_other_graphs_on_the_shared_diagnostics_are_no_peer_problem() -> None:
    shared = Rule(Topics.DIAGNOSTICS, ("plant", "observer", "guidance"), shared=True)
    others = [Endpoint("guidance", "/robot2", GID_A), Endpoint("plant", "/robot2", GID_B)]
    assert check_topic(shared, others, "/robot1") == ([], 0)
    # in its own namespace a stranger is still foreign, and a second guidance still second
    problems, _ = check_topic(shared, [Endpoint("forger", "/robot1", GID_A)], "/robot1")
    assert [p.kind for p in problems] == ["foreign"]
    problems, _ = check_topic(shared, [Endpoint("guidance", "/robot1", GID_A),
                                       Endpoint("guidance", "/robot1", GID_B)], "/robot1")
    assert [p.kind for p in problems] == ["second"]
    # a topic that is not shared: another namespace's publisher is foreign
    field = Rule(Topics.PLANT_FIELD, ("plant",))
    problems, _ = check_topic(field, [Endpoint("plant", "/robot2", GID_A)], "/robot1")
    assert [p.kind for p in problems] == ["foreign"]


# ---------------------------------------------------------------------------------------------
# The graph: two hazard runs under two namespaces on one domain, one partition
# ---------------------------------------------------------------------------------------------

DURATION = 2.0


def _scenario(tmp: Path, name: str, start: list[float] | None) -> tuple[Path, Any]:
    scn = load_scenario("paper").with_overrides({"time.t_end": DURATION})
    data = scn.to_dict()
    if start is not None:  # another start: another averse time, so a mix-up shows
        first = next(iter(data["sensors"]))
        data["sensors"][first]["position"] = start
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, load_scenario(str(path))


@pytest.mark.ros
def test_two_namespaced_graphs_on_one_domain_each_give_their_solo_result(
        tmp_path: Path, domain_id: int, launcher: Any) -> None:
    from graph_helpers import hazard_executable, ros_env

    runs = {"robot1": _scenario(tmp_path, "robot1", None),
            "robot2": _scenario(tmp_path, "robot2", [0.6, 0.45])}
    want = {ns: run_policy(scn, "binary") for ns, (_, scn) in runs.items()}
    averse = {ns: [e["t"] for e in w["events"] if e["mode"] == "averse"]
              for ns, w in want.items()}
    assert averse["robot1"] != averse["robot2"], averse  # the test can see a mix-up
    procs = {ns: launcher.start(f"hazard_{ns}", [
        hazard_executable(), "run", str(path), "--policy", "binary", "--json",
        "--domain-id", str(domain_id), "--partition", "none", "--namespace", ns],
        ros_env(domain_id)) for ns, (path, _) in runs.items()}
    for ns, proc in procs.items():
        code = proc.wait(150)
        assert code == 0, f"{ns}: exit {code}: {proc.stderr()[-3000:]}"
        got = json.loads(proc.stdout())["runs"]["binary"]
        np.testing.assert_allclose(got["mass"]["m"], want[ns]["mass"]["m"], rtol=0, atol=1e-9,
                                   err_msg=ns)
        assert [e["mode"] for e in got["events"]] == [e["mode"] for e in want[ns]["events"]]
        assert [e["t"] for e in got["events"]] == pytest.approx(
            [e["t"] for e in want[ns]["events"]], abs=1e-9), ns
        assert "unexpected publisher" not in proc.stderr(), proc.stderr()[-2000:]


def test_hazard_run_refuses_a_bad_namespace_in_one_line() -> None:
    import subprocess

    from graph_helpers import hazard_executable

    out = subprocess.run([hazard_executable(), "run", "--namespace", "9lives"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--namespace" in lines[0] and "9lives" in lines[0], out.stderr
