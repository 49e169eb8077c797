"""What every hazard node shares: parameters from the scenario, and the Jazzy ``main()``.

:func:`configure` reads the node's parameter overrides (``--params-file``, ``-p``), validates
them into a frozen Scenario and node settings (:mod:`hazard_msgs_py.params`), then declares
every parameter with its descriptor so ``ros2 param list/describe`` show the whole problem.
:func:`run` is the ros2/demos main: init, build, spin, KeyboardInterrupt and
ExternalShutdownException end it quietly, and the node is always destroyed. A configuration
error ends the process with one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import ok, try_shutdown

from hazard_core.errors import HazardCoreError
from hazard_core.scenario import Scenario
from hazard_msgs_py.exceptions import HazardMsgsError
from hazard_msgs_py.params import ParameterError, node_parameters, resolve, spec_for

EXIT_CONFIG = 2
_BIG = sys.float_info.max


class ConfigError(HazardMsgsError):
    """The node cannot start with its parameters (one line, names the parameter)."""


def _descriptor(name: str, node_kind: str, value: Any) -> ParameterDescriptor:
    spec = spec_for(name, node_kind)
    desc = ParameterDescriptor(name=name)
    if spec is None:
        return desc
    desc.description = spec.description + (f" [{spec.units}]" if spec.units else "")
    desc.read_only = spec.read_only
    if isinstance(value, bool):
        desc.type = ParameterType.PARAMETER_BOOL
    elif isinstance(value, int):
        desc.type = ParameterType.PARAMETER_INTEGER
        if spec.lo is not None and spec.hi is not None and math.isfinite(spec.hi):
            desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                               step=1)]
    elif isinstance(value, float):
        desc.type = ParameterType.PARAMETER_DOUBLE
        if spec.lo is not None:
            hi = spec.hi if spec.hi is not None and math.isfinite(spec.hi) else _BIG
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                            to_value=float(hi), step=0.0)]
    elif isinstance(value, str):
        desc.type = ParameterType.PARAMETER_STRING
    elif isinstance(value, list) and all(isinstance(v, float) for v in value):
        desc.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    return desc


def configure(node: Node, kind: str) -> tuple[Scenario, dict[str, Any]]:
    """Validate the node's overrides, declare all its parameters; return (scenario, settings).

    Raises ConfigError with one line naming the parameter, its value and what is allowed.
    """
    # rclpy keeps the parsed --params-file / -p values of this node in _parameter_overrides
    # (stable since Dashing); we validate them as a whole before declaring anything.
    overrides = {name: p.value for name, p in node._parameter_overrides.items()}
    try:
        scenario, settings = resolve(kind, overrides)
    except (ParameterError, HazardCoreError) as exc:
        raise ConfigError(str(exc)) from None
    base = str(overrides.get("scenario", "paper"))
    for name, value in node_parameters(kind, scenario, settings, base).items():
        v = [float(x) for x in value] if isinstance(value, list) else value
        try:
            node.declare_parameter(name, v, _descriptor(name, kind, v), ignore_override=True)
        except Exception as exc:  # rclpy raises several types for type/range problems
            raise ConfigError(f"parameter '{name}' = {value!r}: {exc}") from None
    return scenario, settings


def quiet_pub() -> PublisherEventCallbacks:
    """Event callbacks for a hot-path publisher: none. rclpy's default QoS-event handlers (two
    per entity) are re-added to the wait set on every executor wake; on the lockstep topics,
    whose QoS all come from :mod:`hazard_msgs_py.qos`, they cost more than they tell."""
    return PublisherEventCallbacks(use_default_callbacks=False)


def quiet_sub() -> SubscriptionEventCallbacks:
    """Event callbacks for a hot-path subscription: none (see :func:`quiet_pub`)."""
    return SubscriptionEventCallbacks(use_default_callbacks=False)


def params_file_problem(path: str) -> str | None:
    """Why a --params-file cannot be used (one line), or None if it reads as a YAML mapping."""
    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        return exc.strerror or str(exc)
    except yaml.YAMLError as exc:
        return "invalid YAML: " + " ".join(str(exc).split())
    if not isinstance(data, dict):
        return "not a mapping of node name -> ros__parameters"
    return None


def run(factory: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """Jazzy main(): returns the process exit code (0, or 2 on a configuration error)."""
    argv = list(args) if args is not None else sys.argv
    for flag, path in itertools.pairwise(argv):
        if flag == "--params-file":  # rcl would print its own multi-line error first
            problem = params_file_problem(path)
            if problem:
                print(f"{name}: error: cannot read params file '{path}': {problem}",
                      file=sys.stderr)
                return EXIT_CONFIG
    try:
        rclpy.init(args=list(args) if args is not None else None)
    except Exception as exc:  # a missing or malformed --params-file fails here
        print(f"{name}: error: cannot start: {str(exc).splitlines()[0]}", file=sys.stderr)
        return EXIT_CONFIG
    node: Node | None = None
    code = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except ConfigError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if ok():
            raise
        # SIGINT shut the context down while the executor was between its checks (an rclpy
        # race that raises from the wait): that is a clean stop, not a failure.
    finally:
        if node is not None:
            node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    return code
