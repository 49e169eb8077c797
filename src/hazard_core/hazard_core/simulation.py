"""The in-process simulation loop: the reference the node graph must reproduce exactly.

One cycle at step k runs the same calls, in the same order and on the same arrays, as the
lockstep graph: the plant's measurements and true field at t_k -> the observer brings the
estimate to t_k and forms the error field -> the guidance updates masses and modes and
commands velocities -> the plant steps to t_{k+1}. The guidance is handed the estimate and the
estimate's covariance only when one of its sensors' measures uses them (``Guidance.needs_*``),
so the paper's path computes nothing more than before. The true field goes to the observer
as the plant's dof vector, where the node gets the full nodal field and drops the Dirichlet
nodes again: the same values, without the round trip. Recorders (py-pde's trackers) plug
into the loop without the models knowing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from hazard_core.arraytypes import FloatArray
from hazard_core.galerkin import Discretization
from hazard_core.guidance import Guidance, GuidanceOutput
from hazard_core.observer import Observer, ObserverOutput
from hazard_core.plant import Measurements, Plant
from hazard_core.policy import Event
from hazard_core.scenario import Scenario


class Recorder(Protocol):
    def record(self, meas: Measurements, obs: ObserverOutput, guid: GuidanceOutput) -> None: ...


@dataclass
class TrajectoryRecorder:
    """Samples every ``every`` steps: time, mass and pose of each sensor, L2 error."""

    every: int = 1
    t: list[float] = field(default_factory=list)
    mass: list[list[float]] = field(default_factory=list)
    position: list[FloatArray] = field(default_factory=list)
    l2_error: list[float] = field(default_factory=list)
    commands: list[FloatArray] = field(default_factory=list)
    modes: list[list[str]] = field(default_factory=list)

    def record(self, meas: Measurements, obs: ObserverOutput, guid: GuidanceOutput) -> None:
        if meas.k % self.every:
            return
        self.t.append(meas.t)
        self.mass.append([h.mass for h in guid.health])
        self.position.append(meas.positions.copy())
        self.l2_error.append(obs.l2_error)
        self.commands.append(guid.commands.copy())
        self.modes.append([h.mode.value for h in guid.health])


@dataclass(frozen=True)
class SimulationResult:
    """Events per sensor and the final objects of a run."""

    scenario: Scenario
    events: dict[str, list[Event]]
    plant: Plant
    observer: Observer
    guidance: Guidance


def simulate(scenario: Scenario, recorders: Sequence[Recorder] = (),
             steps: int | None = None,
             progress: Callable[[int, int], None] | None = None) -> SimulationResult:
    """Run ``scenario`` over [0, t_end] (or ``steps`` steps) in-process."""
    disc = Discretization(scenario)
    plant = Plant(scenario, disc)
    observer = Observer(scenario, disc)
    guidance = Guidance(scenario, disc.mesh)
    n = scenario.time.steps if steps is None else steps
    for k in range(n + 1):
        meas = plant.measurements()
        obs = observer.update(k, meas.positions, meas.values, plant.u)
        guid = guidance.update(k, meas.positions, meas.values, obs.error,
                               estimate=obs.estimate if guidance.needs_estimate else None,
                               covariance=obs.covariance if guidance.needs_covariance else None)
        for rec in recorders:
            rec.record(meas, obs, guid)
        if progress is not None:
            progress(k, n)
        if k < n:
            plant.step(guid.commands)
    return SimulationResult(scenario, {k: list(v) for k, v in guidance.events.items()},
                            plant, observer, guidance)


def sample_every(dt: float, period: float) -> int:
    """Steps between samples for a sampling period (s)."""
    n = max(1, round(period / dt))
    if not math.isclose(n * dt, period, rel_tol=1e-9):
        raise ValueError(f"sampling period {period} s is not a multiple of dt = {dt} s")
    return n

