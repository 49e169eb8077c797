"""Scenarios: the whole problem as data, validated into frozen dataclasses.

A scenario is a nested mapping (a YAML file or a dict) with the sections ``domain``, ``mesh``,
``pde``, ``boundary``, ``time``, ``observer``, ``guidance`` and ``sensors``, plus ``name``,
``description``, ``parameters`` (named constants of the expressions) and ``rationale`` (dotted
key -> one-line reason for a value the paper leaves open). :func:`load_scenario` takes
``"paper"`` (the shipped default) or a path. Every invalid entry raises one
:class:`~hazard_core.errors.ScenarioError` naming the dotted key, the value (at most 200
characters of it) and the allowed values. :meth:`Scenario.to_dict` gives the mapping back, so a
scenario round-trips through YAML and through flat ROS parameters (:func:`flatten` /
:func:`unflatten`).

Each entry is declared once, as an :class:`Entry` in the metadata of its dataclass field (kind,
default, range or choices, units, description). The section builders read and check every
declared entry from it, :func:`entries` lists them for the ROS parameter descriptors and the
README table (``hazard_msgs_py.params``), and only the cross-checks between entries (the
Table II band, edge sensors, dt against t_end, ...) are written by hand. Adding an entry is one
field with its :func:`entry`.

Scenario files are bounded before and while they are parsed (:func:`load_scenario`): at most
:data:`MAX_FILE_BYTES` bytes, :data:`MAX_DEPTH` levels of nesting, :data:`MAX_ALIASES` aliases
and :data:`MAX_NODES` values once aliases are expanded, so an alias bomb fails in
milliseconds. Time signals are evaluated at every step time before a run can start
(:data:`MAX_STEPS` steps at most).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import Field, dataclass, field, fields
from functools import partial
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from hazard_core.errors import MAX_VALUE_CHARS, ScenarioError, short_repr
from hazard_core.expr import CONSTANTS, FUNCTIONS, VARIABLES, Expr, ExpressionError, parse

# ruff: noqa: RUF009 -- entry() returns dataclasses.field(...) with the declaration as metadata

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
SIDE_KINDS = ("dirichlet", "robin")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

MAX_FILE_BYTES = 1 << 20
"""A scenario file is at most 1 MiB (the paper's is 3 kB; 1000 sensors fit in ~300 kB)."""
MAX_DEPTH = 32
"""Nesting levels of a scenario file (the deepest entry, sensors.*.guidance.*, is at 4)."""
MAX_ALIASES = 1000
"""YAML aliases (``*name``) in one scenario file."""
MAX_NODES = 200_000
"""Values (scalars, lists, mappings) of a scenario file with every alias expanded."""
MAX_STEPS = 10**8
"""Steps of one run (t_end / dt): every time signal is evaluated at each step time before the
run starts, and 1e8 steps are already ~9 h of the paper's 0.33 ms step."""
STEP_TOLERANCE = 1e-9
"""t_end must be a whole number of steps within this relative tolerance."""
_SIGNAL_CHUNK = 1 << 16


# --------------------------------------------------------------------------- declarations

ENTRY = "hazard_core.scenario.entry"
"""Key of a dataclass field's metadata that holds its :class:`Entry`."""

Kind = Literal["number", "integer", "choice", "flag", "text", "expr", "point", "section"]


@dataclass(frozen=True)
class Entry:
    """One scenario entry as declared: how it is read and checked, and how it is documented.

    ``kind``: ``number`` (a finite float in [lo, hi], ends open when ``lo_open``/``hi_open``),
    ``integer`` (in [lo, hi]), ``choice`` (one of ``choices``), ``flag`` (true/false),
    ``text``, ``expr`` (an expression of ``variables``; ``positive``: > 0 on the domain),
    ``point`` ([x, y] on the domain) or ``section`` (a nested mapping documented elsewhere).
    ``default`` is the value as a file would write it (an expression's text or number; None for
    a point: the domain's centre). ``key`` is the file's name where it differs from the
    dataclass attribute (``boundary.*.type`` is ``BoundarySide.kind``).
    """

    kind: Kind
    default: Any
    description: str
    units: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    variables: tuple[str, ...] = ()
    positive: bool = False
    key: str = ""

    def allowed(self) -> str:
        """The allowed values in words, as errors and the README table state them."""
        if self.kind == "number":
            return f"a finite number {_range_text(self.lo, self.hi, self.lo_open, self.hi_open)}"
        if self.kind == "integer":
            return f"an integer in [{self.lo:.0f}, {self.hi:.0f}]"
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        if self.kind == "flag":
            return "true or false"
        if self.kind == "text":
            return "a string"
        if self.kind == "expr":
            return f"an expression in ({', '.join(self.variables)})"
        if self.kind == "point":
            return "a list [x, y] of two finite numbers on the domain"
        return "a mapping"

    def range_text(self) -> str:
        """The README's range column: an interval, or the choices."""
        if self.kind == "number":
            return _range_text(self.lo, self.hi, self.lo_open, self.hi_open)[3:]
        if self.kind == "integer":
            return f"[{self.lo:.0f}, {self.hi:.0f}]"
        if self.kind == "choice":
            return ", ".join(self.choices)
        if self.kind == "flag":
            return "true, false"
        return ""


def declare(kind: Kind, default: Any, description: str, *, units: str = "",
            lo: float | None = None, hi: float | None = None, lo_open: bool = False,
            hi_open: bool = False, choices: Sequence[str] = (), variables: Sequence[str] = (),
            positive: bool = False, key: str = "") -> dict[str, Entry]:
    """The metadata of a field declaring one scenario entry (see :class:`Entry`), for a field
    with no Python default: ``x: T = field(metadata=declare(...))`` (its dataclass has
    required fields after it, or its default depends on other entries)."""
    return {ENTRY: Entry(kind, default, description, units, lo, hi, lo_open, hi_open,
                         tuple(choices), tuple(variables), positive, key)}


def entry(kind: Kind, default: Any, description: str, **options: Any) -> Any:
    """A dataclass field declaring one scenario entry (see :class:`Entry` and
    :func:`declare` for the options), whose Python default is the entry's default (an
    expression's default parsed)."""
    meta = declare(kind, default, description, **options)
    e = meta[ENTRY]
    if kind == "expr":
        return field(default_factory=partial(parse, default, e.variables), metadata=meta)
    return field(default=default, metadata=meta)


def _xy(default: Any, description: str, units: str = "", positive: bool = False) -> Any:
    return entry("expr", default, description, units=units, variables=("x", "y"),
                 positive=positive)


def _positive(default: float, description: str, units: str, *,
              hi: float | None = None) -> Any:
    return entry("number", default, description, units=units, lo=0.0, lo_open=True, hi=hi)


def _declared(cls: type) -> Iterator[tuple[Field[Any], Entry]]:
    for f in fields(cls):
        e = f.metadata.get(ENTRY)
        if e is not None:
            yield f, e


# --------------------------------------------------------------------------- the dataclasses


@dataclass(frozen=True)
class Domain:
    """The rectangle [0, lx] x [0, ly] (m)."""

    lx: float = _positive(1.0, "Domain length in x", "m")
    ly: float = _positive(1.0, "Domain length in y", "m")


@dataclass(frozen=True)
class MeshSpec:
    """Tensor-product mesh of nx x ny bilinear elements; ``quadrature`` Gauss points per axis."""

    nx: int = entry("integer", 21, "Bilinear elements in x (20 splines after Dirichlet = 21)",
                    lo=2, hi=2000)
    ny: int = entry("integer", 21, "Bilinear elements in y", lo=2, hi=2000)
    quadrature: int = entry("integer", 4, "Gauss points per axis per element", lo=1, hi=10)
    stabilization: str = entry(
        "choice", "none", "none (the paper's plain Galerkin) or supg (streamline upwind), for "
        "plant and estimator alike", choices=STABILIZATIONS)


@dataclass(frozen=True)
class BoundarySide:
    """One side of the rectangle.

    ``dirichlet``: u = 0. ``robin``: the outward normal derivative du/dn = b(s) f(t) + c(s) u,
    with s the coordinate along the side (x on top/bottom, y on left/right), as in eq. (1).
    """

    kind: Literal["dirichlet", "robin"] = entry(
        "choice", "dirichlet", "Side condition: dirichlet (u = 0) or robin (du/dn = b f + c u)",
        choices=SIDE_KINDS, key="type")
    b: Expr = entry("expr", 0.0, "Robin actuator distribution b along the side", units="u/m",
                    variables=("s",))
    c: Expr = entry("expr", 0.0, "Robin coefficient c along the side", units="1/m",
                    variables=("s",))
    f: Expr = entry("expr", 0.0, "Robin control signal f(t)", variables=("t",))


@dataclass(frozen=True)
class PdeSpec:
    """u_t = d/dx(dx du/dx) + d/dy(dy du/dy) + ax u_x + ay u_y - r u + b(x,y) f(t).

    Coefficients are expressions of (x, y); ``source_f`` of t; ``initial`` is u(0, x, y).
    """

    diffusion_x: Expr = _xy(1.0, "Diffusion coefficient in x, expression of (x, y)", "m^2/s",
                            positive=True)
    diffusion_y: Expr = _xy(1.0, "Diffusion coefficient in y, expression of (x, y)", "m^2/s",
                            positive=True)
    advection_x: Expr = _xy(0.0, "Coefficient of u_x on the right-hand side, expression of "
                            "(x, y)", "m/s")
    advection_y: Expr = _xy(0.0, "Coefficient of u_y on the right-hand side, expression of "
                            "(x, y)", "m/s")
    reaction: Expr = _xy(0.0, "r in the term -r u, expression of (x, y)", "1/s")
    source_b: Expr = _xy(0.0, "Source distribution b(x, y)", "u/s")
    source_f: Expr = entry("expr", 0.0, "Source signal f(t)", variables=("t",))
    initial: Expr = _xy(0.0, "True initial condition u(0, x, y)", "u")


@dataclass(frozen=True)
class TimeSpec:
    """Simulated interval [0, t_end] (s), step dt (s), the implicit scheme, and the seed of
    every random draw of a run (sensor noise). t_end is a whole number of steps."""

    t_end: float = _positive(10.0, "Simulated duration (a whole number of steps dt)", "s")
    dt: float = _positive(0.01, "Time step (at most t_end, and dividing it)", "s")
    scheme: str = entry("choice", "bdf2", "Implicit scheme: bdf2, backward_euler or "
                        "crank_nicolson", choices=SCHEMES)
    seed: int = entry("integer", 0, "Seed of every random draw of a run (sensor noise)", lo=0,
                      hi=2**32 - 1)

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

    kappa_interior: float = _positive(63.0, "Interior kernel gain kappa_I (eq. 6)", "1/s")
    kappa_top: float = _positive(63.0, "Top boundary kernel gain kappa_T (eq. 6)", "1/s")
    kappa_right: float = _positive(63.0, "Right boundary kernel gain kappa_R (eq. 6)", "1/s")
    initial: Expr = _xy(0.0, "Estimator initial condition u_hat(0, x, y)", "u")
    model_source: bool = entry("flag", False, "Whether the estimator's model includes the "
                               "source b f")
    kind: str = entry("choice", "luenberger", "Estimator: luenberger (eqs. 5-6) or kalman",
                      choices=OBSERVER_KINDS)
    process_noise: float = entry("number", 1.0, "Process-noise variance rate of the covariance "
                                 "model", units="u^2/s", lo=0.0)
    process_correlation: float = _positive(0.1, "Correlation length of the process noise", "m")
    initial_variance: float = entry("number", 1.0, "Prior variance of the initial estimate",
                                    units="u^2", lo=0.0)


@dataclass(frozen=True)
class GuidanceSpec:
    """Mixed guidance settings (Tables I and II, eqs. (10)-(14)).

    Masses are in the units of the measurement times seconds.
    """

    policy: str = entry("choice", "ternary", "binary (Table I), ternary (Table II), or the "
                        "baselines static and lawnmower", choices=POLICIES)
    m_max: float = _positive(5.0, "Maximum mass (Def. 2)", "u s")
    m_thresh: float = _positive(2.5, "Threshold mass, at most m_max (Def. 3)", "u s")
    eps: float = _positive(1.0, "Neutral band half-width, below min(m_thresh, m_max - "
                           "m_thresh) (Table II)", "u s")
    neutral: str = entry("choice", "level_set", "Neutral motion: level_set or slow",
                         choices=NEUTRAL_LAWS)
    neutral_speed_factor: float = _positive(0.2, "Speed factor of the slow neutral motion", "",
                                            hi=1.0)
    direction: str = entry("choice", "sign", "Direction law: sign (per axis) or unit (eq. 11)",
                           choices=DIRECTION_LAWS)
    gradient: str = entry("choice", "element", "Gradient of the error field at the sensor "
                          "(information error): element (one-sided on an element edge) or "
                          "smoothed (recovered, continuous); the truth-free measures always "
                          "average over the sensor's footprint", choices=GRADIENTS)
    mass_coupling: str = entry("choice", "individual", "Modes from each sensor's mass or the "
                               "collective mean", choices=COUPLINGS)
    information: str = entry("choice", "error", "Information measure: error (needs truth), "
                             "variance, gain or weighted", choices=INFORMATION)
    averse: str = entry("choice", "information", "Averse motion: down the information "
                        "measure, or down the estimated concentration (hazard)", choices=AVERSE)
    lawnmower_spacing: float = _positive(0.2, "Track spacing of the lawnmower baseline", "m")
    dose: str = entry("choice", "signed", "What a reading adds to the dose: signed (the paper's "
                      "integral) or positive (its positive part; a concentration cannot be "
                      "negative)", choices=DOSES)


@dataclass(frozen=True)
class VehicleSpec:
    """Vehicle platform. ``kinematic``: velocity = command, |v| <= v_max per axis (m/s).

    ``inertial``: velocity tracks the command with time constant ``time_constant`` (s) and
    acceleration bounded by ``max_accel`` (m/s^2) per axis.
    """

    model: str = entry("choice", "kinematic", "kinematic or inertial", choices=VEHICLES)
    v_max: float = _positive(0.5, "Maximum speed per axis", "m/s")
    time_constant: float = _positive(0.2, "Inertial velocity time constant", "s")
    max_accel: float = _positive(2.0, "Inertial acceleration bound per axis", "m/s^2")


@dataclass(frozen=True)
class SensorSpec:
    """One mobile sensor: where it starts, which edge it lives on, its platform and policy."""

    name: str
    edge: str = field(metadata=declare("choice", "interior", "interior, top or right",
                                       choices=EDGES))
    position: tuple[float, float] = field(metadata=declare(
        "point", None, "Start [x, y] (default: the domain's centre)", units="m"))
    vehicle: VehicleSpec = field(metadata=declare("section", None, "The vehicle (below)"))
    model: str = field(metadata=declare("choice", "dirac", "Sensor model: dirac (eq. 4) or "
                                        "gaussian (eq. 3)", choices=SENSOR_MODELS))
    sigma: float = field(metadata=declare("number", 0.02, "Gaussian kernel standard deviation",
                                          units="m", lo=0.0, lo_open=True))
    guidance: GuidanceSpec = field(metadata=declare("section", None, "Per-sensor override of "
                                                    "a guidance.* entry"))
    noise: float = entry("number", 0.0, "Standard deviation of a reading's Gaussian noise",
                         units="u", lo=0.0)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated problem definition. Build with :func:`scenario_from_dict`."""

    name: str = field(metadata=declare("text", "unnamed", "Scenario name (reports)"))
    description: str = field(metadata=declare("text", "", "Scenario description"))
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


PARAMETER = Entry("number", 0.0, "Named constant usable in the scenario's expressions")
"""Each ``parameters.<name>`` entry (any finite number)."""

_SECTIONS: tuple[tuple[str, type], ...] = (
    ("domain", Domain), ("mesh", MeshSpec), ("pde", PdeSpec), ("boundary.*", BoundarySide),
    ("time", TimeSpec), ("observer", ObserverSpec), ("guidance", GuidanceSpec),
    ("sensors.*", SensorSpec), ("sensors.*.vehicle", VehicleSpec),
)


def entries() -> list[tuple[str, Entry]]:
    """Every declared entry as (dotted pattern, Entry), ``*`` standing for a side, sensor or
    parameter name, in the order of the README table. A boundary side's b and c are
    expressions of s, the coordinate along the side (x on top/bottom, y on left/right)."""
    out: list[tuple[str, Entry]] = []
    for f, e in _declared(Scenario):
        if e.kind == "text":
            out.append((f.name, e))
    out.append(("parameters.*", PARAMETER))
    for prefix, cls in _SECTIONS:
        for f, e in _declared(cls):
            if e.kind != "section":
                out.append((f"{prefix}.{e.key or f.name}", e))
    out.append(("sensors.*.guidance.*", dict(_declared_by_name(SensorSpec))["guidance"]))
    return out


def _declared_by_name(cls: type) -> Iterator[tuple[str, Entry]]:
    for f, e in _declared(cls):
        yield f.name, e


def _keys(cls: type, *extra: str) -> tuple[str, ...]:
    return tuple(e.key or f.name for f, e in _declared(cls)) + extra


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


def _name(key: Any) -> str:
    """A mapping key as it appears in a dotted path (bounded: a key may be anything)."""
    text = key if isinstance(key, str) else short_repr(key)
    return text if len(text) <= MAX_VALUE_CHARS else text[: MAX_VALUE_CHARS - 3] + "..."


def _as_float(value: Any) -> float | None:
    """``value`` as a finite float, or None (bools, non-numbers, huge ints, NaN, inf)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        v = float(value)
    except OverflowError:  # an int beyond float range (10**400)
        return None
    return v if math.isfinite(v) else None


class _Section:
    """Reads one mapping, tracking its dotted path, and rejects keys nobody declared.

    ``out`` collects the validated values (plain scalars and lists: never the caller's
    objects, which may be shared YAML aliases).
    """

    def __init__(self, data: Any, path: str, allowed: Sequence[str]) -> None:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ScenarioError(path or "<root>", data, "a mapping")
        unknown = [k for k in data if k not in allowed]
        if unknown:
            raise ScenarioError(
                self._key(path, _name(unknown[0])), data[unknown[0]],
                f"known keys here: {', '.join(allowed) or 'none'}",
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

    def get(self, name: str, default: Any) -> Any:
        return self.data.get(name, default)

    def read(self, name: str, e: Entry, default: Any,
             variables: tuple[str, ...] | None = None) -> Any:
        """The validated value of entry ``e`` at key ``name`` (``default`` when absent)."""
        value = self.data.get(name, default)
        key = self.key(name)
        if e.kind == "number":
            v = _as_float(value)
            if v is None or (e.lo is not None and (v < e.lo or (e.lo_open and v == e.lo))) \
                    or (e.hi is not None and (v > e.hi or (e.hi_open and v == e.hi))):
                raise ScenarioError(key, value, e.allowed())
            self.out[name] = v
            return v
        if e.kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int) \
                    or not (e.lo or 0) <= value <= (e.hi or 0):
                raise ScenarioError(key, value, e.allowed())
            self.out[name] = int(value)
            return int(value)
        if e.kind == "choice":
            if not isinstance(value, str) or value not in e.choices:
                raise ScenarioError(key, value, e.allowed())
            self.out[name] = value
            return value
        if e.kind == "flag":
            if not isinstance(value, bool):
                raise ScenarioError(key, value, e.allowed())
            self.out[name] = value
            return value
        if e.kind == "text":
            if not isinstance(value, str):
                raise ScenarioError(key, value, e.allowed())
            self.out[name] = value
            return value
        if e.kind == "expr":
            names = variables if variables is not None else e.variables
            try:
                parsed = parse(value, names, self.constants)
            except ExpressionError as exc:
                raise ScenarioError(key, value, f"an expression in ({', '.join(names)}): {exc}") \
                    from None
            self.out[name] = value if isinstance(value, str) else float(value)
            return parsed
        if e.kind == "point":
            ok = isinstance(value, list | tuple) and len(value) == 2
            xy = [_as_float(v) for v in value] if ok else [None]
            if not ok or any(v is None for v in xy):
                raise ScenarioError(key, value, "a list [x, y] of two finite numbers")
            self.out[name] = [float(v) for v in xy if v is not None]
            return tuple(self.out[name])
        raise TypeError(f"entry kind {e.kind!r} is read by its section's builder")

    def read_all(self, cls: type, defaults: Any = None,
                 variables: Mapping[str, tuple[str, ...]] | None = None) -> dict[str, Any]:
        """attribute -> validated value of every declared scalar entry of ``cls`` (defaults
        from the declaration, or from the attributes of the instance ``defaults``)."""
        out: dict[str, Any] = {}
        for f, e in _declared(cls):
            if e.kind in ("section", "point"):
                continue
            default = e.default if defaults is None else getattr(defaults, f.name)
            out[f.name] = self.read(e.key or f.name, e, default, (variables or {}).get(f.name))
        return out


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


def _check_field(key: str, e: Expr, dom: Domain, *, positive: bool = False) -> None:
    """Evaluate a coefficient on a 41 x 41 sample grid of the domain: finite (and > 0)?"""
    try:
        xs, ys = np.meshgrid(np.linspace(0, dom.lx, 41), np.linspace(0, dom.ly, 41),
                             indexing="ij")
        vals = e(x=xs, y=ys, lx=dom.lx, ly=dom.ly)
    except (ArithmeticError, ValueError, TypeError) as exc:
        raise ScenarioError(key, e.source, f"an expression that evaluates ({exc})") from None
    if not np.all(np.isfinite(vals)):
        raise ScenarioError(key, e.source, "an expression that is finite everywhere on the domain")
    if positive and not np.all(vals > 0):
        raise ScenarioError(key, e.source, "an expression > 0 everywhere on the domain")


def _check_signal(key: str, e: Expr, dom: Domain, time: TimeSpec) -> None:
    """Evaluate a time signal at every step time t_k = k dt, k = 0 .. steps (what the plant
    and the observer evaluate), in chunks: finite at each?"""
    steps = time.steps
    for start in range(0, steps + 1, _SIGNAL_CHUNK):
        k = np.arange(start, min(steps + 1, start + _SIGNAL_CHUNK))
        t = np.asarray(k * time.dt, dtype=np.float64)
        try:
            vals = e.signal(t, lx=dom.lx, ly=dom.ly)
        except (ArithmeticError, ValueError, TypeError) as exc:
            raise ScenarioError(key, e.source, f"an expression that evaluates ({exc})") \
                from None
        bad = np.flatnonzero(~np.isfinite(vals))
        if bad.size:
            j = int(k[bad[0]])
            raise ScenarioError(key, e.source,
                                f"a signal finite at every step time t = k dt, k = 0..{steps} "
                                f"(it is {vals[bad[0]]} at t = {j * time.dt:g} s, step {j})")


# --------------------------------------------------------------------------- section builders

_ROOT_KEYS = ("name", "description", "rationale", "parameters", "domain", "mesh", "pde",
              "boundary", "time", "observer", "guidance", "sensors")
_RESERVED = frozenset(VARIABLES) | frozenset(CONSTANTS) | frozenset(FUNCTIONS)


def _parameters(root: _Section) -> dict[str, float]:
    raw = root.get("parameters", {})
    if not isinstance(raw, Mapping):
        raise ScenarioError("parameters", raw, "a mapping of name -> number")
    par = _Section(raw, "parameters", tuple(raw))
    for pname in raw:
        if not isinstance(pname, str) or not _NAME.match(pname) or pname in _RESERVED:
            raise ScenarioError(f"parameters.{_name(pname)}", raw[pname],
                                "a name matching [A-Za-z][A-Za-z0-9_]* that is not x, y, t, "
                                "pi, lx, ly or a function")
        par.read(pname, PARAMETER, PARAMETER.default)
    root.out["parameters"] = par.out
    return dict(par.out)


def _domain(root: _Section) -> Domain:
    sec = _Section(root.get("domain", {}), "domain", _keys(Domain))
    dom = Domain(**sec.read_all(Domain))
    root.out["domain"] = sec.out
    return dom


def _mesh(root: _Section) -> MeshSpec:
    sec = _Section(root.get("mesh", {}), "mesh", _keys(MeshSpec))
    mesh = MeshSpec(**sec.read_all(MeshSpec))
    root.out["mesh"] = sec.out
    return mesh


def _pde(root: _Section, params: Mapping[str, float], dom: Domain) -> PdeSpec:
    sec = _Section(root.get("pde", {}), "pde", _keys(PdeSpec))
    sec.constants = params
    pde = PdeSpec(**sec.read_all(PdeSpec))
    for f, e in _declared(PdeSpec):
        if e.variables != ("t",):
            _check_field(f"pde.{f.name}", getattr(pde, f.name), dom, positive=e.positive)
    root.out["pde"] = sec.out
    return pde


def _time(root: _Section) -> TimeSpec:
    sec = _Section(root.get("time", {}), "time", _keys(TimeSpec))
    spec = TimeSpec(**sec.read_all(TimeSpec))
    t_end, dt = spec.t_end, spec.dt
    if dt > t_end:
        raise ScenarioError("time.dt", dt, f"a step in (0, t_end = {t_end!r}]")
    ratio = t_end / dt
    if not ratio <= MAX_STEPS:
        raise ScenarioError("time.t_end", t_end,
                            f"at most {MAX_STEPS:.0e} steps (t_end / 'time.dt' = {ratio:.3g} "
                            f"with dt = {dt!r} s)")
    if abs(round(ratio) * dt - t_end) > STEP_TOLERANCE * t_end:
        raise ScenarioError("time.dt", dt,
                            f"a step that divides t_end = {t_end!r} s into a whole number of "
                            f"steps within {STEP_TOLERANCE:g} relative (t_end / dt = "
                            f"{ratio:.9g})")
    root.out["time"] = sec.out
    return spec


def _boundary(root: _Section, params: Mapping[str, float], dom: Domain,
              time: TimeSpec) -> dict[str, BoundarySide]:
    b = _Section(root.get("boundary", {}), "boundary", SIDES)
    robin_only = [e.key or f.name for f, e in _declared(BoundarySide) if f.name != "kind"]
    boundary: dict[str, BoundarySide] = {}
    for side in SIDES:
        path = f"boundary.{side}"
        s = _Section(b.get(side, {}), path, _keys(BoundarySide))
        s.constants = params
        along = ("x",) if side in ("top", "bottom") else ("y",)
        values = s.read_all(BoundarySide, variables={"b": along, "c": along})
        if values["kind"] == "dirichlet":
            extra = next((k for k in robin_only if k in s.data), None)
            if extra is not None:
                raise ScenarioError(f"{path}.{extra}", s.data[extra],
                                    "nothing: a dirichlet side takes no b, c or f")
            s.out = {"type": "dirichlet"}
        else:
            _check_field(f"{path}.b", values["b"], dom)
            _check_field(f"{path}.c", values["c"], dom)
            _check_signal(f"{path}.f", values["f"], dom, time)
        boundary[side] = BoundarySide(**values)
        b.out[side] = s.out
    root.out["boundary"] = b.out
    return boundary


def _observer(root: _Section, params: Mapping[str, float], dom: Domain) -> ObserverSpec:
    sec = _Section(root.get("observer", {}), "observer", _keys(ObserverSpec))
    sec.constants = params
    obs = ObserverSpec(**sec.read_all(ObserverSpec))
    _check_field("observer.initial", obs.initial, dom)
    root.out["observer"] = sec.out
    return obs


def _guidance(sec: _Section, base: GuidanceSpec | None = None) -> GuidanceSpec:
    """Guidance settings; a sensor's own section takes its defaults from ``base``."""
    g = GuidanceSpec(**sec.read_all(GuidanceSpec, base))
    if g.m_thresh > g.m_max:
        raise ScenarioError(sec.key("m_thresh"), g.m_thresh, f"(0, m_max = {g.m_max}] (Def. 3)")
    eps_hi = min(g.m_thresh, g.m_max - g.m_thresh)
    if not 0.0 < g.eps < eps_hi:
        raise ScenarioError(
            sec.key("eps"), g.eps,
            f"0 < eps < min(m_thresh, m_max - m_thresh) = {eps_hi!r} (Table II band)",
        )
    return g


def _sensor(name: Any, data: Any, dom: Domain, boundary: Mapping[str, BoundarySide],
            observer: ObserverSpec, guidance: GuidanceSpec) -> tuple[SensorSpec, dict[str, Any]]:
    path = f"sensors.{_name(name)}"
    if not isinstance(name, str) or not _NAME.match(name):
        raise ScenarioError(path, name, "a name matching [A-Za-z][A-Za-z0-9_]*")
    sec = _Section(data, path, _keys(SensorSpec))
    values = sec.read_all(SensorSpec)
    decl = dict(_declared_by_name(SensorSpec))
    x, y = sec.read("position", decl["position"], [0.5 * dom.lx, 0.5 * dom.ly])
    edge = values["edge"]
    if not (0.0 <= x <= dom.lx and 0.0 <= y <= dom.ly):
        raise ScenarioError(f"{path}.position", sec.data.get("position"),
                            f"a point in [0, {dom.lx}] x [0, {dom.ly}]")
    if edge == "top" and y != dom.ly:
        raise ScenarioError(f"{path}.position", sec.data.get("position"),
                            f"y = ly = {dom.ly} for a top-edge sensor")
    if edge == "right" and x != dom.lx:
        raise ScenarioError(f"{path}.position", sec.data.get("position"),
                            f"x = lx = {dom.lx} for a right-edge sensor")
    if edge in ("top", "right") and boundary[edge].kind != "robin":
        raise ScenarioError(f"{path}.edge", edge,
                            f"an edge with a robin condition (boundary.{edge} is dirichlet)")
    if values["model"] == "gaussian" and edge != "interior":
        raise ScenarioError(f"{path}.model", values["model"], "dirac for a boundary sensor")
    v = _Section(sec.get("vehicle", {}), f"{path}.vehicle", _keys(VehicleSpec))
    vehicle = VehicleSpec(**v.read_all(VehicleSpec))
    sec.out["vehicle"] = v.out
    g = _Section(sec.get("guidance", {}), f"{path}.guidance", _keys(GuidanceSpec))
    sguid = _guidance(g, guidance)
    own = {k: val for k, val in g.out.items() if k in g.data}
    if own:
        sec.out["guidance"] = own
    if sguid.information != "error" and observer.process_noise == 0.0:
        raise ScenarioError("observer.process_noise", 0.0,
                            f"> 0 with {path}.guidance.information = {sguid.information} "
                            "(with no process noise the variance never grows)")
    out = {k: sec.out[k] for k in _keys(SensorSpec) if k in sec.out}  # declaration order
    return SensorSpec(name=name, position=(x, y), vehicle=vehicle, guidance=sguid,
                      **values), out


def _sensors(root: _Section, dom: Domain, boundary: Mapping[str, BoundarySide],
             observer: ObserverSpec, guidance: GuidanceSpec) -> tuple[SensorSpec, ...]:
    raw = root.get("sensors", {"sensor_0": {}})
    if not isinstance(raw, Mapping) or not raw:
        raise ScenarioError("sensors", raw, "a non-empty mapping of sensor name -> spec")
    sensors: list[SensorSpec] = []
    out: dict[str, Any] = {}
    for name, data in raw.items():
        spec, out[name] = _sensor(name, data, dom, boundary, observer, guidance)
        sensors.append(spec)
    root.out["sensors"] = out
    return tuple(sensors)


def _rationale(root: _Section) -> dict[str, str]:
    rat = root.get("rationale", {})
    if not isinstance(rat, Mapping) or not all(isinstance(k, str) and isinstance(v, str)
                                               for k, v in rat.items()):
        raise ScenarioError("rationale", rat, "a mapping of dotted key -> one-line reason")
    root.out["rationale"] = dict(rat)
    return dict(rat)


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Validate a nested mapping into a :class:`Scenario` (raises ScenarioError).

    The mapping is only read: the scenario keeps validated copies of its values.
    """
    root = _Section(data, "", _ROOT_KEYS)
    text = root.read_all(Scenario)
    params = _parameters(root)
    dom = _domain(root)
    mesh = _mesh(root)
    pde = _pde(root, params, dom)
    time = _time(root)
    _check_signal("pde.source_f", pde.source_f, dom, time)
    boundary = _boundary(root, params, dom, time)
    observer = _observer(root, params, dom)
    gsec = _Section(root.get("guidance", {}), "guidance", _keys(GuidanceSpec))
    guidance = _guidance(gsec)
    root.out["guidance"] = gsec.out
    sensors = _sensors(root, dom, boundary, observer, guidance)
    rationale = _rationale(root)
    order = {k: i for i, k in enumerate(("name", "description", "parameters", "domain", "mesh",
                                         "pde", "boundary", "time", "observer", "guidance",
                                         "sensors", "rationale"))}
    source = dict(sorted(root.out.items(), key=lambda kv: order[kv[0]]))
    return Scenario(domain=dom, mesh=mesh, pde=pde, boundary=boundary, time=time,
                    observer=observer, guidance=guidance, sensors=sensors, rationale=rationale,
                    source=source, **text)


# --------------------------------------------------------------------------- files


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with the limits of :func:`load_scenario`, checked while the file
    is composed: nesting depth, alias count and the expanded size (each alias counted as the
    size of what it repeats), so no expansion is ever built."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0
        self._sizes: dict[int, int] = {}

    def _limit(self, what: str) -> yaml.YAMLError:
        event = self.peek_event() if self.check_event() else None  # type: ignore[no-untyped-call]
        mark = event.start_mark if event is not None else None
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        return _LimitError(f"{what}{where}")

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise self._limit(f"more than {MAX_ALIASES} aliases")
            node = super().compose_node(parent, index)
            if id(node) not in self._sizes:  # an alias to a node still being composed
                raise self._limit("a recursive alias")
            return node
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise self._limit(f"nested deeper than {MAX_DEPTH} levels")
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        size = self._sizes.get(id(node))
        if size is None:
            size = 1
            if isinstance(node, yaml.SequenceNode):
                children = node.value
            elif isinstance(node, yaml.MappingNode):
                children = [n for pair in node.value for n in pair]
            else:
                children = []
            for child in children:  # each came through compose_node: sized
                size += self._sizes[id(child)]
            if size > MAX_NODES:
                raise self._limit(f"more than {MAX_NODES} values with aliases expanded")
            self._sizes[id(node)] = size
        return node


class _LimitError(yaml.YAMLError):
    """A scenario file beyond one of the limits of :func:`load_scenario`."""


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


def parse_scenario_text(text: str, where: str = "<text>") -> dict[str, Any]:
    """The mapping of a scenario file's text, within the limits of :func:`load_scenario`.

    Raises a one-line ScenarioError for the key ``scenario`` naming ``where``.
    """
    if len(text) > MAX_FILE_BYTES:
        raise ScenarioError("scenario", where, f"a file of at most {MAX_FILE_BYTES} bytes")
    loader: _BoundedLoader | None = None
    try:
        loader = _BoundedLoader(text)  # its reader already checks the characters
        data = loader.get_single_data()
    except _LimitError as exc:
        raise ScenarioError("scenario", where, f"a YAML file with {_limits()}: it has {exc}") \
            from None
    except yaml.YAMLError as exc:
        reason = " ".join(str(exc).split())[:MAX_VALUE_CHARS]
        raise ScenarioError("scenario", where, f"valid YAML ({reason})") from None
    except (ValueError, OverflowError) as exc:  # e.g. an int of more than 4300 digits
        reason = " ".join(str(exc).split())[:MAX_VALUE_CHARS]
        raise ScenarioError("scenario", where, f"valid YAML values ({reason})") from None
    except RecursionError:
        raise ScenarioError("scenario", where, "YAML nested less deeply") from None
    finally:
        if loader is not None:
            loader.dispose()
    if data is None:
        raise ScenarioError("scenario", where, "a YAML mapping of scenario sections (the file "
                            "is empty: write {} to take every default)")
    if not isinstance(data, Mapping):
        raise ScenarioError("scenario", where, f"a YAML mapping of scenario sections, not a "
                            f"{type(data).__name__}")
    return dict(data)


def _limits() -> str:
    return (f"at most {MAX_DEPTH} levels of nesting, {MAX_ALIASES} aliases and {MAX_NODES} "
            "values with aliases expanded")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a shipped scenario by name or a YAML file by path.

    Every problem with the file (unreadable, larger than :data:`MAX_FILE_BYTES`, not UTF-8,
    not YAML, empty, beyond the nesting / alias limits) is a one-line ScenarioError for the
    key ``scenario``.
    """
    path = scenario_path(name_or_path)
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        reason = " ".join(str(exc).split())
        raise ScenarioError("scenario", str(path), f"a readable YAML file ({reason})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError("scenario", str(path), f"a file of at most {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError("scenario", str(path), f"a UTF-8 YAML file ({exc.reason} at byte "
                            f"{exc.start})") from None
    return scenario_from_dict(parse_scenario_text(text, str(path)))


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
