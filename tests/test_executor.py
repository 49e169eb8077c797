"""The executor of the node processes (issue 12, point 2): ``executor: single | events``.

``events`` is rclpy's experimental ``EventsExecutor``; its ``spin()`` never runs a callback in
rclpy 7.1.5 (hazard_msgs_py.runtime.spin says why and how the nodes spin it instead). Here:

* a lockstep run gives the core's result to 1e-9 on it composed and on ``single`` in three
  processes (on it in three processes: hazard run's default, every graph test), through the
  lifecycle transitions that ``hazard run`` drives;
* a bad value, or composed nodes that disagree, is one line naming the parameter and the
  allowed values, exit 2;
* ``ros2 param`` keeps working: parameters are read and set over the parameter services of
  a node spinning on it;
* SIGINT stops a plain node on it cleanly (the guidance's last words on it:
  tests/test_guidance_safety.py, for both executors).
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from graph_helpers import (
    TIMEOUT,
    Launcher,
    Probe,
    hazard_executable,
    p,
    ros_env,
)
from hazard_core.scenario import load_scenario
from hazard_core.study import run_policy

pytestmark = pytest.mark.ros

EXIT_CONFIG = 2
EVENTS = p("executor", "events")


# hazard run's default is events in separate processes: every other graph test runs that
@pytest.mark.parametrize(("composed", "executor"), [(True, "events"), (False, "single")],
                         ids=["composed", "single-processes"])
def test_a_run_on_either_executor_gives_the_core_result(
        composed: bool, executor: str, tmp_path: Path, domain_id: int,
        launcher: Launcher) -> None:
    proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--policy", "binary",
                                     "--duration", "1", "--json", "--executor", executor,
                                     *(["--composed"] if composed else []),
                                     "--domain-id", str(domain_id), "--log-dir",
                                     str(tmp_path)], ros_env(domain_id))
    assert proc.wait(150) == 0, proc.stderr()[-3000:]
    got = json.loads(proc.stdout())["runs"]["binary"]
    want = run_policy(load_scenario("paper").with_overrides({"time.t_end": 1.0}), "binary")
    assert len(want["mass"]["m"]) > 10 and max(want["mass"]["m"]) > 0.0  # not vacuous
    np.testing.assert_allclose(got["mass"]["m"], want["mass"]["m"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["l2_error"]["e"], want["l2_error"]["e"], rtol=0, atol=1e-9)
    assert [e["t"] for e in got["events"]] == pytest.approx([e["t"] for e in want["events"]],
                                                           abs=1e-9)


def _one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


def test_a_bad_executor_is_one_line_and_exit_2(domain_id: int, launcher: Launcher) -> None:
    plant = launcher.node("plant", domain_id, p("executor", "fast"))
    assert plant.wait(TIMEOUT) == EXIT_CONFIG, plant.output()[-2000:]
    assert _one_error_line(plant.stderr()) == (
        "plant: error: parameter 'executor' = 'fast': allowed single, events")
    # composed nodes share one executor: they must agree
    from hazard_bringup.graph import find_executable

    graph = launcher.start("graph", [str(find_executable("hazard_bringup", "composed")),
                                     "--ros-args",
                                     *p("plant:executor", "events"),
                                     *p("observer:executor", "single")], ros_env(domain_id))
    assert graph.wait(TIMEOUT) == EXIT_CONFIG, graph.output()[-2000:]
    line = _one_error_line(graph.stderr())
    assert line.startswith("graph: error: parameter 'executor' differs between the nodes of "
                           "one process (plant: 'events', observer: 'single', guidance: "
                           "'single')"), line
    assert "allowed one of single, events for all" in line


def test_parameters_over_services_on_the_events_executor(launcher: Launcher, probe: Probe,
                                                         domain_id: int) -> None:
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    plant = launcher.node("plant", domain_id, [*p("mode", "realtime"), *EVENTS])
    plant.wait_for_output("plant: scenario")
    get = probe.node.create_client(GetParameters, "/plant/get_parameters")
    put = probe.node.create_client(SetParameters, "/plant/set_parameters")
    probe.spin_until(lambda: get.service_is_ready() and put.service_is_ready(), TIMEOUT,
                     "the plant's parameter services", [plant])

    def call(client: Any, req: Any) -> Any:
        future = client.call_async(req)
        probe.spin_until(future.done, TIMEOUT, f"the answer of {client.srv_name}", [plant])
        return future.result()

    def values() -> tuple[str, float]:
        got = call(get, GetParameters.Request(names=["executor", "rate"])).values
        return got[0].string_value, got[1].double_value

    assert values() == ("events", 1.0)
    req = SetParameters.Request(parameters=[ParameterMsg(name="rate", value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=2.5))])
    assert call(put, req).results[0].successful
    assert values() == ("events", 2.5)
    req = SetParameters.Request(parameters=[ParameterMsg(name="executor", value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value="single"))])
    assert not call(put, req).results[0].successful  # read-only: chosen at start
    assert plant.running()


def test_a_plain_node_on_the_events_executor_stops_on_sigint(domain_id: int,
                                                             launcher: Launcher) -> None:
    """rclpy's own signal handlers (a node without last words): the context shuts down and
    the sliced spin ends with it, exit 0."""
    plant = launcher.node("plant", domain_id, EVENTS)
    plant.wait_for_output("plant: scenario")
    t0 = time.monotonic()
    plant.popen.send_signal(signal.SIGINT)
    assert plant.wait(TIMEOUT) == 0, plant.output()[-2000:]
    assert time.monotonic() - t0 < 5.0
    assert "Traceback" not in plant.stderr(), plant.stderr()
