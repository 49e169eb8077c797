"""ROS parameters of the three nodes, declared in one place.

Every scenario entry is a ROS parameter named by its dotted key (``mesh.nx``,
``sensors.sensor_0.vehicle.v_max``, ``parameters.source_x``); node settings (``mode``,
``rate``, ...) sit beside them. The parameter ``scenario`` names the base scenario (``paper`` or
a YAML path); a ``--params-file`` or ``-p`` overrides any entry of it, and may add sensors and
named parameters. All of it is validated by hazard_core into one frozen Scenario before a node
builds anything. Descriptors carry description, units, ranges and read_only (scenario entries
are read-only: the model is factored once at start).

``python -m hazard_msgs_py.params`` prints the parameter table of the README;
``python -m hazard_msgs_py.params --yaml paper`` prints a params file for a scenario.
"""

from __future__ import annotations

import argparse
import fnmatch
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from hazard_core.errors import HazardCoreError
from hazard_core.scenario import Scenario, flatten, load_scenario, scenario_from_dict, unflatten
from hazard_msgs_py.exceptions import HazardMsgsError


class ParameterError(HazardMsgsError, ValueError):
    """A parameter that cannot be used: names it, its value and what is allowed."""


@dataclass(frozen=True)
class Spec:
    """Description of one parameter (or a pattern of them, ``*`` for a sensor/constant name)."""

    pattern: str
    description: str
    units: str = ""
    lo: int | float | None = None
    hi: int | float | None = None
    read_only: bool = True


# Scenario entries. The order is the README's.
SCENARIO_SPECS: tuple[Spec, ...] = (
    Spec("scenario", "Base scenario: 'paper' or a scenario YAML path; entries below override it"),
    Spec("name", "Scenario name (reports)"),
    Spec("description", "Scenario description"),
    Spec("parameters.*", "Named constant usable in the scenario's expressions"),
    Spec("domain.lx", "Domain length in x", "m", 0.0, math.inf),
    Spec("domain.ly", "Domain length in y", "m", 0.0, math.inf),
    Spec("mesh.nx", "Bilinear elements in x (20 splines after Dirichlet = 21)", "", 2, 2000),
    Spec("mesh.ny", "Bilinear elements in y", "", 2, 2000),
    Spec("mesh.quadrature", "Gauss points per axis per element", "", 1, 10),
    Spec("mesh.stabilization", "none (the paper's plain Galerkin) or supg (streamline upwind), "
         "for plant and estimator alike"),
    Spec("pde.diffusion_x", "Diffusion coefficient in x, expression of (x, y)", "m^2/s"),
    Spec("pde.diffusion_y", "Diffusion coefficient in y, expression of (x, y)", "m^2/s"),
    Spec("pde.advection_x", "Coefficient of u_x on the right-hand side, expression of (x, y)",
         "m/s"),
    Spec("pde.advection_y", "Coefficient of u_y on the right-hand side, expression of (x, y)",
         "m/s"),
    Spec("pde.reaction", "r in the term -r u, expression of (x, y)", "1/s"),
    Spec("pde.source_b", "Source distribution b(x, y)", "u/s"),
    Spec("pde.source_f", "Source signal f(t)", ""),
    Spec("pde.initial", "True initial condition u(0, x, y)", "u"),
    Spec("boundary.*.type", "Side condition: dirichlet (u = 0) or robin (du/dn = b f + c u)"),
    Spec("boundary.*.b", "Robin actuator distribution b along the side", "u/m"),
    Spec("boundary.*.c", "Robin coefficient c along the side", "1/m"),
    Spec("boundary.*.f", "Robin control signal f(t)", ""),
    Spec("time.t_end", "Simulated duration", "s", 0.0, math.inf),
    Spec("time.dt", "Time step", "s", 0.0, math.inf),
    Spec("time.scheme", "Implicit scheme: bdf2, backward_euler or crank_nicolson"),
    Spec("time.seed", "Seed of every random draw of a run (sensor noise)", "", 0, 2**32 - 1),
    Spec("observer.kappa_interior", "Interior kernel gain kappa_I (eq. 6)", "1/s", 0.0, math.inf),
    Spec("observer.kappa_top", "Top boundary kernel gain kappa_T (eq. 6)", "1/s", 0.0, math.inf),
    Spec("observer.kappa_right", "Right boundary kernel gain kappa_R (eq. 6)", "1/s", 0.0,
         math.inf),
    Spec("observer.initial", "Estimator initial condition u_hat(0, x, y)", "u"),
    Spec("observer.model_source", "Whether the estimator's model includes the source b f"),
    Spec("observer.kind", "Estimator: luenberger (eqs. 5-6) or kalman"),
    Spec("observer.process_noise", "Process-noise variance rate of the covariance model",
         "u^2/s", 0.0, math.inf),
    Spec("observer.process_correlation", "Correlation length of the process noise", "m", 0.0,
         math.inf),
    Spec("observer.initial_variance", "Prior variance of the initial estimate", "u^2", 0.0,
         math.inf),
    Spec("guidance.policy", "binary (Table I), ternary (Table II), or the baselines static and "
         "lawnmower"),
    Spec("guidance.m_max", "Maximum mass (Def. 2)", "u s", 0.0, math.inf),
    Spec("guidance.m_thresh", "Threshold mass (Def. 3)", "u s", 0.0, math.inf),
    Spec("guidance.eps", "Neutral band half-width (Table II)", "u s", 0.0, math.inf),
    Spec("guidance.neutral", "Neutral motion: level_set or slow"),
    Spec("guidance.neutral_speed_factor", "Speed factor of the slow neutral motion", "", 0.0, 1.0),
    Spec("guidance.direction", "Direction law: sign (per axis) or unit (eq. 11)"),
    Spec("guidance.gradient", "Error gradient at the sensor: element or smoothed"),
    Spec("guidance.mass_coupling", "Modes from each sensor's mass or the collective mean"),
    Spec("guidance.information", "Information measure: error (needs truth), variance, gain or "
         "weighted"),
    Spec("guidance.averse", "Averse motion: down the information measure, or down the estimated "
         "concentration (hazard)"),
    Spec("guidance.lawnmower_spacing", "Track spacing of the lawnmower baseline", "m", 0.0,
         math.inf),
    Spec("guidance.dose", "What a reading adds to the dose: signed (the paper's integral) or "
         "positive (its positive part; a concentration cannot be negative)"),
    Spec("sensors.*.edge", "interior, top or right"),
    Spec("sensors.*.position", "Start [x, y]", "m"),
    Spec("sensors.*.model", "Sensor model: dirac (eq. 4) or gaussian (eq. 3)"),
    Spec("sensors.*.sigma", "Gaussian kernel standard deviation", "m", 0.0, math.inf),
    Spec("sensors.*.noise", "Standard deviation of a reading's Gaussian noise", "u", 0.0,
         math.inf),
    Spec("sensors.*.vehicle.model", "kinematic or inertial"),
    Spec("sensors.*.vehicle.v_max", "Maximum speed per axis", "m/s", 0.0, math.inf),
    Spec("sensors.*.vehicle.time_constant", "Inertial velocity time constant", "s", 0.0, math.inf),
    Spec("sensors.*.vehicle.max_accel", "Inertial acceleration bound per axis", "m/s^2", 0.0,
         math.inf),
    Spec("sensors.*.guidance.*", "Per-sensor override of a guidance.* entry"),
)

NODE_SPECS: dict[str, tuple[Spec, ...]] = {
    "plant": (
        Spec("mode", "lockstep (step once every sensor's command for the step is in) or "
             "realtime (wall timer)"),
        Spec("rate", "Realtime: simulated seconds per wall second", "", 0.0, 1000.0,
             read_only=False),
        Spec("command_timeout", "Realtime: a command older than this stops the vehicle", "s",
             0.0, math.inf),
        Spec("odom_every", "Publish odometry every N steps", "", 1, 1000000),
        Spec("min_clock_subscribers", "Start only once this many nodes subscribe /clock "
             "(hazard run: 3, the observer, the guidance and its monitor)", "", 0, 1000),
        Spec("peer_timeout", "Lockstep: exit 1 when a sensor's command has not come for this "
             "long (0: wait for ever)", "s", 0.0, math.inf),
        Spec("wait_log_period", "Lockstep: while a command is missing, say so this often", "s",
             0.0, math.inf),
    ),
    "observer": (),
    "guidance": (
        Spec("state_file", "Keep each sensor's mass and mode here after every step and resume "
             "from it on start ('': none)"),
    ),
}
NODE_DEFAULTS: dict[str, dict[str, Any]] = {
    "plant": {"mode": "lockstep", "rate": 1.0, "command_timeout": 0.5, "odom_every": 1,
              "min_clock_subscribers": 0, "peer_timeout": 0.0, "wait_log_period": 5.0},
    "observer": {},
    "guidance": {"state_file": ""},
}
CHOICES: dict[str, tuple[str, ...]] = {"mode": ("lockstep", "realtime")}
ZERO_ALLOWED = frozenset({"peer_timeout"})
"""Float settings whose lower bound is allowed itself (0 = off)."""
ROS_BUILTIN = ("use_sim_time", "start_type_description_service")


def spec_for(name: str, node: str) -> Spec | None:
    """The Spec describing parameter ``name`` of ``node``, or None if it is not ours."""
    for s in (*NODE_SPECS.get(node, ()), *SCENARIO_SPECS):
        if fnmatch.fnmatchcase(name, s.pattern):
            depth_differs = name.count(".") != s.pattern.count(".")
            if "*" in s.pattern and depth_differs and not s.pattern.endswith(".*"):
                continue
            return s
    return None


def _plain(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def resolve(node: str, overrides: Mapping[str, Any]) -> tuple[Scenario, dict[str, Any]]:
    """Validate the overrides of ``node`` into (scenario, node settings).

    Raises ParameterError (unknown name, bad node setting) or HazardCoreError (bad scenario).
    """
    if node not in NODE_SPECS:
        raise ParameterError(f"unknown node {node!r}: allowed {', '.join(NODE_SPECS)}")
    unknown = [k for k in overrides if k not in ROS_BUILTIN and spec_for(k, node) is None]
    if unknown:
        raise ParameterError(
            f"unknown parameter '{unknown[0]}' for the {node} node: allowed the scenario "
            f"entries and {', '.join(NODE_DEFAULTS[node]) or 'no node settings'} "
            "(python -m hazard_msgs_py.params lists them)")
    base = str(overrides.get("scenario", "paper"))
    data = load_scenario(base).to_dict()
    rationale = data.pop("rationale", {})
    flat = flatten(data)
    node_settings = dict(NODE_DEFAULTS[node])
    for key, value in overrides.items():
        if key in ROS_BUILTIN or key == "scenario":
            continue
        if key in node_settings:
            node_settings[key] = _check_setting(node, key, _plain(value))
        else:
            flat[key] = _plain(value)
    full = unflatten(flat)
    full["rationale"] = rationale
    scenario = scenario_from_dict(full)
    _check_stamps(scenario)
    return scenario, node_settings


_NS_PER_S = 1_000_000_000
_MAX_STAMP_NS = 2**31 * _NS_PER_S - 1  # builtin_interfaces/Time.sec is int32


def _check_stamps(scenario: Scenario) -> None:
    """The nodes stamp step k with k * dt in integer ns (builtin_interfaces/Time): dt must be
    at least 1 ns and the last stamp must fit in Time."""
    t = scenario.time
    dt_ns = round(t.dt * _NS_PER_S)
    if dt_ns < 1:
        raise ParameterError(f"parameter 'time.dt' = {t.dt!r}: allowed at least 1e-09 s "
                             "(stamps are integer nanoseconds)")
    if t.steps * dt_ns > _MAX_STAMP_NS:
        raise ParameterError(f"parameter 'time.t_end' = {t.t_end!r}: allowed at most "
                             f"{_MAX_STAMP_NS // _NS_PER_S} s (stamps are builtin_interfaces/"
                             "Time, whose sec is int32)")


def _check_setting(node: str, key: str, value: Any) -> Any:
    spec = spec_for(key, node)
    default = NODE_DEFAULTS[node][key]
    if isinstance(default, str) and key not in CHOICES:
        if not isinstance(value, str):
            raise ParameterError(f"parameter '{key}' = {value!r}: allowed a string")
        return value
    if key in CHOICES:
        if value not in CHOICES[key]:
            raise ParameterError(f"parameter '{key}' = {value!r}: allowed "
                                 + ", ".join(CHOICES[key]))
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"parameter '{key}' = {value!r}: allowed a number")
    if isinstance(default, int) and not isinstance(value, int):
        raise ParameterError(f"parameter '{key}' = {value!r}: allowed an integer")
    assert spec is not None
    lo = spec.lo if spec.lo is not None else -math.inf
    hi = spec.hi if spec.hi is not None else math.inf
    lo_ok = value >= lo if isinstance(default, int) or key in ZERO_ALLOWED else value > lo
    if not (lo_ok and value <= hi) or not math.isfinite(value):
        bracket = "[" if isinstance(default, int) or key in ZERO_ALLOWED else "("
        raise ParameterError(f"parameter '{key}' = {value!r}: allowed {bracket}{lo:g}, {hi:g}]")
    return type(default)(value)


def node_parameters(node: str, scenario: Scenario, settings: Mapping[str, Any],
                    base: str) -> dict[str, Any]:
    """All parameters a node declares: scenario entries (flat), its settings and ``scenario``."""
    out: dict[str, Any] = {"scenario": base}
    out.update(settings)
    data = scenario.to_dict()
    data.pop("rationale", None)
    out.update(flatten(data))
    return out


def params_yaml(scenario: Scenario, nodes: Sequence[str] = ("plant", "observer", "guidance"),
                base: str = "paper") -> str:
    """A ROS 2 params file (``/**: ros__parameters:``) holding the whole scenario."""
    data: dict[str, Any] = {"scenario": base}
    data.update(scenario.to_dict())
    data.pop("rationale", None)
    return yaml.safe_dump({"/**": {"ros__parameters": data}}, sort_keys=False, width=100)


def markdown_table(node_specs: Mapping[str, Sequence[Spec]] = NODE_SPECS) -> str:
    """The README's parameter table."""
    rows = ["| parameter | node | units | range | description |", "|---|---|---|---|---|"]

    def rng(s: Spec) -> str:
        if s.lo is None:
            return ""
        if isinstance(s.lo, int) and isinstance(s.hi, int):
            return f"[{s.lo}, {s.hi}]"
        if s.hi is None or math.isinf(s.hi):
            return f"[{s.lo:g}, inf)" if s.pattern in ZERO_ALLOWED else f"({s.lo:g}, inf)"
        return f"({s.lo:g}, {s.hi:g}]"

    for node, specs in node_specs.items():
        for s in specs:
            ro = "" if s.read_only else " (settable at run time)"
            rows.append(f"| `{s.pattern}` | {node} | {s.units} | {rng(s)} | "
                        f"{s.description}{ro} |")
    for s in SCENARIO_SPECS:
        rows.append(f"| `{s.pattern}` | all | {s.units} | {rng(s)} | {s.description} |")
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hazard_msgs_py.params")
    ap.add_argument("--yaml", metavar="SCENARIO", help="print a params file for a scenario")
    args = ap.parse_args(argv)
    if args.yaml:
        try:
            print(params_yaml(load_scenario(args.yaml), base=args.yaml), end="")
        except HazardCoreError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    print(markdown_table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
