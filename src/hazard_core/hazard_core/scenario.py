"""Scenarios: the whole problem as data, validated into frozen dataclasses.

A scenario is a nested mapping (a YAML file or a dict) with the sections ``domain``, ``mesh``,
``pde``, ``boundary``, ``time``, ``observer``, ``guidance`` and ``sensors``, plus ``name``,
``description`` and ``rationale`` (dotted key -> one-line reason for a value the paper leaves
open). :func:`load_scenario` takes ``"paper"`` (the shipped default) or a path. Every invalid
entry raises one :class:`~hazard_core.errors.ScenarioError` naming the dotted key, the value and
the allowed values. :meth:`Scenario.to_dict` gives the mapping back, so a scenario round-trips
through YAML and through flat ROS parameters (:func:`flatten` / :func:`unflatten`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from hazard_core.errors import ScenarioError
from hazard_core.expr import CONSTANTS, FUNCTIONS, VARIABLES, Expr, ExpressionError, parse

Side = Literal["left", "right", "bottom", "top"]
SIDES: tuple[Side, ...] = ("left", "right", "bottom", "top")
SCHEMES = ("backward_euler", "bdf2", "crank_nicolson")
POLICIES = ("binary", "ternary", "static", "lawnmower")
INFORMATION = ("error", "variance", "gain", "weighted")
AVERSE = ("information", "hazard")
DOSES = ("signed", "positive")
OBSERVER_KINDS = ("luenberger", "kalman")
STABILIZATIONS = ("none", "supg")
NEUTRAL_LAWS = ("level_set", "slow")
DIRECTION_LAWS = ("sign", "unit")
GRADIENTS = ("element", "smoothed")
COUPLINGS = ("individual", "collective")
EDGES = ("interior", "top", "right")
VEHICLES = ("kinematic", "inertial")
SENSOR_MODELS = ("dirac", "gaussian")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Domain:
    """The rectangle [0, lx] x [0, ly] (m)."""

    lx: float = 1.0
    ly: float = 1.0


@dataclass(frozen=True)
class MeshSpec:
    """Tensor-product mesh of nx x ny bilinear elements; ``quadrature`` Gauss points per axis."""

    nx: int = 21
    ny: int = 21
    quadrature: int = 4
    stabilization: str = "none"


@dataclass(frozen=True)
class BoundarySide:
    """One side of the rectangle.

    ``dirichlet``: u = 0. ``robin``: the outward normal derivative du/dn = b(s) f(t) + c(s) u,
    with s the coordinate along the side (x on top/bottom, y on left/right), as in eq. (1).
    """

    kind: Literal["dirichlet", "robin"] = "dirichlet"
    b: Expr = field(default_factory=lambda: parse(0.0, ()))
    c: Expr = field(default_factory=lambda: parse(0.0, ()))
    f: Expr = field(default_factory=lambda: parse(0.0, ()))


@dataclass(frozen=True)
class PdeSpec:
    """u_t = d/dx(dx du/dx) + d/dy(dy du/dy) + ax u_x + ay u_y - r u + b(x,y) f(t).

    Coefficients are expressions of (x, y); ``source_f`` of t; ``initial`` is u(0, x, y).
    """

    diffusion_x: Expr
    diffusion_y: Expr
    advection_x: Expr
    advection_y: Expr
    reaction: Expr
    source_b: Expr
    source_f: Expr
    initial: Expr


@dataclass(frozen=True)
class TimeSpec:
    """Simulated interval [0, t_end] (s), step dt (s), the implicit scheme, and the seed of
    every random draw of a run (sensor noise)."""

    t_end: float = 10.0
    dt: float = 0.01
    scheme: str = "bdf2"
    seed: int = 0

    @property
    def steps(self) -> int:
        return round(self.t_end / self.dt)


@dataclass(frozen=True)
class ObserverSpec:
    """Gains of the kernels of eq. (6), the estimator's initial condition, and whether the
    estimator's model includes the source b(x, y) f(t). Section VI calls it f_d, a
    disturbance, so by default the observer does not know it (``model_source: false``) and the
    error it leaves is what the sensors chase. The Robin sides' b f terms are known inputs of
    eq. (5) and are always in the estimator's model."""

    kappa_interior: float = 63.0
    kappa_top: float = 63.0
    kappa_right: float = 63.0
    initial: Expr = field(default_factory=lambda: parse(0.0, ()))
    model_source: bool = False
    kind: str = "luenberger"
    process_noise: float = 1.0
    process_correlation: float = 0.1
    initial_variance: float = 1.0


@dataclass(frozen=True)
class GuidanceSpec:
    """Mixed guidance settings (Tables I and II, eqs. (10)-(14)).

    Masses are in the units of the measurement times seconds.
    """

    policy: str = "ternary"
    m_max: float = 5.0
    m_thresh: float = 2.5
    eps: float = 1.0
    neutral: str = "level_set"
    neutral_speed_factor: float = 0.2
    direction: str = "sign"
    gradient: str = "element"
    mass_coupling: str = "individual"
    information: str = "error"
    averse: str = "information"
    lawnmower_spacing: float = 0.2
    dose: str = "signed"


@dataclass(frozen=True)
class VehicleSpec:
    """Vehicle platform. ``kinematic``: velocity = command, |v| <= v_max per axis (m/s).

    ``inertial``: velocity tracks the command with time constant ``time_constant`` (s) and
    acceleration bounded by ``max_accel`` (m/s^2) per axis.
    """

    model: str = "kinematic"
    v_max: float = 0.5
    time_constant: float = 0.2
    max_accel: float = 2.0


@dataclass(frozen=True)
class SensorSpec:
    """One mobile sensor: where it starts, which edge it lives on, its platform and policy."""

    name: str
    edge: str
    position: tuple[float, float]
    vehicle: VehicleSpec
    model: str
    sigma: float
    guidance: GuidanceSpec
    noise: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A complete, validated problem definition. Build with :func:`scenario_from_dict`."""

    name: str
    description: str
    domain: Domain
    mesh: MeshSpec
    pde: PdeSpec
    boundary: Mapping[str, BoundarySide]
    time: TimeSpec
    observer: ObserverSpec
    guidance: GuidanceSpec
    sensors: tuple[SensorSpec, ...]
    rationale: Mapping[str, str]
    source: Mapping[str, Any] = field(repr=False, compare=False, default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as the nested mapping it was built from (with defaults filled in)."""
        out: dict[str, Any] = _deepcopy(self.source)
        return out

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A new validated scenario with dotted keys replaced (``{"time.dt": 0.005}``).

        A key ``sensors.*.<rest>`` applies to every sensor.
        """
        data = self.to_dict()
        for key, value in overrides.items():
            parts = key.split(".")
            if len(parts) > 2 and parts[0] == "sensors" and parts[1] == "*":
                for name in data["sensors"]:
                    _set_path(data, ["sensors", name, *parts[2:]], value)
            else:
                _set_path(data, parts, value)
        return scenario_from_dict(data)

    def with_policy(self, policy: str) -> Scenario:
        """The same scenario with every sensor on ``policy`` (``binary`` or ``ternary``)."""
        overrides: dict[str, Any] = {"guidance.policy": policy}
        for s in self.sensors:
            if "policy" in self.source["sensors"][s.name].get("guidance", {}):
                overrides[f"sensors.{s.name}.guidance.policy"] = policy
        return self.with_overrides(overrides)


# --------------------------------------------------------------------------- reading helpers


def _deepcopy(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _deepcopy(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_deepcopy(v) for v in obj]
    return obj


def _set_path(data: dict[str, Any], parts: Sequence[str], value: Any) -> None:
    node: Any = data
    for i, p in enumerate(parts[:-1]):
        if not isinstance(node, dict):
            raise ScenarioError(".".join(parts[: i + 1]), node, "a mapping")
        node = node.setdefault(p, {})
    if not isinstance(node, dict):
        raise ScenarioError(".".join(parts[:-1]), node, "a mapping")
    node[parts[-1]] = value


class _Section:
    """Reads one mapping, tracking its dotted path, and rejects keys nobody read."""

    def __init__(self, data: Any, path: str, allowed: Sequence[str]) -> None:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ScenarioError(path or "<root>", data, "a mapping")
        unknown = [k for k in data if k not in allowed]
        if unknown:
            raise ScenarioError(
                self._key(path, str(unknown[0])), data[unknown[0]],
                f"known keys here: {', '.join(allowed)}",
            )
        self.data = data
        self.path = path
        self.out: dict[str, Any] = {}
        self.constants: Mapping[str, float] = {}

    @staticmethod
    def _key(path: str, name: str) -> str:
        return f"{path}.{name}" if path else name

    def key(self, name: str) -> str:
        return self._key(self.path, name)

    def raw(self, name: str, default: Any) -> Any:
        value = self.data.get(name, default)
        self.out[name] = _deepcopy(value)
        return value

    def number(
        self, name: str, default: float, *, lo: float | None = None, hi: float | None = None,
        lo_open: bool = False, hi_open: bool = False,
    ) -> float:
        value = self.raw(name, default)
        key = self.key(name)
        allowed = _range_text(lo, hi, lo_open, hi_open)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(key, value, f"a finite number {allowed}")
        v = float(value)
        if not math.isfinite(v):
            raise ScenarioError(key, value, f"a finite number {allowed}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise ScenarioError(key, value, allowed)
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise ScenarioError(key, value, allowed)
        self.out[name] = v
        return v

    def integer(self, name: str, default: int, *, lo: int, hi: int) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(self.key(name), value, f"an integer in [{lo}, {hi}]")
        if not lo <= value <= hi:
            raise ScenarioError(self.key(name), value, f"an integer in [{lo}, {hi}]")
        return int(value)

    def choice(self, name: str, default: str, choices: Sequence[str]) -> str:
        value = self.raw(name, default)
        if value not in choices:
            raise ScenarioError(self.key(name), value, "one of " + ", ".join(choices))
        return str(value)

    def flag(self, name: str, default: bool) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise ScenarioError(self.key(name), value, "true or false")
        return value

    def text(self, name: str, default: str) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise ScenarioError(self.key(name), value, "a string")
        return value

    def expr(self, name: str, default: Any, variables: tuple[str, ...]) -> Expr:
        value = self.raw(name, default)
        key = self.key(name)
        try:
            return parse(value, variables, self.constants)
        except ExpressionError as exc:
            raise ScenarioError(key, value, f"an expression in ({', '.join(variables)}): {exc}") \
                from None


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    a = "-inf" if lo is None else repr(lo)
    b = "inf" if hi is None else repr(hi)
    if lo is None:
        left = "("
    if hi is None:
        right = ")"
    return f"in {left}{a}, {b}{right}"


def _check_field(key: str, e: Expr, dom: Domain, *, positive: bool = False,
                 t_end: float | None = None) -> None:
    """Evaluate a coefficient on a sample grid (or a time signal on [0, t_end]): finite?"""
    try:
        _check_values(key, e, dom, positive, t_end)
    except ScenarioError:
        raise
    except (ArithmeticError, ValueError, TypeError) as exc:
        raise ScenarioError(key, e.source, f"an expression that evaluates ({exc})") from None


def _check_values(key: str, e: Expr, dom: Domain, positive: bool, t_end: float | None) -> None:
    if t_end is not None:
        vals = np.array([e.scalar(t=float(t), lx=dom.lx, ly=dom.ly)
                         for t in np.linspace(0.0, t_end, 101)])
    else:
        xs, ys = np.meshgrid(np.linspace(0, dom.lx, 41), np.linspace(0, dom.ly, 41), indexing="ij")
        vals = e(x=xs, y=ys, lx=dom.lx, ly=dom.ly)
    if not np.all(np.isfinite(vals)):
        raise ScenarioError(key, e.source, "an expression that is finite everywhere on the domain")
    if positive and not np.all(vals > 0):
        raise ScenarioError(key, e.source, "an expression > 0 everywhere on the domain")


# --------------------------------------------------------------------------- builders

_ROOT_KEYS = ("name", "description", "rationale", "parameters", "domain", "mesh", "pde",
              "boundary", "time", "observer", "guidance", "sensors")


def _guidance(sec: _Section, base: GuidanceSpec) -> GuidanceSpec:
    g = GuidanceSpec(
        policy=sec.choice("policy", base.policy, POLICIES),
        m_max=sec.number("m_max", base.m_max, lo=0.0, lo_open=True),
        m_thresh=sec.number("m_thresh", base.m_thresh, lo=0.0, lo_open=True),
        eps=sec.number("eps", base.eps),
        neutral=sec.choice("neutral", base.neutral, NEUTRAL_LAWS),
        neutral_speed_factor=sec.number("neutral_speed_factor", base.neutral_speed_factor,
                                        lo=0.0, hi=1.0, lo_open=True),
        direction=sec.choice("direction", base.direction, DIRECTION_LAWS),
        gradient=sec.choice("gradient", base.gradient, GRADIENTS),
        mass_coupling=sec.choice("mass_coupling", base.mass_coupling, COUPLINGS),
        information=sec.choice("information", base.information, INFORMATION),
        averse=sec.choice("averse", base.averse, AVERSE),
        lawnmower_spacing=sec.number("lawnmower_spacing", base.lawnmower_spacing, lo=0.0,
                                     lo_open=True),
        dose=sec.choice("dose", base.dose, DOSES),
    )
    if g.m_thresh > g.m_max:
        raise ScenarioError(sec.key("m_thresh"), g.m_thresh, f"(0, m_max = {g.m_max}] (Def. 3)")
    eps_hi = min(g.m_thresh, g.m_max - g.m_thresh)
    if not 0.0 < g.eps < eps_hi:
        raise ScenarioError(
            sec.key("eps"), g.eps,
            f"0 < eps < min(m_thresh, m_max - m_thresh) = {eps_hi!r} (Table II band)",
        )
    return g


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Validate a nested mapping into a :class:`Scenario` (raises ScenarioError)."""
    root = _Section(data, "", _ROOT_KEYS)
    name = root.text("name", "unnamed")
    description = root.text("description", "")

    raw_params = root.raw("parameters", {})
    if not isinstance(raw_params, Mapping):
        raise ScenarioError("parameters", raw_params, "a mapping of name -> number")
    par = _Section(raw_params, "parameters", tuple(raw_params))
    params: dict[str, float] = {}
    reserved = set(VARIABLES) | set(CONSTANTS) | set(FUNCTIONS)
    for pname in raw_params:
        if not isinstance(pname, str) or not _NAME.match(pname) or pname in reserved:
            raise ScenarioError(f"parameters.{pname}", raw_params[pname],
                                "a name matching [A-Za-z][A-Za-z0-9_]* that is not x, y, t, "
                                "pi, lx, ly or a function")
        params[pname] = par.number(pname, 0.0)
    root.out["parameters"] = par.out

    d = _Section(root.raw("domain", {}), "domain", ("lx", "ly"))
    dom = Domain(d.number("lx", 1.0, lo=0.0, lo_open=True),
                 d.number("ly", 1.0, lo=0.0, lo_open=True))
    root.out["domain"] = d.out

    m = _Section(root.raw("mesh", {}), "mesh", ("nx", "ny", "quadrature", "stabilization"))
    mesh = MeshSpec(m.integer("nx", 21, lo=2, hi=2000), m.integer("ny", 21, lo=2, hi=2000),
                    m.integer("quadrature", 4, lo=1, hi=10),
                    m.choice("stabilization", "none", STABILIZATIONS))
    root.out["mesh"] = m.out

    p = _Section(root.raw("pde", {}), "pde", (
        "diffusion_x", "diffusion_y", "advection_x", "advection_y", "reaction", "source_b",
        "source_f", "initial"))
    p.constants = params
    xy = ("x", "y")
    pde = PdeSpec(
        diffusion_x=p.expr("diffusion_x", 1.0, xy),
        diffusion_y=p.expr("diffusion_y", 1.0, xy),
        advection_x=p.expr("advection_x", 0.0, xy),
        advection_y=p.expr("advection_y", 0.0, xy),
        reaction=p.expr("reaction", 0.0, xy),
        source_b=p.expr("source_b", 0.0, xy),
        source_f=p.expr("source_f", 0.0, ("t",)),
        initial=p.expr("initial", 0.0, xy),
    )
    root.out["pde"] = p.out

    t = _Section(root.raw("time", {}), "time", ("t_end", "dt", "scheme", "seed"))
    t_end = t.number("t_end", 10.0, lo=0.0, lo_open=True)
    dt = t.number("dt", 0.01, lo=0.0, hi=t_end, lo_open=True)
    if not math.isfinite(t_end / dt):
        raise ScenarioError("time.dt", dt, f"a step that divides t_end = {t_end!r} into a "
                                           "finite number of steps")
    time = TimeSpec(t_end, dt, t.choice("scheme", "bdf2", SCHEMES),
                    t.integer("seed", 0, lo=0, hi=2**32 - 1))
    root.out["time"] = t.out

    for key in ("diffusion_x", "diffusion_y"):
        _check_field(f"pde.{key}", getattr(pde, key), dom, positive=True)
    for key in ("advection_x", "advection_y", "reaction", "source_b", "initial"):
        _check_field(f"pde.{key}", getattr(pde, key), dom)
    _check_field("pde.source_f", pde.source_f, dom, t_end=t_end)

    b = _Section(root.raw("boundary", {}), "boundary", SIDES)
    boundary: dict[str, BoundarySide] = {}
    for side in SIDES:
        s = _Section(b.raw(side, {}), f"boundary.{side}", ("type", "b", "c", "f"))
        s.constants = params
        kind = s.choice("type", "dirichlet", ("dirichlet", "robin"))
        along = ("x",) if side in ("top", "bottom") else ("y",)
        if kind == "dirichlet" and any(k in s.data for k in ("b", "c", "f")):
            extra = next(k for k in ("b", "c", "f") if k in s.data)
            raise ScenarioError(f"boundary.{side}.{extra}", s.data[extra],
                                "nothing: a dirichlet side takes no b, c or f")
        side_spec = BoundarySide(
            kind="robin" if kind == "robin" else "dirichlet",
            b=s.expr("b", 0.0, along), c=s.expr("c", 0.0, along), f=s.expr("f", 0.0, ("t",)),
        )
        if kind == "dirichlet":
            s.out = {"type": "dirichlet"}
        else:
            _check_field(f"boundary.{side}.b", side_spec.b, dom)
            _check_field(f"boundary.{side}.c", side_spec.c, dom)
            _check_field(f"boundary.{side}.f", side_spec.f, dom, t_end=t_end)
        boundary[side] = side_spec
        b.out[side] = s.out
    root.out["boundary"] = b.out

    o = _Section(root.raw("observer", {}), "observer",
                 ("kappa_interior", "kappa_top", "kappa_right", "initial", "model_source", "kind",
                  "process_noise", "process_correlation", "initial_variance"))
    o.constants = params
    observer = ObserverSpec(
        kappa_interior=o.number("kappa_interior", 63.0, lo=0.0, lo_open=True),
        kappa_top=o.number("kappa_top", 63.0, lo=0.0, lo_open=True),
        kappa_right=o.number("kappa_right", 63.0, lo=0.0, lo_open=True),
        initial=o.expr("initial", 0.0, xy),
        model_source=o.flag("model_source", False),
        kind=o.choice("kind", "luenberger", OBSERVER_KINDS),
        process_noise=o.number("process_noise", 1.0, lo=0.0),
        process_correlation=o.number("process_correlation", 0.1, lo=0.0, lo_open=True),
        initial_variance=o.number("initial_variance", 1.0, lo=0.0),
    )
    _check_field("observer.initial", observer.initial, dom)
    root.out["observer"] = o.out

    g_keys = tuple(GuidanceSpec.__dataclass_fields__)
    gsec = _Section(root.raw("guidance", {}), "guidance", g_keys)
    guidance = _guidance(gsec, GuidanceSpec())
    root.out["guidance"] = gsec.out

    raw_sensors = root.raw("sensors", {"sensor_0": {}})
    if not isinstance(raw_sensors, Mapping) or not raw_sensors:
        raise ScenarioError("sensors", raw_sensors, "a non-empty mapping of sensor name -> spec")
    sensors: list[SensorSpec] = []
    sensors_out: dict[str, Any] = {}
    for sname, sdata in raw_sensors.items():
        path = f"sensors.{sname}"
        if not isinstance(sname, str) or not _NAME.match(sname):
            raise ScenarioError(path, sname, "a name matching [A-Za-z][A-Za-z0-9_]*")
        ss = _Section(sdata, path, ("edge", "position", "vehicle", "model", "sigma", "noise",
                                    "guidance"))
        edge = ss.choice("edge", "interior", EDGES)
        pos = ss.raw("position", [0.5 * dom.lx, 0.5 * dom.ly])
        if (not isinstance(pos, list | tuple) or len(pos) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in pos)):
            raise ScenarioError(f"{path}.position", pos, "a list [x, y] of two finite numbers")
        x, y = float(pos[0]), float(pos[1])
        if not (0.0 <= x <= dom.lx and 0.0 <= y <= dom.ly):
            raise ScenarioError(f"{path}.position", pos,
                                f"a point in [0, {dom.lx}] x [0, {dom.ly}]")
        if edge == "top" and y != dom.ly:
            raise ScenarioError(f"{path}.position", pos, f"y = ly = {dom.ly} for a top-edge sensor")
        if edge == "right" and x != dom.lx:
            raise ScenarioError(f"{path}.position", pos,
                                f"x = lx = {dom.lx} for a right-edge sensor")
        if edge in ("top", "right") and boundary[edge].kind != "robin":
            raise ScenarioError(f"{path}.edge", edge,
                                f"an edge with a robin condition (boundary.{edge} is dirichlet)")
        ss.out["position"] = [x, y]
        v = _Section(ss.raw("vehicle", {}), f"{path}.vehicle",
                     ("model", "v_max", "time_constant", "max_accel"))
        vehicle = VehicleSpec(
            model=v.choice("model", "kinematic", VEHICLES),
            v_max=v.number("v_max", 0.5, lo=0.0, lo_open=True),
            time_constant=v.number("time_constant", 0.2, lo=0.0, lo_open=True),
            max_accel=v.number("max_accel", 2.0, lo=0.0, lo_open=True),
        )
        ss.out["vehicle"] = v.out
        model = ss.choice("model", "dirac", SENSOR_MODELS)
        if model == "gaussian" and edge != "interior":
            raise ScenarioError(f"{path}.model", model, "dirac for a boundary sensor")
        sigma = ss.number("sigma", 0.02, lo=0.0, lo_open=True)
        noise = ss.number("noise", 0.0, lo=0.0)
        sg = _Section(ss.raw("guidance", {}), f"{path}.guidance", g_keys)
        sguid = _guidance(sg, guidance)
        ss.out["guidance"] = {k: v for k, v in sg.out.items() if k in sg.data}
        if not ss.out["guidance"]:
            del ss.out["guidance"]
        if sguid.information != "error" and observer.process_noise == 0.0:
            raise ScenarioError("observer.process_noise", 0.0,
                                f"> 0 with {path}.guidance.information = {sguid.information} "
                                "(with no process noise the variance never grows)")
        sensors.append(SensorSpec(sname, edge, (x, y), vehicle, model, sigma, sguid, noise))
        sensors_out[sname] = ss.out
    root.out["sensors"] = sensors_out

    rat = root.raw("rationale", {})
    if not isinstance(rat, Mapping) or not all(isinstance(v, str) for v in rat.values()):
        raise ScenarioError("rationale", rat, "a mapping of dotted key -> one-line reason")

    return Scenario(name=name, description=description, domain=dom, mesh=mesh, pde=pde,
                    boundary=boundary, time=time, observer=observer, guidance=guidance,
                    sensors=tuple(sensors), rationale=dict(rat), source=root.out)


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with hazard_core."""
    folder = resources.files("hazard_core") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve ``"paper"`` (or another shipped name) or a file path to a YAML file."""
    text = str(name_or_path)
    if text in builtin_scenarios():
        return Path(str(resources.files("hazard_core") / "scenarios" / f"{text}.yaml"))
    path = Path(text)
    if not path.is_file():
        raise ScenarioError("scenario", text,
                            f"a YAML file or one of: {', '.join(builtin_scenarios())}")
    return path


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a shipped scenario by name or a YAML file by path.

    Every problem with the file (unreadable, not UTF-8, not YAML, nested too deeply for the
    parser) is a one-line ScenarioError for the key ``scenario``.
    """
    path = scenario_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = " ".join(str(exc).split())
        raise ScenarioError("scenario", str(path), f"a readable UTF-8 YAML file ({reason})") \
            from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        reason = " ".join(str(exc).split())
        raise ScenarioError("scenario", str(path), f"valid YAML ({reason})") from None
    except RecursionError:
        raise ScenarioError("scenario", str(path), "YAML nested less deeply") from None
    return scenario_from_dict(data)


# --------------------------------------------------------------------------- flat parameters


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> ``{"mesh.nx": 21, ...}`` (lists stay values), as ROS parameters are."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, key + "."))
        elif isinstance(v, Mapping):
            continue
        else:
            out[key] = v
    return out


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten`."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        _set_path(out, key.split("."), value)
    return out

