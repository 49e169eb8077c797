"""The study CLI's outputs: JSON schema, table, robustness and plot."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from typing import Any

import pytest

from hazard_core.plot import study_svg
from hazard_core.scenario import load_scenario
from hazard_core.study import PAPER_EVENTS, event_table, main, robustness, run_policy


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


def test_robustness_reports_a_spread_per_event(short: Any) -> None:
    scn = short.with_overrides({"time.t_end": 0.3, "mesh.nx": 8, "mesh.ny": 8})
    rob = robustness(scn, ("ternary",))
    keys = {r["key"] for r in rob["perturbations"]}
    assert "time.dt" in keys and "sensors.sensor_0.vehicle.v_max" in keys
    assert all(k.startswith(("parameters.", "sensors.", "time.")) for k in keys)
    for ev, spread in rob["spread"].items():
        assert spread is None or (spread >= 0.0 and math.isfinite(spread)), ev


def test_plot_is_valid_svg_with_one_line_per_policy(short: Any) -> None:
    runs = {p: run_policy(short, p) for p in ("binary", "ternary")}
    svg = study_svg(runs, 2.5, 5.0, 1.0, 1.0, "paper")
    root = ET.fromstring(svg)
    lines = root.findall("{http://www.w3.org/2000/svg}polyline")
    assert len(lines) == 4  # mass and error, two policies
