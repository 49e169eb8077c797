"""Bad parameters, property-based (issue 5): every invalid scenario or node parameter set is one
clear error naming the key, every valid one is accepted, and a node started with either exits 2
with one line (never a traceback) or starts and stops cleanly on SIGINT.

In-process (fast): hypothesis builds valid scenario dicts and node parameter sets, then breaks
one entry at a time from a catalog of faults per key (out of range, wrong type, unknown choice,
unknown name, bad expression, inconsistent masses, positions off the domain or the edge), or
replaces entries with arbitrary values. :func:`hazard_core.scenario.scenario_from_dict` must
return a Scenario or raise ScenarioError naming the key; :func:`hazard_msgs_py.params.resolve`
must return or raise ParameterError / HazardCoreError naming the key, never another exception.
A few generated cases go through real node processes.

Hypothesis runs derandomized (the same examples on every run), without an example database,
with bounded example counts: the whole file takes well under a minute.

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_reliability_params.py
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from conftest import set_key
from graph_helpers import START_LINES, Launcher
from hazard_core.errors import HazardCoreError, ScenarioError
from hazard_core.expr import CONSTANTS, FUNCTIONS, VARIABLES
from hazard_core.scenario import (
    COUPLINGS,
    DIRECTION_LAWS,
    EDGES,
    GRADIENTS,
    NEUTRAL_LAWS,
    POLICIES,
    SCHEMES,
    SENSOR_MODELS,
    VEHICLES,
    Scenario,
    flatten,
    load_scenario,
    scenario_from_dict,
)
from hazard_msgs_py.params import CHOICES, NODE_DEFAULTS, ParameterError, resolve

FAST = settings(derandomize=True, database=None, deadline=None, max_examples=100,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
"""In-process properties of the scenario schema (a few ms an example)."""
RESOLVE = settings(FAST, max_examples=60)
"""In-process properties of resolve() (25 ms an example: it loads the paper base)."""
NODES = ("plant", "observer", "guidance")

# ---------------------------------------------------------------------------------------------
# Valid scenarios
# ---------------------------------------------------------------------------------------------

NAMES = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,7}", fullmatch=True)
UNIT = st.floats(0.0, 1.0)


def _fraction(lo: float = 0.01, hi: float = 0.99) -> st.SearchStrategy[float]:
    return st.floats(lo, hi)


@st.composite
def valid_scenarios(draw: st.DrawFn) -> dict[str, Any]:
    """A complete, valid scenario dict: small meshes, 1-3 sensors (the first is sensor_0),
    every choice and both boundary kinds, masses inside Def. 3 and the Table II band."""
    lx, ly = draw(st.floats(0.1, 10.0)), draw(st.floats(0.1, 10.0))
    robin = {side: draw(st.booleans()) for side in ("top", "right")}
    boundary: dict[str, Any] = {"left": {"type": "dirichlet"}, "bottom": {"type": "dirichlet"}}
    for side, is_robin in robin.items():
        boundary[side] = ({"type": "robin", "b": draw(st.floats(-2.0, 2.0)),
                           "c": draw(st.floats(-2.0, 0.0)), "f": draw(st.sampled_from(
                               ["0.0", "sin(t)", "exp(-t)"]))}
                          if is_robin else {"type": "dirichlet"})
    t_end = draw(st.floats(0.05, 20.0))
    m_max = draw(st.floats(0.01, 100.0))
    m_thresh = m_max * draw(_fraction(0.05, 0.95))
    eps = min(m_thresh, m_max - m_thresh) * draw(_fraction())
    names = ["sensor_0", *draw(st.lists(NAMES.filter(lambda n: n != "sensor_0"), max_size=2,
                                        unique=True))]
    sensors: dict[str, Any] = {}
    for name in names:
        edge = draw(st.sampled_from(["interior"] + [e for e in ("top", "right") if robin[e]]))
        x, y = draw(UNIT) * lx, draw(UNIT) * ly
        if edge == "top":
            y = ly
        if edge == "right":
            x = lx
        spec: dict[str, Any] = {
            "edge": edge, "position": [x, y],
            "model": draw(st.sampled_from(SENSOR_MODELS)) if edge == "interior" else "dirac",
            "sigma": draw(st.floats(0.005, 1.0)),
            "vehicle": {"model": draw(st.sampled_from(VEHICLES)),
                        "v_max": draw(st.floats(0.01, 10.0)),
                        "time_constant": draw(st.floats(0.01, 10.0)),
                        "max_accel": draw(st.floats(0.01, 10.0))}}
        if draw(st.booleans()):
            spec["guidance"] = {"policy": draw(st.sampled_from(POLICIES))}
        sensors[name] = spec
    return {
        "name": draw(NAMES), "description": draw(st.text(max_size=20)),
        "parameters": {"amp": draw(st.floats(0.0, 10.0))},
        "domain": {"lx": lx, "ly": ly},
        "mesh": {"nx": draw(st.integers(2, 12)), "ny": draw(st.integers(2, 12)),
                 "quadrature": draw(st.integers(1, 10))},
        "pde": {"diffusion_x": draw(st.floats(1e-3, 10.0)),
                "diffusion_y": draw(st.sampled_from(["0.01*(1 + 0.5*sin(pi*x/lx))", "0.1"])),
                "advection_x": draw(st.floats(-10.0, 10.0)),
                "advection_y": draw(st.floats(-10.0, 10.0)),
                "reaction": draw(st.floats(-1.0, 10.0)),
                "source_b": draw(st.sampled_from(
                    ["0.0", "amp*exp(-((x - 0.5*lx)**2 + (y - 0.5*ly)**2)/0.05)"])),
                "source_f": draw(st.sampled_from(["exp(-0.4*t)", "1.0", "heaviside(t - 1)"])),
                "initial": draw(st.sampled_from(["0.0", "sin(pi*x/lx)*sin(pi*y/ly)"]))},
        "boundary": boundary,
        "time": {"t_end": t_end, "dt": t_end / draw(st.integers(1, 1000)),  # whole steps
                 "scheme": draw(st.sampled_from(SCHEMES))},
        "observer": {"kappa_interior": draw(st.floats(0.1, 1e3)),
                     "kappa_top": draw(st.floats(0.1, 1e3)),
                     "kappa_right": draw(st.floats(0.1, 1e3)),
                     "initial": "0.0", "model_source": draw(st.booleans())},
        "guidance": {"policy": draw(st.sampled_from(POLICIES)), "m_max": m_max,
                     "m_thresh": m_thresh, "eps": eps,
                     "neutral": draw(st.sampled_from(NEUTRAL_LAWS)),
                     "neutral_speed_factor": draw(st.floats(0.01, 1.0)),
                     "direction": draw(st.sampled_from(DIRECTION_LAWS)),
                     "gradient": draw(st.sampled_from(GRADIENTS)),
                     "mass_coupling": draw(st.sampled_from(COUPLINGS))},
        "sensors": sensors,
    }


# ---------------------------------------------------------------------------------------------
# Faults: one entry broken, and the key the error must name
# ---------------------------------------------------------------------------------------------

ANY_TEXT = st.text(max_size=12)
NOT_A_NUMBER = st.one_of(ANY_TEXT, st.booleans(), st.none(), st.lists(st.floats(), max_size=2))
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def not_positive() -> st.SearchStrategy[Any]:
    return st.one_of(st.floats(max_value=0.0, allow_infinity=True), NON_FINITE, NOT_A_NUMBER)


def bad_int(lo: int, hi: int) -> st.SearchStrategy[Any]:
    return st.one_of(st.integers(max_value=lo - 1), st.integers(min_value=hi + 1),
                     st.floats(lo + 0.1, hi - 0.1), st.booleans(), ANY_TEXT, st.none())


def not_one_of(choices: tuple[str, ...]) -> st.SearchStrategy[Any]:
    return st.one_of(ANY_TEXT.filter(lambda s: s not in choices), st.integers(), st.none(),
                     st.booleans())


BAD_EXPRESSIONS = st.sampled_from(["x +", "__import__('os')", "z", "foo(x)", "sin", "x > 0",
                                   "[x]", "log(x - 1e9)", "1/(x - x)", "sqrt(-1 - x*x)"])


@dataclass(frozen=True)
class Fault:
    """Break ``path`` of a scenario dict with a value from ``values``; the error names
    ``path`` (``{s}`` is a sensor name drawn from the scenario)."""

    path: str
    values: Callable[[dict[str, Any]], st.SearchStrategy[Any]]
    when: Callable[[dict[str, Any], str], bool] = lambda d, s: True


def _g(d: dict[str, Any]) -> dict[str, Any]:
    return d["guidance"]


FAULTS: tuple[Fault, ...] = (
    Fault("name", lambda d: st.one_of(st.integers(), st.none(), st.booleans())),
    Fault("domain.lx", lambda d: not_positive()),
    Fault("domain.ly", lambda d: not_positive()),
    Fault("mesh.nx", lambda d: bad_int(2, 2000)),
    Fault("mesh.ny", lambda d: bad_int(2, 2000)),
    Fault("mesh.quadrature", lambda d: bad_int(1, 10)),
    Fault("pde.diffusion_x", lambda d: st.one_of(BAD_EXPRESSIONS, st.sampled_from(
        ["-1.0", "0.0", "x - 0.5*lx"]), st.booleans(), st.none())),
    Fault("pde.reaction", lambda d: BAD_EXPRESSIONS),
    Fault("pde.source_f", lambda d: st.one_of(BAD_EXPRESSIONS, st.just("x + t"))),
    Fault("pde.initial", lambda d: BAD_EXPRESSIONS),
    Fault("boundary.top.type", lambda d: not_one_of(("dirichlet", "robin"))),
    Fault("boundary.top.b", lambda d: st.just(1.0),
          when=lambda d, s: d["boundary"]["top"]["type"] == "dirichlet"),
    Fault("time.t_end", lambda d: not_positive()),
    Fault("time.dt", lambda d: st.one_of(not_positive(), st.floats(
        min_value=d["time"]["t_end"], exclude_min=True, allow_infinity=True))),
    Fault("time.scheme", lambda d: not_one_of(SCHEMES)),
    Fault("observer.kappa_interior", lambda d: not_positive()),
    Fault("observer.kappa_right", lambda d: not_positive()),
    Fault("observer.model_source", lambda d: st.one_of(st.integers(), ANY_TEXT, st.none())),
    Fault("guidance.policy", lambda d: not_one_of(POLICIES)),
    Fault("guidance.m_max", lambda d: not_positive()),
    Fault("guidance.m_thresh", lambda d: st.one_of(not_positive(), st.floats(
        min_value=_g(d)["m_max"], exclude_min=True, allow_infinity=True))),
    Fault("guidance.eps", lambda d: st.one_of(
        st.floats(max_value=0.0), NON_FINITE, NOT_A_NUMBER,
        st.floats(min_value=min(_g(d)["m_thresh"], _g(d)["m_max"] - _g(d)["m_thresh"])))),
    Fault("guidance.neutral_speed_factor", lambda d: st.one_of(
        not_positive(), st.floats(min_value=1.0, exclude_min=True, allow_infinity=True))),
    Fault("guidance.direction", lambda d: not_one_of(DIRECTION_LAWS)),
    Fault("guidance.mass_coupling", lambda d: not_one_of(COUPLINGS)),
    Fault("sensors.{s}.edge", lambda d: not_one_of(EDGES)),
    Fault("sensors.{s}.position", lambda d: st.one_of(
        st.tuples(st.floats(min_value=d["domain"]["lx"], exclude_min=True), UNIT).map(list),
        st.tuples(UNIT, st.floats(max_value=0.0, exclude_max=True)).map(list),
        st.lists(UNIT, min_size=3, max_size=3), st.lists(UNIT, max_size=1),
        st.lists(ANY_TEXT, min_size=2, max_size=2), st.just([math.nan, 0.5]), ANY_TEXT)),
    Fault("sensors.{s}.model", lambda d: not_one_of(SENSOR_MODELS)),
    Fault("sensors.{s}.sigma", lambda d: not_positive()),
    Fault("sensors.{s}.vehicle.model", lambda d: not_one_of(VEHICLES)),
    Fault("sensors.{s}.vehicle.v_max", lambda d: not_positive()),
    Fault("sensors.{s}.vehicle.max_accel", lambda d: not_positive()),
    Fault("sensors.{s}.guidance.eps", lambda d: st.floats(max_value=0.0)),
)
RESERVED = sorted({*VARIABLES, *CONSTANTS, *FUNCTIONS})


@st.composite
def broken(draw: st.DrawFn, base: st.SearchStrategy[dict[str, Any]] | None = None,
           sensors: bool = True) -> tuple[dict[str, Any], str, Any]:
    """(a valid scenario with one fault, the dotted key the error must name, the value)."""
    data = draw(base if base is not None else valid_scenarios())
    sensor = draw(st.sampled_from(sorted(data["sensors"])))
    kind = draw(st.sampled_from(("value", "unknown_key", "reserved_name")))
    if kind == "unknown_key":
        section = draw(st.sampled_from(("", "domain", "mesh", "pde", "time", "observer",
                                        "guidance", "boundary.top", f"sensors.{sensor}",
                                        f"sensors.{sensor}.vehicle")))
        node = data
        for part in filter(None, section.split(".")):
            node = node[part]
        known = set(node) | {"rationale", "parameters", "vehicle", "guidance", "left", "bottom",
                             "right", "top", "type", "b", "c", "f", "sigma", "model", "edge",
                             "position", "name", "description"}
        name = draw(st.from_regex(r"[a-z][a-z_]{0,9}", fullmatch=True).filter(
            lambda n: n not in known))
        path = f"{section}.{name}" if section else name
        return set_key(data, path, 1.0), path, 1.0
    if kind == "reserved_name":
        path = f"parameters.{draw(st.sampled_from(RESERVED))}"
        return set_key(data, path, 1.0), path, 1.0
    faults = [f for f in FAULTS if f.when(data, sensor)
              and (sensors or not f.path.startswith("sensors."))]
    fault = draw(st.sampled_from(faults))
    value = draw(fault.values(data))
    path = fault.path.format(s=sensor)
    return set_key(data, path, value), path, value


def _assert_one_line_naming(exc: BaseException, key: str) -> None:
    """One line that names ``key`` in quotes, or the part of it that is wrong (an unknown
    ``boundary.front.b`` is reported as the unknown side ``'boundary.front'``)."""
    text = str(exc)
    assert "\n" not in text, f"not one line: {text!r}"
    parts = key.split(".")
    named = [".".join(parts[:n]) for n in range(len(parts), min(len(parts), 2) - 1, -1)]
    assert any(f"'{k}'" in text for k in named), f"the error should name '{key}': {text}"


# ---------------------------------------------------------------------------------------------
# 1. Scenario schema
# ---------------------------------------------------------------------------------------------


@FAST
@given(valid_scenarios())
def test_every_valid_scenario_is_accepted_and_round_trips(data: dict[str, Any]) -> None:
    scn = scenario_from_dict(data)
    assert isinstance(scn, Scenario)
    assert [s.name for s in scn.sensors] == list(data["sensors"])
    assert scenario_from_dict(scn.to_dict()) == scn


@FAST
@given(broken())
def test_one_bad_entry_is_a_scenario_error_naming_its_key(
        case: tuple[dict[str, Any], str, Any]) -> None:
    data, key, value = case
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert info.value.key == key, f"{key} = {value!r} reported as {info.value}"
    _assert_one_line_naming(info.value, key)


JSON = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(),
                              st.text(max_size=8)),
                    lambda inner: st.one_of(st.lists(inner, max_size=3),
                                            st.dictionaries(st.text(max_size=5), inner,
                                                            max_size=3)),
                    max_leaves=6)


@FAST
@given(valid_scenarios(), st.data())
def test_any_values_give_a_scenario_or_a_scenario_error(data: dict[str, Any],
                                                        pick: st.DataObject) -> None:
    flat = flatten(data)
    keys = pick.draw(st.lists(st.sampled_from(sorted(flat)), min_size=1, max_size=3,
                              unique=True))
    for key in keys:
        data = set_key(data, key, pick.draw(JSON))
    try:
        scenario_from_dict(data)
    except ScenarioError as exc:
        _assert_one_line_naming(exc, exc.key)


# ---------------------------------------------------------------------------------------------
# 2. Node parameters (hazard_msgs_py.params.resolve, what runtime.configure calls)
# ---------------------------------------------------------------------------------------------

ROS_SCALAR = st.one_of(st.booleans(), st.integers(-(2**63), 2**63 - 1), st.floats(),
                       st.text(max_size=10))
ROS_VALUE = st.one_of(ROS_SCALAR, st.lists(st.booleans(), max_size=3),
                      st.lists(st.integers(-10, 10), max_size=3),
                      st.lists(st.floats(), max_size=3), st.lists(st.text(max_size=4), max_size=3))
"""What rclpy can hand a node as a parameter value (no None, no nesting)."""


def _ros(value: Any) -> bool:
    if isinstance(value, list):
        return len({type(v) for v in value}) <= 1 and all(_ros(v) for v in value) \
            and not any(isinstance(v, list) for v in value)
    return isinstance(value, bool | int | float | str) and (
        not isinstance(value, int) or -(2**63) <= value < 2**63)


@st.composite
def node_settings(draw: st.DrawFn, node: str) -> dict[str, Any]:
    if node != "plant":
        return {}
    out = {"mode": draw(st.sampled_from(CHOICES["mode"])),
           "rate": draw(st.floats(1e-3, 1000.0)),
           "command_timeout": draw(st.floats(1e-3, 100.0)),
           "odom_every": draw(st.integers(1, 1_000_000)),
           "min_clock_subscribers": draw(st.integers(0, 1000))}
    return {k: v for k, v in out.items() if draw(st.booleans())}


@st.composite
def valid_overrides(draw: st.DrawFn) -> tuple[str, dict[str, Any]]:
    """(node, overrides): node settings and a whole valid scenario as flat parameters over
    the paper base (its sensor_0 is replaced, field by field)."""
    node = draw(st.sampled_from(NODES))
    scenario = flatten(draw(valid_scenarios()))
    return node, {**draw(node_settings(node)), **scenario}


@RESOLVE
@given(valid_overrides())
def test_every_valid_parameter_set_resolves(case: tuple[str, dict[str, Any]]) -> None:
    node, overrides = case
    scn, settings_ = resolve(node, overrides)
    assert set(settings_) == set(NODE_DEFAULTS[node])
    for key, value in overrides.items():
        if key in settings_:
            assert settings_[key] == value
    assert scn.time.t_end == overrides["time.t_end"]
    assert {s.name for s in scn.sensors} >= {k.split(".")[1] for k in overrides
                                            if k.startswith("sensors.")}


SETTING_FAULTS: dict[str, st.SearchStrategy[Any]] = {
    "mode": not_one_of(CHOICES["mode"]).filter(_ros),
    "rate": st.one_of(st.floats(max_value=0.0), st.floats(min_value=1000.0, exclude_min=True),
                      NON_FINITE, ANY_TEXT, st.booleans(), st.lists(st.floats(), max_size=2)),
    "command_timeout": st.one_of(st.floats(max_value=0.0), NON_FINITE, ANY_TEXT,
                                 st.booleans()),
    "odom_every": st.one_of(st.integers(max_value=0), st.integers(min_value=1_000_001),
                            st.floats(1.5, 10.0), st.booleans(), ANY_TEXT),
    "min_clock_subscribers": st.one_of(st.integers(max_value=-1), st.integers(min_value=1001),
                                       st.floats(0.5, 10.0), st.booleans()),
}
UNKNOWN_NAMES = st.one_of(
    st.from_regex(r"[a-z][a-z_]{0,9}", fullmatch=True).filter(
        lambda n: n not in {"mode", "rate", "name", "description", "scenario",
                            "use_sim_time", "command_timeout", "odom_every"}),
    st.sampled_from(["mesh.n", "time.steps", "sensors.sensor_0.speed", "guidance.epsilon",
                     "boundary.front.b", "observer.kappa", "sensors.sensor_0.vehicle.vmax"]))


@st.composite
def bad_overrides(draw: st.DrawFn) -> tuple[str, dict[str, Any], str]:
    """(node, overrides, the parameter the error must name): one bad node setting, a setting
    the node does not have, an unknown name, a scenario fault over the paper base, or times
    the integer-ns stamps cannot carry."""
    node = draw(st.sampled_from(NODES))
    kind = draw(st.sampled_from(("setting", "unknown", "scenario", "stamps")))
    good = draw(node_settings(node))
    if kind == "setting":
        key = draw(st.sampled_from(sorted(SETTING_FAULTS)))
        return node, {**good, key: draw(SETTING_FAULTS[key])}, key
    if kind == "unknown":
        key = draw(UNKNOWN_NAMES)
        return node, {**good, key: draw(ROS_SCALAR)}, key
    if kind == "stamps":
        if draw(st.booleans()):
            return node, {"time.t_end": 1e-3, "time.dt": draw(st.floats(1e-15, 4e-10))}, \
                "time.dt"
        return node, {"time.t_end": draw(st.floats(2.2e9, 1e12)), "time.dt": 1.0}, "time.t_end"
    paper = st.just(load_scenario("paper").to_dict())
    _, key, value = draw(broken(base=paper).filter(lambda c: _ros(c[2])))
    return node, {**good, key: value}, key


@RESOLVE
@given(bad_overrides())
def test_one_bad_parameter_is_an_error_naming_it(case: tuple[str, dict[str, Any], str]) -> None:
    node, overrides, key = case
    with pytest.raises((ParameterError, HazardCoreError)) as info:
        resolve(node, overrides)
    _assert_one_line_naming(info.value, key)


SPEC_KEYS = sorted({k for k in flatten(scenario_from_dict({}).to_dict()) if k != "rationale"}
                   | {"mode", "rate", "command_timeout", "odom_every", "min_clock_subscribers",
                      "scenario", "parameters.k", "sensors.extra.edge",
                      "sensors.sensor_0.guidance.m_max", "boundary.top.c"})


@RESOLVE
@given(st.sampled_from(NODES), st.dictionaries(st.sampled_from(SPEC_KEYS), ROS_VALUE,
                                               min_size=1, max_size=3))
def test_any_parameter_values_resolve_or_raise_an_error_naming_a_parameter(
        node: str, overrides: dict[str, Any]) -> None:
    try:
        resolve(node, overrides)
    except (ParameterError, HazardCoreError) as exc:
        text = str(exc)
        assert "\n" not in text, text
        assert re.search(r"'[^']+'", text), f"names no parameter: {text}"


# ---------------------------------------------------------------------------------------------
# 3. Real node processes
# ---------------------------------------------------------------------------------------------

PROCS = settings(derandomize=True, database=None, deadline=None, max_examples=3,
                 phases=[Phase.explicit, Phase.generate],
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow])
"""Node processes: three generated cases per node (about 1 s each), no shrinking (a failure
reports the case as generated, which keeps a failing run bounded too)."""


def _literal(value: Any) -> str:
    """A ``-p name:=value`` literal that rcl parses back to ``value``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_literal(v) for v in value) + "]"
    return str(value)


ROS_LITERAL_FAULTS = st.one_of(
    st.tuples(st.just("mesh.nx"), st.one_of(st.integers(-5, 1), st.integers(2001, 9999))),
    st.tuples(st.just("guidance.eps"), st.sampled_from([-0.5, 0.0, 2.5, 7.0])),
    st.tuples(st.just("time.scheme"), st.sampled_from(["rk4", "euler", "bdf3"])),
    st.tuples(st.just("time.dt"), st.sampled_from([0.0, -0.01, 20.0, 1e-12])),
    st.tuples(st.just("sensors.sensor_0.position"), st.sampled_from([[1.5, 0.5], [0.5, -0.1]])),
    st.tuples(st.just("odom_every"), st.integers(-3, 0)),
    st.tuples(st.just("rate"), st.sampled_from([-1.0, 0.0, 1001.0, math.inf])),
    st.tuples(st.just("use_sim_time"), st.integers(0, 9)),
    st.tuples(st.from_regex(r"zz[a-z]{1,5}", fullmatch=True), st.integers(0, 9)),
)


@pytest.mark.ros
@pytest.mark.parametrize("node", NODES)
@PROCS
@given(fault=ROS_LITERAL_FAULTS)
def test_a_node_with_a_bad_parameter_exits_2_with_one_line(
        domain_id: int, launcher: Launcher, node: str, fault: tuple[str, Any]) -> None:
    key, value = fault
    proc = launcher.node(node, domain_id, ["-p", f"{key}:={_literal(value)}"])
    code = proc.wait(60.0)
    err = proc.stderr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, f"{node} -p {key}:={_literal(value)}: exit {code}; stderr:\n{err}"
    assert "Traceback" not in err, err
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    assert lines[0].startswith(f"{node}: error: "), lines[0]
    assert f"'{key}'" in lines[0], f"the line should name '{key}': {lines[0]}"


@st.composite
def valid_node_start(draw: st.DrawFn, node: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(a valid scenario for the ``scenario`` parameter's file, overrides of ``node`` on top:
    its settings and a few scenario entries)."""
    data = draw(valid_scenarios())
    over: dict[str, Any] = {"time.t_end": data["time"]["t_end"] * draw(st.integers(1, 2)),
                            "guidance.policy": draw(st.sampled_from(POLICIES)),
                            "sensors.extra.vehicle.model": draw(st.sampled_from(VEHICLES))}
    over.update(draw(node_settings(node)))
    return data, over


@pytest.mark.ros
@pytest.mark.parametrize("node", NODES)
@PROCS
@given(data=st.data())
def test_a_node_with_valid_parameters_starts_and_stops_on_sigint(
        domain_id: int, launcher: Launcher, tmp_path: Path, node: str,
        data: st.DataObject) -> None:
    scenario, overrides = data.draw(valid_node_start(node))
    path = tmp_path / f"valid_{len(launcher.procs)}.yaml"
    path.write_text(yaml.safe_dump(scenario, sort_keys=False))
    overrides["scenario"] = str(path)
    resolve(node, overrides)  # the in-process verdict first: valid
    args = [a for k, v in overrides.items() for a in ("-p", f"{k}:={_literal(v)}")]
    proc = launcher.node(node, domain_id, args)
    proc.wait_for_output(START_LINES[node])
    proc.interrupt()
    code = proc.wait(10.0)
    assert code == 0, f"{node} exit {code} on SIGINT; output:\n{proc.output()[-2000:]}"
    assert "Traceback" not in proc.output()
    said = proc.stderr().lower().replace("/observer/error", "")  # a topic name, not a failure
    assert "error" not in said, proc.stderr()
