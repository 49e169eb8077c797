"""The study CLI's outputs: JSON schema, table, robustness and plot."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from typing import Any

import pytest

from hazard_core.plot import study_svg
from hazard_core.scenario import load_scenario
from hazard_core.study import (
    PAPER_EVENTS,
    dt_convergence,
    event_table,
    event_time,
    main,
    robustness_table,
    run_policy,
)


@pytest.fixture(scope="module")
def short() -> Any:
    # the paper scenario on a 1 s window: cheap, and still has mode switches to report
    return load_scenario("paper").with_overrides({"time.t_end": 1.0})


def test_run_record_has_the_documented_schema(short: Any) -> None:
    run = run_policy(short, "ternary")
    assert set(run) == {"events", "mass", "l2_error"}
    assert run["mass"]["t"] == pytest.approx([0.1 * i for i in range(11)], abs=1e-12)
    assert len(run["mass"]["m"]) == len(run["mass"]["t"]) == len(run["l2_error"]["e"])
    assert run["mass"]["m"][0] == 0.0 and run["mass"]["m"][-1] > 0.0
    for ev in run["events"]:
        assert set(ev) == {"t", "mode", "m"}
        assert ev["mode"] in ("sensitive", "neutral", "averse", "inoperative")
        assert 0.0 < ev["t"] <= 1.0


def test_json_cli_prints_one_document(short: Any, tmp_path: Any, capsys: Any) -> None:
    path = tmp_path / "s.yaml"
    import yaml

    path.write_text(yaml.safe_dump(short.to_dict()))
    assert main([str(path), "--json", "--policy", "binary"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scenario"] == "paper" and set(doc["runs"]) == {"binary"}


def test_unknown_scenario_is_one_line_and_exit_2(capsys: Any) -> None:
    assert main(["no_such_scenario"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no_such_scenario" in err


def test_table_lists_the_paper_times(short: Any) -> None:
    runs = {p: run_policy(short, p) for p in ("binary", "ternary")}
    table = event_table(runs)
    for (_, _), t in PAPER_EVENTS.items():
        assert (f"{t:.2f}" if t is not None else "never") in table


@pytest.fixture(scope="module")
def tiny(short: Any) -> Any:
    # 8 x 8 elements over 0.7 s: the ternary sensor goes neutral, and dt/8 is still cheap
    return short.with_overrides({"time.t_end": 0.7, "mesh.nx": 8, "mesh.ny": 8})


@pytest.fixture(scope="module")
def rob_doc(tiny: Any, tmp_path_factory: Any) -> tuple[dict[str, Any], str]:
    import yaml

    path = tmp_path_factory.mktemp("rob") / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny.to_dict()))
    return _main_json([str(path), "--robustness", "--json", "--policy", "ternary"]), str(path)


def _main_json(argv: list[str]) -> dict[str, Any]:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(argv) == 0
    doc: dict[str, Any] = json.loads(buf.getvalue())
    return doc


def test_robustness_json_has_base_perturbed_and_dt_refinement(rob_doc: Any, tiny: Any) -> None:
    doc, path = rob_doc
    assert set(doc) == {"base", "perturbed", "dt_refinement"}
    # base is exactly what `study --json` prints for the same scenario and policy
    assert doc["base"] == _main_json([path, "--json", "--policy", "ternary"])
    params = ["source_amplitude", "source_x", "source_y", "source_width", "source_decay"]
    expected = [f"parameters.{n} {s}1%" for n in params for s in "-+"]
    expected += [f"sensors.sensor_0.position.{a} {s}1%" for a in "xy" for s in "-+"]
    expected += [f"sensors.sensor_0.vehicle.v_max {s}1%" for s in "-+"]
    changes = [p["change"] for p in doc["perturbed"]]
    assert len(changes) == len(expected) and set(changes) == set(expected)
    dt = tiny.time.dt
    assert [r["dt"] for r in doc["dt_refinement"]] == [dt, dt / 2, dt / 4, dt / 8]
    for entry in doc["perturbed"] + doc["dt_refinement"]:
        assert set(entry["runs"]) == {"ternary"}
        assert set(entry["runs"]["ternary"]) == {"events", "mass", "l2_error"}
    assert doc["dt_refinement"][0]["runs"] == doc["base"]["runs"]


def test_robustness_runs_are_the_changed_scenarios(rob_doc: Any, tiny: Any) -> None:
    doc, _ = rob_doc
    by_change = {p["change"]: p["runs"]["ternary"] for p in doc["perturbed"]}
    v_max = tiny.sensors[0].vehicle.v_max
    x, y = tiny.sensors[0].position
    assert by_change["sensors.sensor_0.vehicle.v_max +1%"] == run_policy(
        tiny.with_overrides({"sensors.sensor_0.vehicle.v_max": v_max * 1.01}), "ternary")
    assert by_change["sensors.sensor_0.position.y -1%"] == run_policy(
        tiny.with_overrides({"sensors.sensor_0.position": [x, y * 0.99]}), "ternary")
    a = tiny.to_dict()["parameters"]["source_decay"]
    assert by_change["parameters.source_decay +1%"] == run_policy(
        tiny.with_overrides({"parameters.source_decay": a * 1.01}), "ternary")
    quarter = doc["dt_refinement"][2]
    assert quarter["runs"]["ternary"] == run_policy(
        tiny.with_overrides({"time.dt": tiny.time.dt / 4}), "ternary")
    # a run at dt/4 samples mass and L2 error at the same 0.1 s instants as the base
    assert quarter["runs"]["ternary"]["mass"]["t"] == pytest.approx(
        doc["base"]["runs"]["ternary"]["mass"]["t"], abs=1e-12)
    neutral = [event_time(r["runs"]["ternary"]["events"], "neutral")
               for r in doc["dt_refinement"]]
    assert all(t is not None and 0.0 < t < 0.7 for t in neutral)


def test_robustness_table_has_change_and_dt_rows(rob_doc: Any) -> None:
    doc, _ = rob_doc
    table = robustness_table(doc)
    for p in doc["perturbed"]:
        assert p["change"] in table
    for r in doc["dt_refinement"]:
        assert f"time.dt = {r['dt']:g}" in table
    t8 = event_time(doc["dt_refinement"][-1]["runs"]["ternary"]["events"], "neutral")
    assert t8 is not None and f"{t8:.3f}" in table
    assert "converged in dt" in table and "spread over dt" in table


def _fake(times: list[float | None]) -> dict[str, Any]:
    """A robustness document whose dt levels carry only a ternary neutral event."""
    def runs(t: float | None) -> dict[str, Any]:
        return {"ternary": {"events": [] if t is None else [{"t": t, "mode": "neutral",
                                                              "m": 1.0}]}}
    return {"base": {"scenario": "x", "runs": runs(times[0])}, "perturbed": [],
            "dt_refinement": [{"dt": 0.01 / 2 ** k, "runs": runs(t)}
                              for k, t in enumerate(times)]}


def test_dt_convergence_rule() -> None:
    # dt/2 and dt/4 against dt/8; the coarsest level does not count
    ok, dev = dt_convergence(_fake([9.0, 1.04, 0.97, 1.0]))["ternary/neutral"]
    assert ok and dev == pytest.approx(0.04)
    ok, dev = dt_convergence(_fake([1.0, 1.0, 1.06, 1.0]))["ternary/neutral"]
    assert not ok and dev == pytest.approx(0.06)
    assert dt_convergence(_fake([1.0, 1.0, None, 1.0]))["ternary/neutral"] == (False, math.inf)
    assert dt_convergence(_fake([None] * 4))["ternary/neutral"] == (True, None)
    assert dt_convergence(_fake([None] * 4))["ternary/averse"] == (True, None)


def test_plot_is_valid_svg_with_one_line_per_policy(short: Any) -> None:
    runs = {p: run_policy(short, p) for p in ("binary", "ternary")}
    svg = study_svg(runs, 2.5, 5.0, 1.0, 1.0, "paper")
    root = ET.fromstring(svg)
    lines = root.findall("{http://www.w3.org/2000/svg}polyline")
    assert len(lines) == 4  # mass and error, two policies


# The refit of issue 13 on the converged scheme (README, "What the reproduction shows"): the
# eight values tools/tune_paper.py found, with guidance.gradient: smoothed.
REFIT = {"parameters.source_amplitude": 49.87738977285747,
         "parameters.source_x": 0.8744756152020707,
         "parameters.source_y": 0.21367192715691374,
         "parameters.source_width": 0.23250862287463403,
         "parameters.source_decay": 0.5089230270172256,
         "sensors.sensor_0.position": [0.34802582077172195, 0.6948454538284237],
         "sensors.sensor_0.vehicle.v_max": 0.29510433093940525,
         "guidance.gradient": "smoothed"}


def test_refit_on_the_smoothed_gradient_meets_the_readme_figures() -> None:
    scn = load_scenario("paper").with_overrides(REFIT)
    runs = {p: run_policy(scn, p) for p in ("binary", "ternary")}
    for (policy, mode), paper in PAPER_EVENTS.items():
        t = event_time(runs[policy]["events"], mode)
        if paper is None:
            assert t is None, (policy, mode, t)  # the ternary sensor survives
        else:
            assert t is not None and abs(t - paper) / paper < 0.06, (policy, mode, t, paper)
    assert runs["ternary"]["mass"]["m"][-1] < 0.9 * scn.sensors[0].guidance.m_max


def test_convergence_tool_footprint_gradient_is_exact_on_a_linear_field() -> None:
    # the Gaussian-footprint gradient of tools/convergence.py: for e = a x + b y (exactly
    # bilinear) the kernel-weighted mean of grad e is (a, b) wherever the kernel stays inside
    import importlib.util
    from pathlib import Path

    import numpy as np

    path = Path(__file__).resolve().parents[1] / "tools" / "convergence.py"
    spec = importlib.util.spec_from_file_location("convergence_tool", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from hazard_core.galerkin import TensorMesh

    mesh = TensorMesh(1.0, 1.0, 21, 21)
    a, b = 1.7, -0.6
    full = a * mesh.x_nodes[:, None] + b * mesh.y_nodes[None, :]
    gx, gy = mod._gauss_footprint_gradient(mesh, full, 0.43, 0.57)
    assert gx == pytest.approx(a, rel=1e-9) and gy == pytest.approx(b, rel=1e-9)
    # near a wall the field is extended constantly: the normal component shrinks, not grows
    gx_wall, _ = mod._gauss_footprint_gradient(mesh, full, 0.01, 0.5)
    assert 0.0 < gx_wall < a
    # the paper's element gradient of the same field is (a, b) too (independent reference)
    assert mesh.gradient_at(full, 0.43, 0.57) == pytest.approx((a, b), rel=1e-9)
    assert np.isfinite(gx)


def test_robustness_change_out_of_range_is_one_line_and_exit_2(
        tiny: Any, tmp_path: Any, capsys: Any) -> None:
    # a sensor started on the right wall: its start x +1 % leaves the domain
    import yaml

    scn = tiny.with_overrides({"sensors.sensor_0.position": [1.0, 0.5], "time.t_end": 0.1})
    path = tmp_path / "wall.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict()))
    assert main([str(path), "--robustness", "--policy", "ternary"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--robustness" in err and "position" in err, err
