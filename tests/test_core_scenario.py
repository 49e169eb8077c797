"""Scenario validation (hazard_core.scenario, hazard_core.expr): every invalid entry raises one
ScenarioError (a ValueError) naming the dotted key; round trips of valid scenarios."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

from conftest import set_key
from hazard_core.errors import HazardCoreError, ScenarioError
from hazard_core.scenario import flatten, load_scenario, scenario_from_dict, unflatten

CORE_SRC = Path(__file__).resolve().parents[1] / "src" / "hazard_core"

ROBIN_TOP_RIGHT = {"top": {"type": "robin"}, "right": {"type": "robin"}}


def _paper() -> dict[str, Any]:
    return load_scenario("paper").to_dict()


def _raises_for(data: dict[str, Any], key: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, HazardCoreError)
    assert err.key == key
    assert re.search(rf"'{re.escape(key)}'", str(err)), str(err)
    return err


INVALID = [
    # (dotted path to set, value, key the error must name)
    ("guidance.m_thresh", 6.0, "guidance.m_thresh"),           # m_thresh > m_max
    ("guidance.eps", 0.0, "guidance.eps"),                     # eps <= 0
    ("guidance.eps", -0.5, "guidance.eps"),
    ("guidance.eps", 2.5, "guidance.eps"),                     # eps = m_thresh = m_max - m_thresh
    ("guidance.eps", 3.0, "guidance.eps"),
    ("mesh.nx", 1, "mesh.nx"),
    ("mesh.ny", 0, "mesh.ny"),
    ("mesh.nx", 20.5, "mesh.nx"),
    ("mesh.nx", True, "mesh.nx"),
    ("time.dt", 0.0, "time.dt"),
    ("time.dt", -0.01, "time.dt"),
    ("time.dt", 20.0, "time.dt"),                              # dt > t_end
    ("time.scheme", "rk4", "time.scheme"),
    ("pde.diffusion_x", "log(x - 2)", "pde.diffusion_x"),      # non-finite on the domain
    ("pde.reaction", "1/(x - 0.5)", "pde.reaction"),
    ("pde.diffusion_y", "-1.0", "pde.diffusion_y"),            # diffusion must be > 0
    ("pde.source_f", "sqrt(t - 1)", "pde.source_f"),           # NaN on part of [0, t_end]
    ("observer.kappa_interior", 0.0, "observer.kappa_interior"),
    ("domain.lx", float("inf"), "domain.lx"),
    ("sensors.sensor_0.position", [1.5, 0.5], "sensors.sensor_0.position"),  # outside
    ("sensors.sensor_0.position", [0.5, -1e-9], "sensors.sensor_0.position"),
    ("sensors.sensor_0.position", [0.5], "sensors.sensor_0.position"),
    ("sensors.sensor_0.vehicle.v_max", 0.0, "sensors.sensor_0.vehicle.v_max"),
    ("sensors.sensor_0.sigma", -0.1, "sensors.sensor_0.sigma"),
    ("sensors.sensor_0.guidance.eps", 0.0, "sensors.sensor_0.guidance.eps"),
]


@pytest.mark.parametrize(("path", "value", "key"), INVALID,
                         ids=[f"{p}={v!r}" for p, v, _ in INVALID])
def test_invalid_value_names_its_key(path: str, value: Any, key: str) -> None:
    _raises_for(set_key(_paper(), path, value), key)


def test_m_thresh_above_m_max_with_consistent_eps() -> None:
    data = set_key(_paper(), "guidance", {"m_max": 2.0, "m_thresh": 3.0, "eps": 0.5})
    err = _raises_for(data, "guidance.m_thresh")
    assert "m_max" in err.allowed


def test_eps_bound_is_the_smaller_side_of_the_band() -> None:
    # min(m_thresh, m_max - m_thresh): m_thresh = 1 -> eps < 1; m_thresh = 4 -> eps < 1.
    base = _paper()
    for m_thresh in (1.0, 4.0):
        _raises_for(set_key(base, "guidance", {"m_max": 5.0, "m_thresh": m_thresh, "eps": 1.0}),
                    "guidance.eps")
        ok = scenario_from_dict(set_key(base, "guidance",
                                        {"m_max": 5.0, "m_thresh": m_thresh, "eps": 0.999}))
        assert ok.guidance.eps == 0.999


def test_top_sensor_must_be_on_the_top_edge() -> None:
    data = set_key(_paper(), "boundary", ROBIN_TOP_RIGHT)
    data = set_key(data, "sensors", {"t": {"edge": "top", "position": [0.5, 0.9]}})
    _raises_for(data, "sensors.t.position")
    data = set_key(data, "sensors", {"r": {"edge": "right", "position": [0.99, 0.5]}})
    _raises_for(data, "sensors.r.position")
    data = set_key(data, "sensors", {"t": {"edge": "top", "position": [0.5, 1.0]},
                                   "r": {"edge": "right", "position": [1.0, 0.5]}})
    assert [s.edge for s in scenario_from_dict(data).sensors] == ["top", "right"]


def test_edge_sensor_needs_a_robin_edge() -> None:
    data = set_key(_paper(), "sensors", {"t": {"edge": "top", "position": [0.5, 1.0]}})
    _raises_for(data, "sensors.t.edge")


UNKNOWN = [
    ("colour", "colour"),
    ("pde.difusion_x", "pde.difusion_x"),
    ("mesh.n", "mesh.n"),
    ("time.steps", "time.steps"),
    ("guidance.epsilon", "guidance.epsilon"),
    ("boundary.top.kind", "boundary.top.kind"),
    ("boundary.front", "boundary.front"),
    ("observer.kappa", "observer.kappa"),
    ("sensors.sensor_0.speed", "sensors.sensor_0.speed"),
    ("sensors.sensor_0.vehicle.vmax", "sensors.sensor_0.vehicle.vmax"),
    ("sensors.sensor_0.guidance.m_maxx", "sensors.sensor_0.guidance.m_maxx"),
]


@pytest.mark.parametrize(("path", "key"), UNKNOWN, ids=[p for p, _ in UNKNOWN])
def test_unknown_key_is_rejected_at_every_level(path: str, key: str) -> None:
    value: Any = 1.0
    if path == "boundary.front":
        value = {"type": "dirichlet"}
    _raises_for(set_key(_paper(), path, value), key)


def test_dirichlet_side_takes_no_robin_data() -> None:
    _raises_for(set_key(_paper(), "boundary.top.c", 1.0), "boundary.top.c")


BAD_EXPRESSIONS = [
    "__import__('os')",
    "__import__('os').system('true')",
    "os.system('true')",
    "().__class__.__bases__",
    "x.real",
    "[x, y]",
    "lambda: 1",
    "x if x else y",
    "x > 0",
    "exp(z)",              # unknown variable
    "t",                   # not a variable of a spatial coefficient
    "foo(x)",              # unknown function
    "sin(x=1)",
    "'1.0'",
    "x +",
    "sin",                 # a function used as a value
    "minimum(x)",          # wrong number of arguments
    "sin(x, y)",           # second positional argument of a ufunc is its output array
    "10**400",             # Python int arithmetic: overflows the float conversion
]


@pytest.mark.parametrize("text", BAD_EXPRESSIONS)
def test_bad_expression_is_a_scenario_error(text: str) -> None:
    _raises_for(set_key(_paper(), "pde.reaction", text), "pde.reaction")


def test_bad_expression_in_time_signal_and_boundary() -> None:
    _raises_for(set_key(_paper(), "pde.source_f", "x + t"), "pde.source_f")
    data = set_key(_paper(), "boundary.top", {"type": "robin", "c": "y"})  # top: c(x) only
    _raises_for(data, "boundary.top.c")


@pytest.mark.slow
def test_expression_evaluation_cannot_hang_validation() -> None:
    # Integer constants are evaluated with Python's unbounded ints, so 9**9**9 (a 370-million-
    # digit power) would run for minutes inside validation. Validation must answer within
    # seconds; a normal scenario validates in ~0.1 s after imports (~1 s).
    code = textwrap.dedent("""
        from hazard_core.errors import ScenarioError
        from hazard_core.scenario import scenario_from_dict
        try:
            scenario_from_dict({"pde": {"reaction": "9**9**9"}})
        except ScenarioError as exc:
            print("rejected:", exc.key)
        else:
            print("accepted")
    """)
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=5, env={"PYTHONPATH": str(CORE_SRC)}, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail("validating the expression '9**9**9' did not finish within 5 s")
    assert proc.returncode == 0, proc.stderr
    assert "rejected: pde.reaction" in proc.stdout


# --------------------------------------------------------------------------- valid scenarios


def test_paper_scenario_matches_section_vi() -> None:
    scn = load_scenario("paper")
    g = scn.guidance
    assert (g.m_max, g.m_thresh, g.eps) == (5.0, 0.5 * 5.0, 0.2 * 5.0)
    assert scn.observer.kappa_interior == 63.0
    assert all(b.kind == "dirichlet" for b in scn.boundary.values())
    assert (scn.time.t_end, scn.time.steps) == (10.0, 1000)
    x = np.linspace(0, 1, 7)
    kappa = (np.pi / 1.0) ** 2 + (np.pi / 1.0) ** 2
    assert_allclose(scn.pde.reaction(x=x, y=x), 1e-2 * kappa, rtol=1e-15)
    alpha = 0.01 * (1 + 0.3 * np.sin(2 * np.pi * x) * (np.sin(x**3) ** 3
                                                       + np.sin((1 - x) ** 3) ** 3))
    assert_allclose(scn.pde.diffusion_x(x=x, y=0 * x), alpha, rtol=1e-15)
    assert_allclose(scn.pde.diffusion_y(x=0 * x, y=x), 0.5 * alpha, rtol=1e-15)
    assert_allclose(scn.pde.initial(x=x, y=x), np.sin(np.pi * x) * (2 + np.sin(2 * np.pi * x)),
                    rtol=1e-15)


def test_round_trips_through_yaml_and_flat_parameters(tmp_path: Path) -> None:
    scn = load_scenario("paper")
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict()))
    assert load_scenario(path) == scn
    # Flat ROS parameters carry everything but the rationale (its keys are dotted themselves;
    # hazard_msgs_py.params sets it aside the same way).
    data = scn.to_dict()
    rationale = data.pop("rationale")
    flat = flatten(data)
    assert flat["mesh.nx"] == scn.mesh.nx
    assert flat["sensors.sensor_0.vehicle.v_max"] == scn.sensors[0].vehicle.v_max
    assert scenario_from_dict({**unflatten(flat), "rationale": rationale}) == scn


def test_overrides_revalidate() -> None:
    scn = load_scenario("paper")
    assert scn.with_overrides({"time.dt": 0.005}).time.steps == 2000
    assert scn.with_policy("binary").guidance.policy == "binary"
    moved = scn.with_overrides({"sensors.*.position": [0.25, 0.75]})
    assert moved.sensors[0].position == (0.25, 0.75)
    for key, value in (("mesh.nx", 1), ("guidance.eps", 0.0), ("sensors.*.sigma", 0.0)):
        with pytest.raises(ScenarioError) as info:
            scn.with_overrides({key: value})
        assert info.value.key == key.replace("*", "sensor_0")


def test_missing_scenario_file_is_a_scenario_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="scenario"):
        load_scenario(tmp_path / "nope.yaml")


def test_paper_rationale_names_existing_keys() -> None:
    # The shipped scenario's reasons must point at entries it has (a typo would hide a value).
    scn = load_scenario("paper")
    data = scn.to_dict()
    flat = flatten({k: v for k, v in data.items() if k != "rationale"})
    for key in scn.rationale:
        assert key in flat or any(f.startswith(key + ".") for f in flat), key
