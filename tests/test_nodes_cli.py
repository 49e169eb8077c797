"""Command-line behaviour of the node executables and of ``hazard run``.

Bad input must end a program with one clear line on stderr (no traceback) and a non-zero exit
code (2: configuration / usage error); the installed params file must be the paper scenario
and start the plant.

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_nodes_cli.py
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from graph_helpers import INSTALL, START_LINES, Launcher, hazard_executable, ros_env
from hazard_core.scenario import load_scenario

pytestmark = pytest.mark.ros

EXIT_CONFIG = 2


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


def _assert_one_clear_line(stderr: str, prefix: str, names: str) -> None:
    lines = _lines(stderr)
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{stderr}"
    assert lines[0].startswith(prefix), lines[0]
    assert names in lines[0], f"the line should name {names!r}: {lines[0]}"


@pytest.fixture(scope="module")
def malformed_params(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("params") / "malformed.yaml"
    path.write_text("/**:\n  ros__parameters:\n    mesh: [nx: 4\n      ny: }\n")
    with pytest.raises(yaml.YAMLError):
        yaml.safe_load(path.read_text())
    return path


BAD_NODE_INPUT = {
    "missing_params_file": (["--params-file", "/nonexistent.yaml"], "/nonexistent.yaml"),
    "malformed_params_file": (["--params-file", "{malformed}"], "malformed.yaml"),
    "unknown_scenario": (["-p", "scenario:=nope"], "nope"),
    "unknown_parameter": (["-p", "foo:=1"], "foo"),
    "eps_out_of_band": (["-p", "guidance.eps:=9.0"], "guidance.eps"),
    "mesh_too_coarse": (["-p", "mesh.nx:=1"], "mesh.nx"),
    # observer/variance carries the local covariance, not the columns the gain measures need
    "gain_in_graph": (["-p", "guidance.information:=gain"], "guidance.information"),
}
CASES = [("plant", case) for case in BAD_NODE_INPUT if "graph" not in case] + [
    (node, case) for node in ("observer", "guidance")
    for case in ("missing_params_file", "unknown_parameter", "eps_out_of_band")] + [
    ("guidance", "gain_in_graph")]


@pytest.mark.parametrize(("node", "case"), CASES, ids=[f"{n}-{c}" for n, c in CASES])
def test_bad_node_input_gives_one_line_and_exit_2(node: str, case: str, domain_id: int,
                                                  launcher: Launcher,
                                                  malformed_params: Path) -> None:
    args, names = BAD_NODE_INPUT[case]
    args = [a.replace("{malformed}", str(malformed_params)) for a in args]
    proc = launcher.node(node, domain_id, args)
    code = proc.wait(60.0)
    assert code == EXIT_CONFIG, f"{node} {args}: exit {code}; stderr:\n{proc.stderr()}"
    _assert_one_clear_line(proc.stderr(), f"{node}: error:", names)


@pytest.mark.parametrize(("args", "names"), [
    (["nope"], "nope"),
    (["paper", "--rate", "-1"], "--rate"),
    (["paper", "--domain-id", "999"], "--domain-id 999"),
], ids=["unknown_scenario", "negative_rate", "domain_out_of_range"])
def test_bad_hazard_run_input_gives_one_line_and_exit_2(args: list[str], names: str,
                                                        domain_id: int,
                                                        launcher: Launcher) -> None:
    proc = launcher.start("hazard", [hazard_executable(), "run", *args], ros_env(domain_id))
    code = proc.wait(60.0)
    assert code == EXIT_CONFIG, f"hazard run {args}: exit {code}; stderr:\n{proc.stderr()}"
    _assert_one_clear_line(proc.stderr(), "hazard run: error:", names)
    assert proc.stdout() == ""


def test_installed_params_file_is_the_paper_scenario_and_starts_the_plant(
        domain_id: int, launcher: Launcher) -> None:
    from hazard_msgs_py.params import params_yaml

    path = INSTALL / "hazard_plant" / "share" / "hazard_plant" / "config" / "paper.yaml"
    assert path.is_file(), f"{path} is not installed (make build)"
    installed = yaml.safe_load(path.read_text())
    assert installed == yaml.safe_load(params_yaml(load_scenario("paper")))

    plant = launcher.node("plant", domain_id, ["--params-file", str(path)])
    plant.wait_for_output(START_LINES["plant"] + " 'paper'")
    assert plant.running()
    plant.interrupt()
    code = plant.wait(10.0)
    assert code == 0, f"plant exit {code} on SIGINT; stderr:\n{plant.stderr()}"
    assert "Traceback" not in plant.output()


def test_native_writes_to_stdout_go_to_stderr_while_the_graph_runs(
        capfd: pytest.CaptureFixture[str]) -> None:
    import os

    from hazard_bringup.cli import _native_stdout_to_stderr

    print("before", flush=True)
    with _native_stdout_to_stderr():
        os.write(1, b"[RTPS_TRANSPORT_SHM Error] Failed init_port\n")  # what Fast DDS does
    print("after", flush=True)
    out, err = capfd.readouterr()
    assert out == "before\nafter\n"
    assert err == "[RTPS_TRANSPORT_SHM Error] Failed init_port\n"
