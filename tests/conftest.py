"""Shared fixtures of the test suite.

Core tests (``tests/test_core_*.py``) use:

* ``rng``: a seeded numpy Generator, so every random case is reproducible;
* ``make_scenario``: builds a validated :class:`hazard_core.scenario.Scenario` from a small,
  cheap base (unit square, 8 x 8 elements, pure diffusion, Dirichlet all round, one interior
  Dirac sensor) updated by nested overrides; see :func:`build_scenario`.

Python warnings are already errors (``filterwarnings = error`` in pyproject.toml); for the core
tests numpy floating-point errors (overflow, division by zero, invalid operations) raise too.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np
import pytest

BASE_SCENARIO: dict[str, Any] = {
    "name": "test",
    "domain": {"lx": 1.0, "ly": 1.0},
    "mesh": {"nx": 8, "ny": 8, "quadrature": 4},
    "pde": {"diffusion_x": 1.0, "diffusion_y": 1.0, "advection_x": 0.0, "advection_y": 0.0,
            "reaction": 0.0, "source_b": 0.0, "source_f": 0.0, "initial": 0.0},
    "time": {"t_end": 1.0, "dt": 0.01, "scheme": "bdf2"},
    "sensors": {"s0": {"edge": "interior", "position": [0.5, 0.5]}},
}


# Peak memory. getrusage's ru_maxrss survives exec (a child started by vfork/posix_spawn from a
# large pytest process reports the parent's peak) and never falls, so a bound on it can pass
# without measuring anything. /proc/self/status's VmHWM belongs to the process's own address
# space, and writing 5 to /proc/self/clear_refs resets it (Linux >= 4.0).
PEAK_KB_SNIPPET = ("int(next(l for l in open('/proc/self/status') if l.startswith('VmHWM'))"
                   ".split()[1])")
"""A Python expression for the running process's peak RSS (kB), for code run in a child."""


def reset_peak_rss() -> None:
    """Start a new peak-RSS measurement of this process (see :func:`peak_rss_kb`)."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def peak_rss_kb() -> int:
    """This process's peak RSS (kB) since it started or since :func:`reset_peak_rss`."""
    with open("/proc/self/status") as f:
        return int(next(line for line in f if line.startswith("VmHWM")).split()[1])


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if key != "sensors" and isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def set_key(data: Mapping[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A deep copy of a scenario dict with the entry at dotted ``path`` set to ``value``
    (missing sections created), e.g. ``set_key(d, "sensors.s0.vehicle.v_max", -1.0)``."""
    out = copy.deepcopy(dict(data))
    node = out
    parts = path.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def build_scenario(overrides: Mapping[str, Any] | None = None) -> Any:
    """The base scenario with ``overrides`` merged in section by section (nested mappings are
    merged recursively; ``sensors``, when given, replaces the base sensors entirely)."""
    from hazard_core.scenario import scenario_from_dict

    return scenario_from_dict(_merge(BASE_SCENARIO, overrides or {}))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240607)


@pytest.fixture
def make_scenario() -> Callable[..., Any]:
    """``make_scenario({"mesh": {"nx": 16}, ...})`` -> validated Scenario (see build_scenario)."""
    return build_scenario


@pytest.fixture(autouse=True)
def _numpy_errors_raise(request: pytest.FixtureRequest) -> Iterator[None]:
    if not request.node.path.name.startswith("test_core_"):
        yield
        return
    with np.errstate(over="raise", divide="raise", invalid="raise"):
        yield


# ------------------------------------------------------------------------------------------
# Node-graph tests (tests/test_graph.py, tests/test_nodes_cli.py); helpers in graph_helpers.py
# ------------------------------------------------------------------------------------------


@pytest.fixture
def domain_id() -> int:
    """A ROS_DOMAIN_ID of this test alone (1..232)."""
    from graph_helpers import next_domain_id

    return next_domain_id()


@pytest.fixture
def launcher(tmp_path: Any) -> Iterator[Any]:
    """Starts processes (``launcher.node``, ``.graph``, ``.start``) and stops every one of
    them at the end of the test: SIGINT to its process group, then SIGKILL."""
    from graph_helpers import Launcher

    launch = Launcher(tmp_path / "logs")
    try:
        yield launch
    finally:
        launch.close()


@pytest.fixture
def probe(domain_id: int) -> Iterator[Any]:
    """An in-test ROS node on the test's domain, on its own rclpy Context (shut down after)."""
    from graph_helpers import Probe

    node = Probe(domain_id)
    try:
        yield node
    finally:
        node.close()
