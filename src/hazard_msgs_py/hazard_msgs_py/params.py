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

from hazard_core import footprint
from hazard_core.errors import HazardCoreError
from hazard_core.scenario import (
    Entry,
    Scenario,
    entries,
    flatten,
    load_scenario,
    scenario_from_dict,
    unflatten,
)
from hazard_msgs_py.commands import (
    COMMAND_FRAMES,
    VEHICLE_KINDS,
    CommandError,
    CommandShaper,
    check_input_timeout,
)
from hazard_msgs_py.exceptions import HazardMsgsError
from hazard_msgs_py.poses import FrameOffset, PoseError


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
    default: Any = None
    """The default of a scenario entry (node settings: NODE_DEFAULTS)."""
    range: str = ""
    """The allowed values as the README states them (node settings: from lo, hi)."""


def _scenario_spec(pattern: str, e: Entry) -> Spec:
    """The parameter Spec of a declared scenario entry (hazard_core.scenario.entries)."""
    lo: int | float | None = None
    hi: int | float | None = None
    if e.kind in ("number", "integer"):
        lo, hi = e.lo, e.hi
        if e.kind == "number" and lo is not None and hi is None:
            hi = math.inf
    return Spec(pattern, e.description, e.units, lo, hi, default=e.default,
                range=e.range_text())


SCENARIO_SPECS: tuple[Spec, ...] = (
    Spec("scenario", "Base scenario: 'paper' or a scenario YAML path; entries below override it",
         default="paper"),
    *(_scenario_spec(pattern, e) for pattern, e in entries()),
)
"""Scenario entries, read from their one declaration in hazard_core.scenario (the README's
order)."""

MAX_MEMORY_SPEC = Spec("max_memory", "Refuse to start when this node's estimated memory "
                       "exceeds this many bytes (0: half of this machine's RAM; hazard run "
                       "passes its --max-memory)", "B", 0, 2**62, range="[0, 2^62]")
PEER_CHECK_SPEC = Spec("peer_check", "Publishers of the inputs other than the graph's own "
                       "nodes (or the bag player): fail (exit 1 naming them; hazard run), warn "
                       "(an error on /diagnostics and in the log) or off")
EXECUTORS = ("single", "events")
"""The rclpy executors a node process can spin on (``executor``)."""
EXECUTOR_SPEC = Spec("executor", "The executor this node's process spins on: single (rclpy's "
                     "SingleThreadedExecutor) or events (rclpy.experimental.EventsExecutor, "
                     "less CPU a message); nodes composed in one process must agree (hazard "
                     "run passes its --executor)")
LOOK_AHEAD_SPEC = Spec("max_steps_ahead", "An input stamped more than this many steps after "
                       "the node's time is rejected as future (hazard run's lockstep: 2)", "",
                       1, 100000)
INTAKE_SPECS = (
    Spec("intake", "grid (the plant's readings, stamped k dt and paired by stamp: the lockstep "
         "and realtime graphs), batch (as grid, all of a step's readings in one /plant/readings"
         " message: a plant with readings batch or both; hazard run) or stamped (readings at "
         "any stamp from any source; the node steps on its own clock: hazard_msgs_py.intake)"),
    Spec("max_latency", "Stamped intake: a step is closed this long after its time; a "
         "reading that comes later is dropped as stale", "s", 0.0, 60.0),
    Spec("reading_gap", "Stamped intake: no reading from a sensor for this long is a gap, "
         "reported on /diagnostics and in the log", "s", 0.0, math.inf),
    Spec("future_tolerance", "Stamped intake: a reading stamped more than this after the "
         "node's clock is dropped as future", "s", 0.0, 60.0),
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
             "(hazard run: its monitor, the recorder with --record, and in realtime the "
             "observer and the guidance)", "", 0, 1000),
        Spec("peer_timeout", "Lockstep: exit 1 when a sensor's command has not come for this "
             "long (0: wait for ever)", "s", 0.0, math.inf),
        Spec("wait_log_period", "Lockstep: while a command is missing, say so this often", "s",
             0.0, math.inf),
        Spec("readings", "per_sensor (each <sensor>/measurement: the contract), batch (one "
             "/plant/readings per step, every sensor's reading: the lockstep path of hazard "
             "run, one message instead of one per sensor) or both; batch and both need "
             "simulated vehicles"),
        Spec("vehicles", "simulated (the plant moves the sensors by cmd_vel) or external (each "
             "vehicle publishes its own <sensor>/odom and the plant reads the field at the pose "
             "interpolated to each step; mode realtime only)"),
        Spec("odom_frame", "External vehicles: the frame_id their odometry must carry; other "
             "frames are rejected"),
        Spec("odom_offset", "External vehicles: the pose [dx, dy, dyaw] of odom_frame in map "
             "(m, m, rad): map = R(dyaw) odom + (dx, dy)", "m, m, rad",
             range="three finite numbers"),
        Spec("odom_timeout", "External vehicles: a reading is withheld while the newest "
             "odometry is older than this at the step's time", "s", 0.0, math.inf),
        Spec("odom_time", "External vehicles: the clock of their odometry stamps: sim (they "
             "run on /clock, use_sim_time) or wall (system time; step k is at the plant's start "
             "+ k dt, so rate must be 1)"),
        Spec("odom_future_tolerance", "External vehicles: odometry stamped later than the "
             "plant's present by more than this is rejected as future", "s", 0.0, math.inf),
        PEER_CHECK_SPEC,
        MAX_MEMORY_SPEC,
        EXECUTOR_SPEC,
    ),
    "observer": (PEER_CHECK_SPEC, LOOK_AHEAD_SPEC, MAX_MEMORY_SPEC, EXECUTOR_SPEC,
                 *INTAKE_SPECS,
                 Spec("reading_hold", "Stamped intake, Luenberger observer: a reading is "
                      "injected for at most this long after its stamp (a Kalman filter takes "
                      "each reading once)", "s", 0.0, 60.0)),
    "guidance": (
        PEER_CHECK_SPEC,
        LOOK_AHEAD_SPEC,
        MAX_MEMORY_SPEC,
        EXECUTOR_SPEC,
        *INTAKE_SPECS,
        Spec("state_file", "Keep each sensor's mass and mode here after every step and resume "
             "from it on start ('': none)"),
        Spec("command_frame", "cmd_vel frame: map (world ENU velocity, as ArduPilot's "
             "/ap/cmd_vel takes it) or base_link (rotated into the body frame by the odometry "
             "yaw; zero until the first odometry)"),
        Spec("vehicle_kind", "holonomic (linear.x, linear.y) or unicycle (linear.x, angular.z "
             "from the unicycle gains, for differential-drive bases; needs command_frame "
             "base_link)"),
        Spec("unicycle_k_v", "Unicycle: linear.x = k_v x (desired velocity along the heading), "
             "clipped to [0, v_max]", "", 0.0, 100.0),
        Spec("unicycle_k_w", "Unicycle: angular.z = k_w x (heading error), clipped to "
             "+-unicycle_w_max", "1/s", 0.0, 100.0),
        Spec("unicycle_w_max", "Unicycle: turn-rate limit", "rad/s", 0.0, 100.0),
        Spec("geofence", "[xmin, ymin, xmax, ymax] inside the domain: a command that would "
             "take a vehicle out of it in one step is clipped at its edge ([]: the domain)",
             "m", range="[] or a rectangle in the domain"),
        Spec("stopping_time", "Geofence horizon beyond the step: a command is clipped so "
             "that position + v (dt + stopping_time) stays inside; a vehicle that follows its "
             "command with a first-order lag tau approaches the fence critically damped, "
             "without overshoot, from dt + stopping_time >= 4 tau", "s", 0.0, 60.0),
        Spec("input_timeout", "A sensor's commands are zero while its <sensor>/odom (once it "
             "has come) or the estimate is older than this on the node clock (0: off; else "
             "more than time.dt and than the odometry period; the default is two steps "
             "where time.dt >= 1 s)", "s", 0.0, math.inf),
        Spec("time_source", "The node's time for the input_timeout and look-ahead checks: "
             "clock (the node clock: /clock with use_sim_time, else system time) or inputs "
             "(the newest stamp of its accepted readings and estimates: no /clock wake per "
             "step; needs intake grid or batch and use_sim_time false; hazard run's lockstep, "
             "where the cycle bounds how far the inputs run ahead)"),
        Spec("odometry", "Subscribe to each <sensor>/odom (true), or take each vehicle's "
             "position from its readings alone (false: a simulated plant reads at the pose it "
             "publishes; needs command_frame map and vehicle_kind holonomic; hazard run with "
             "simulated vehicles)"),
        Spec("min_command_subscribers", "Hold the commands of each cmd_vel, in order, until it "
             "has this many subscribers (cmd_vel is volatile: hazard run --record: 2, the plant "
             "and the recorder)", "", 0, 1000),
    ),
}
NODE_DEFAULTS: dict[str, dict[str, Any]] = {
    "plant": {"mode": "lockstep", "rate": 1.0, "command_timeout": 0.5, "odom_every": 1,
              "min_clock_subscribers": 0, "peer_timeout": 0.0, "wait_log_period": 5.0,
              "vehicles": "simulated", "odom_frame": "map", "odom_offset": [0.0, 0.0, 0.0],
              "odom_timeout": 0.5, "odom_time": "sim", "odom_future_tolerance": 0.05,
              "peer_check": "warn", "max_memory": 0, "executor": "single",
              "readings": "per_sensor"},
    "observer": {"peer_check": "warn", "max_steps_ahead": 100, "max_memory": 0,
                 "executor": "single",
                 "intake": "grid", "max_latency": 0.2, "reading_gap": 2.0,
                 "future_tolerance": 0.05, "reading_hold": 0.25},
    "guidance": {"peer_check": "warn", "max_steps_ahead": 100, "max_memory": 0,
                 "executor": "single",
                 "intake": "grid", "max_latency": 0.2, "reading_gap": 2.0,
                 "future_tolerance": 0.05,
                 "state_file": "", "command_frame": "map", "vehicle_kind": "holonomic",
                 "unicycle_k_v": 1.0, "unicycle_k_w": 2.0, "unicycle_w_max": 1.5,
                 "geofence": [], "stopping_time": 0.0, "input_timeout": 1.0,
                 "min_command_subscribers": 1, "time_source": "clock", "odometry": True},
}
CHOICES: dict[str, tuple[str, ...]] = {"mode": ("lockstep", "realtime"),
                                       "peer_check": ("fail", "warn", "off"),
                                       "vehicles": ("simulated", "external"),
                                       "odom_time": ("sim", "wall"),
                                       "command_frame": COMMAND_FRAMES,
                                       "vehicle_kind": VEHICLE_KINDS,
                                       "intake": ("grid", "batch", "stamped"),
                                       "readings": ("per_sensor", "batch", "both"),
                                       "time_source": ("clock", "inputs"),
                                       "executor": EXECUTORS}
ZERO_ALLOWED = frozenset({"peer_timeout", "odom_timeout", "odom_future_tolerance",
                          "input_timeout", "max_latency", "future_tolerance", "reading_hold",
                          "stopping_time"})
"""Float settings whose lower bound is allowed itself (0 = off)."""
ROS_BUILTIN = ("use_sim_time", "start_type_description_service", "autostart")
"""Parameters that rclpy (or hazard_msgs_py.lifecycle: ``autostart``) declares itself."""


def spec_for(name: str, node: str) -> Spec | None:
    """The Spec describing parameter ``name`` of ``node``, or None if it is not ours."""
    for s in (*NODE_SPECS.get(node, ()), *SCENARIO_SPECS):
        if fnmatch.fnmatchcase(name, s.pattern):
            depth_differs = name.count(".") != s.pattern.count(".")
            if "*" in s.pattern and depth_differs and not s.pattern.endswith(".*"):
                continue
            return s
    return None


def executor_choice(overrides: Mapping[str, Any]) -> str:
    """The ``executor`` a node's overrides ask for (default single). Raises ParameterError.

    A process picks its executor before any node is configured (``hazard run`` configures
    them over the lifecycle services, which the executor serves), so this reads the
    overrides alone; :func:`resolve` checks the same value again at configure."""
    value = _plain(overrides.get("executor", "single"))
    if value not in EXECUTORS:
        raise ParameterError(f"parameter 'executor' = {value!r}: allowed "
                             + ", ".join(EXECUTORS))
    return str(value)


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
    _check_combination(node, node_settings, overrides)
    _check_commands(node, scenario, node_settings, "input_timeout" in overrides)
    footprint.check(scenario, footprint.estimate(scenario).node(node),
                    node_settings["max_memory"] or None, f"the {node} node")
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


EXTERNAL_ONLY = ("odom_frame", "odom_offset", "odom_timeout", "odom_time",
                 "odom_future_tolerance")
"""Plant settings that only external vehicles use."""
SIMULATED_ONLY = ("command_timeout", "odom_every")
"""Plant settings that only simulated vehicles use (the plant takes no command and publishes
no odometry with external ones)."""


def _check_combination(node: str, settings: Mapping[str, Any],
                       given: Mapping[str, Any]) -> None:
    """Settings that are each fine but not together: a setting given for the other kind of
    vehicles (it would have no effect), external vehicles without mode realtime (lockstep
    steps on the commands of simulated vehicles), wall-clock odometry without rate 1 (its
    stamps are mapped onto step times by a fixed offset)."""
    if node == "guidance":
        _check_guidance_inputs(settings)
    if node != "plant":
        return
    vehicles = settings["vehicles"]
    unused = [k for k in (SIMULATED_ONLY if vehicles == "external" else EXTERNAL_ONLY)
              if k in given]
    if unused:
        raise ParameterError(f"parameter '{unused[0]}' has no effect with 'vehicles' = "
                             f"{vehicles!r}: allowed only with 'vehicles' = "
                             f"{'simulated' if vehicles == 'external' else 'external'!r}")
    if vehicles != "external":
        return
    if settings["readings"] != "per_sensor":
        raise ParameterError(f"parameter 'readings' = {settings['readings']!r} needs parameter "
                             "'vehicles' = 'simulated' (external vehicles' readings come each "
                             "at its own pose, some withheld): allowed per_sensor")
    if settings["mode"] != "realtime":
        raise ParameterError(f"parameter 'vehicles' = 'external' needs parameter 'mode' = "
                             f"'realtime', got 'mode' = {settings['mode']!r} (lockstep steps "
                             "on the commands of simulated vehicles)")
    if settings["odom_time"] == "wall" and settings["rate"] != 1.0:
        raise ParameterError(f"parameter 'odom_time' = 'wall' needs parameter 'rate' = 1.0, got "
                             f"'rate' = {settings['rate']!r} (wall-clock odometry stamps map onto "
                             "step times one to one)")


def _check_guidance_inputs(settings: Mapping[str, Any]) -> None:
    """time_source inputs needs the grid intake (the stamped intake steps on the node clock);
    odometry false needs commands that need no heading (map frame, holonomic)."""
    if settings["time_source"] == "inputs" and settings["intake"] == "stamped":
        raise ParameterError("parameter 'time_source' = 'inputs' needs parameter 'intake' = "
                             "'grid' or 'batch', got 'intake' = 'stamped' (the stamped intake "
                             "steps on the node clock)")
    if not settings["odometry"]:
        for key, want in (("command_frame", "map"), ("vehicle_kind", "holonomic")):
            if settings[key] != want:
                raise ParameterError(f"parameter 'odometry' = false needs parameter '{key}' = "
                                     f"{want!r}, got {settings[key]!r} (it needs the "
                                     "odometry's heading)")


def _check_commands(node: str, scenario: Scenario, settings: dict[str, Any],
                    timeout_given: bool = True) -> None:
    """The guidance's command settings together (hazard_msgs_py.commands): unicycle needs
    base_link, the geofence lies in the domain (``[]`` becomes the domain, so the declared
    parameter shows the fence in use), input_timeout is 0 or more than time.dt. The default
    input_timeout (1 s) becomes two steps where a step is at least that long."""
    if node != "guidance":
        return
    dt = scenario.time.dt
    if not timeout_given and 0.0 < settings["input_timeout"] <= dt:
        settings["input_timeout"] = 2.0 * dt
    try:
        shaper = CommandShaper.from_settings(settings, scenario.domain.lx, scenario.domain.ly)
        check_input_timeout(settings["input_timeout"], scenario.time.dt)
    except CommandError as exc:
        raise ParameterError(str(exc)) from None
    settings["geofence"] = shaper.fence.as_list()


def _check_setting(node: str, key: str, value: Any) -> Any:
    spec = spec_for(key, node)
    default = NODE_DEFAULTS[node][key]
    if key == "geofence":  # its rectangle is checked with the domain (_check_commands)
        if not isinstance(value, list) or any(
                isinstance(v, bool) or not isinstance(v, int | float) for v in value):
            raise ParameterError(f"parameter '{key}' = {value!r}: allowed [] (the domain) or "
                                 "[xmin, ymin, xmax, ymax] (m)")
        return [float(v) for v in value]
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"parameter '{key}' = {value!r}: allowed true, false")
        return value
    if key == "odom_offset":
        if not isinstance(value, list):
            raise ParameterError(f"parameter '{key}' = {value!r}: allowed [dx, dy, dyaw], three "
                                 "finite numbers (m, m, rad)")
        try:
            off = FrameOffset.from_sequence(value)
        except PoseError as exc:
            raise ParameterError(str(exc)) from None
        return [off.dx, off.dy, off.dyaw]
    if key == "odom_frame" and not (isinstance(value, str) and value):
        raise ParameterError(f"parameter '{key}' = {value!r}: allowed a non-empty frame id")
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


def _default_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"`{value}`" if value else "''"
    return f"{value!r}"


def _node_range(s: Spec) -> str:
    if s.lo is None:
        return ""
    if isinstance(s.lo, int) and isinstance(s.hi, int):
        return f"[{s.lo}, {s.hi}]"
    if s.hi is None or math.isinf(s.hi):
        return f"[{s.lo:g}, inf)" if s.pattern in ZERO_ALLOWED else f"({s.lo:g}, inf)"
    return f"[{s.lo:g}, {s.hi:g}]" if s.pattern in ZERO_ALLOWED else f"({s.lo:g}, {s.hi:g}]"


def markdown_table(node_specs: Mapping[str, Sequence[Spec]] = NODE_SPECS) -> str:
    """The README's parameter table: node settings, then every scenario entry."""
    rows = ["| parameter | node | units | default | range | description |",
            "|---|---|---|---|---|---|"]
    for node, specs in node_specs.items():
        for s in specs:
            ro = "" if s.read_only else " (settable at run time)"
            rng = s.range or (", ".join(CHOICES[s.pattern]) if s.pattern in CHOICES
                              else _node_range(s))
            default = _default_text(NODE_DEFAULTS.get(node, {}).get(s.pattern))
            rows.append(f"| `{s.pattern}` | {node} | {s.units} | {default} | {rng} | "
                        f"{s.description}{ro} |")
    for s in SCENARIO_SPECS:
        rows.append(f"| `{s.pattern}` | all | {s.units} | {_default_text(s.default)} | "
                    f"{s.range} | {s.description} |")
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
