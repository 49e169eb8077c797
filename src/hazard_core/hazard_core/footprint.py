"""Memory footprint of a scenario, estimated before anything is allocated.

A mesh inside the allowed range can still need more memory than the machine has (2000 x 2000
elements: ~4e6 unknowns, ~30 GB of sparse LU), and a process that grows until the kernel
kills it loses its work and says nothing useful. :func:`estimate` predicts the peak resident
memory of the in-process simulation and of each node process from the number of unknowns n,
and :func:`check` refuses a scenario beyond a budget with one ScenarioError naming the mesh.

The model (bytes), fitted to peak RSS measured here on the paper scenario at 21..400 elements
a side (400 to 159,201 unknowns; it over-predicts by 3-15 %):

* a process: ``BASE`` (the interpreter with numpy and scipy, 64 MiB);
* the discretization (matrices, quadrature data, loads): ``1200 n (q / 4)^2`` for q Gauss
  points per axis (at least ``1200 n``);
* each implicit integrator (plant and observer; their sparse LU factors, fill ~ n log n, and a
  16-column cache of the inverse): ``130 n log2 n + 128 n``;
* a covariance (``observer.kind: kalman``, or a sensor whose ``guidance.information`` is not
  ``error``): eight dense n x n arrays, ``64 n^2``.

The default budget is half of this machine's RAM (``MemTotal`` in /proc/meminfo).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from hazard_core.errors import ScenarioError
from hazard_core.scenario import Scenario

MiB = 2**20
GiB = 2**30
BASE = 64 * MiB
"""Resident memory of a Python process with numpy and scipy imported (bytes)."""
DEFAULT_FRACTION = 0.5
"""The default budget is this fraction of the machine's RAM."""
_FALLBACK_RAM = 4 * GiB
_SIZE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)(i?[bB])?\s*$")
_UNITS = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}


def unknowns(scenario: Scenario) -> int:
    """Number of unknowns n of the Galerkin model: mesh nodes minus the Dirichlet sides'."""
    dirichlet = {s for s, b in scenario.boundary.items() if b.kind == "dirichlet"}
    nx = scenario.mesh.nx + 1 - ("left" in dirichlet) - ("right" in dirichlet)
    ny = scenario.mesh.ny + 1 - ("bottom" in dirichlet) - ("top" in dirichlet)
    return max(nx, 0) * max(ny, 0)


@dataclass(frozen=True)
class Footprint:
    """Estimated peak resident memory (bytes) of the parts of a run (module docstring)."""

    n: int
    discretization: int
    integrator: int
    covariance: int

    @property
    def simulation(self) -> int:
        """The in-process simulation (``python -m hazard_core.study``): one process with the
        discretization, the plant's and the observer's integrators and any covariance."""
        return BASE + self.discretization + 2 * self.integrator + self.covariance

    def node(self, kind: str) -> int:
        """One node process: ``plant`` and ``observer`` each build the discretization and one
        integrator (the observer also any covariance); ``guidance`` at most the
        discretization."""
        if kind == "plant":
            return BASE + self.discretization + self.integrator
        if kind == "observer":
            return BASE + self.discretization + self.integrator + self.covariance
        return BASE + self.discretization

    @property
    def graph(self) -> int:
        """``hazard run``: the three node processes and the launcher with its run monitor."""
        return BASE + sum(self.node(k) for k in ("plant", "observer", "guidance"))


def estimate(scenario: Scenario) -> Footprint:
    """The :class:`Footprint` of ``scenario``, from its unknowns, quadrature and observer."""
    n = unknowns(scenario)
    q = scenario.mesh.quadrature
    disc = int(1200 * n * max(1.0, (q / 4) ** 2))
    integ = int(130 * n * math.log2(n + 2) + 128 * n)
    dense = scenario.observer.kind == "kalman" or any(
        s.guidance.information != "error" for s in scenario.sensors)
    return Footprint(n, disc, integ, 64 * n * n if dense else 0)


def machine_ram(meminfo: Path = Path("/proc/meminfo")) -> int:
    """This machine's RAM (bytes) from ``MemTotal``; 4 GiB where it cannot be read."""
    try:
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return _FALLBACK_RAM


def default_budget() -> int:
    """Half of this machine's RAM (bytes)."""
    return int(machine_ram() * DEFAULT_FRACTION)


def parse_size(text: str) -> int:
    """``"8G"``, ``"512M"``, ``"1.5GiB"``, ``"1000000"`` -> bytes (binary units). Raises
    ValueError naming the text."""
    m = _SIZE.match(text)
    if not m:
        raise ValueError(f"{text!r}: allowed a size such as 8G, 512M or 1000000 (bytes)")
    value = float(m.group(1)) * _UNITS[m.group(2).lower()]
    if not (1 <= value < 2**63):
        raise ValueError(f"{text!r}: allowed a size from 1 byte to 8 EiB")
    return int(value)


def format_size(n: float) -> str:
    """Bytes as ``"1.5 GiB"`` / ``"300 MiB"``."""
    return f"{n / GiB:.1f} GiB" if n >= GiB else f"{n / MiB:.0f} MiB"


def check(scenario: Scenario, need: int, budget: int | None, what: str) -> None:
    """Raise ScenarioError (naming ``mesh.nx``, or ``observer.kind`` when the covariance is
    what does not fit) if ``need`` bytes exceed ``budget`` (None: :func:`default_budget`).

    ``what`` says whose memory it is (``"the simulation"``, ``"the plant node"``).
    """
    limit = default_budget() if budget is None else budget
    if need <= limit:
        return
    fp = estimate(scenario)
    where = "the default budget, half of this machine's RAM" if budget is None \
        else "the budget"
    text = (f"a scenario that fits the memory budget: {what} would need about "
            f"{format_size(need)} ({fp.n} unknowns), more than {where} "
            f"({format_size(limit)}; --max-memory, or a node's max_memory, raises it)")
    if fp.covariance > limit / 2:
        raise ScenarioError("observer.kind", scenario.observer.kind,
                            text + "; the dense covariance alone is "
                            f"{format_size(fp.covariance)}")
    raise ScenarioError("mesh.nx", scenario.mesh.nx,
                        text + f"; the mesh is {scenario.mesh.nx} x {scenario.mesh.ny}")
