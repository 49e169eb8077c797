"""Guidance of all sensors: accumulated mass, mode machine, and velocity commands.

Per step and sensor: the reading updates the sensor's :class:`ExposureMeter` (eq. (8)); the
mode machine walks the step's mass curve and records located events (Tables I/II, Def. 3,
eq. (9)); the gradient of the estimation error at the sensor's pose gives the direction and
eq. (13) the speed. With ``mass_coupling: collective`` the modes follow the sensors' mean mass
(the collective accumulated measurements of [14]); speed and death stay per sensor.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hazard_core.arraytypes import FloatArray
from hazard_core.galerkin import TensorMesh
from hazard_core.mass import ExposureMeter, MassSegment
from hazard_core.policy import Event, Mode, ModeMachine, velocity_command
from hazard_core.scenario import Scenario


@dataclass(frozen=True)
class SensorHealth:
    """Health of one sensor after a step (masses in reading units x s)."""

    name: str
    mode: Mode
    mass: float
    m_thresh: float
    m_max: float

    @property
    def life_left(self) -> float:
        return max(0.0, 1.0 - self.mass / self.m_max)


@dataclass(frozen=True)
class GuidanceOutput:
    """Commands (N, 2) m/s (map frame), health per sensor and the events of this step."""

    k: int
    t: float
    commands: FloatArray
    health: tuple[SensorHealth, ...]
    events: tuple[tuple[str, Event], ...]
    gradients: FloatArray


class Guidance:
    """Mixed guidance for every sensor of a scenario."""

    def __init__(self, scenario: Scenario, mesh: TensorMesh | None = None) -> None:
        self.scenario = scenario
        dom, msh = scenario.domain, scenario.mesh
        dirichlet = frozenset(s for s, b in scenario.boundary.items() if b.kind == "dirichlet")
        self.mesh = mesh or TensorMesh(dom.lx, dom.ly, msh.nx, msh.ny, dirichlet)
        self.meters = [ExposureMeter(s.guidance.m_max) for s in scenario.sensors]
        self.machines = [ModeMachine(s.guidance) for s in scenario.sensors]
        self.events: dict[str, list[Event]] = {s.name: [] for s in scenario.sensors}
        self.collective = scenario.guidance.mass_coupling == "collective"
        self.k = -1

    def operative(self) -> list[bool]:
        return [m.alive for m in self.meters]

    def state(self) -> dict[str, Any]:
        """Everything a restarted guidance needs to resume where this one is: the last step,
        each sensor's exposure (mass, last reading, death) and mode (the averse latch), and
        the events so far. Plain JSON types; floats round-trip exactly through JSON."""
        return {
            "k": self.k,
            "sensors": {
                spec.name: {
                    "m": meter.m, "alive": meter.alive, "death_time": meter.death_time,
                    "last_t": meter.last_t, "last_z": meter.last_z, "mode": machine.mode.value,
                    "events": [[e.t, e.mode.value, e.m] for e in self.events[spec.name]],
                }
                for spec, meter, machine in zip(self.scenario.sensors, self.meters,
                                                self.machines, strict=True)
            },
        }

    def restore(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state` of a guidance of the same scenario.

        A sensor's exposure is physical: it is never reset. The next :meth:`update` continues
        the mass integral from the last reading kept here (trapezoid), across any gap.
        Raises ValueError if ``state`` does not fit this scenario (names, values).
        """
        try:
            k = int(state["k"])
            sensors = state["sensors"]
            if set(sensors) != {s.name for s in self.scenario.sensors}:
                raise ValueError(f"sensors {sorted(sensors)} are not the scenario's "
                                 f"{sorted(s.name for s in self.scenario.sensors)}")
            for spec, meter, machine in zip(self.scenario.sensors, self.meters, self.machines,
                                            strict=True):
                st = sensors[spec.name]
                m = float(st["m"])
                if not (math.isfinite(m) and 0.0 <= m <= meter.m_max):
                    raise ValueError(f"sensor {spec.name}: mass {m!r} not in [0, m_max]")
                meter.m, meter.alive = m, bool(st["alive"])
                meter.death_time = None if st["death_time"] is None else float(st["death_time"])
                meter.last_t = None if st["last_t"] is None else float(st["last_t"])
                meter.last_z = float(st["last_z"])
                machine.mode = Mode(st["mode"])
                self.events[spec.name] = [Event(float(t), Mode(mode), float(em))
                                          for t, mode, em in st["events"]]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"guidance state lacks or mistypes {exc}") from None
        self.k = k

    def update(self, k: int, positions: FloatArray, values: FloatArray,
               error: FloatArray) -> GuidanceOutput:
        """Step k: readings (N,) at poses (N, 2) and the error field (nx+1, ny+1)."""
        if k <= self.k:
            raise ValueError(f"guidance step {k} is not after the last step {self.k}")
        t = k * self.scenario.time.dt
        first = self.k < 0
        self.k = k
        sensors = self.scenario.sensors
        new_events: list[tuple[str, Event]] = []
        segs: list[MassSegment | None] = []
        died: list[bool] = []
        for meter, v in zip(self.meters, values, strict=True):
            was_alive = meter.alive
            if was_alive and not math.isfinite(v):
                meter.kill(t)
                segs.append(None)
            else:
                segs.append(meter.update(t, float(v)) if was_alive else None)
            died.append(was_alive and not meter.alive)
        if self.collective and any(s is not None for s in segs):
            ref = next(s for s in segs if s is not None)
            filled = [s if s is not None else MassSegment(ref.t0, ref.dt, m.m, 0.0, 0.0)
                      for s, m in zip(segs, self.meters, strict=True)]
            mode_segs: list[MassSegment | None] = [MassSegment.mean(filled)] * len(segs)
        else:
            mode_segs = segs
        for i, (spec, meter, machine) in enumerate(zip(sensors, self.meters, self.machines,
                                                        strict=True)):
            if machine.mode is Mode.INOPERATIVE:
                continue
            seg = mode_segs[i]
            if first:
                machine.start(meter.m)
            elif seg is not None:
                until = None
                own = segs[i]
                if died[i] and own is not None and meter.death_time is not None:
                    until = meter.death_time - own.t0
                for ev in machine.advance(seg, until):
                    new_events.append((spec.name, ev))
            if died[i]:
                dt_ = meter.death_time if meter.death_time is not None else t
                new_events.append((spec.name, machine.kill(dt_, meter.m)))
        for name, ev in new_events:
            self.events[name].append(ev)
        commands = np.zeros((len(sensors), 2))
        grads = np.zeros((len(sensors), 2))
        smoothed = [s.guidance.gradient == "smoothed" for s in sensors]
        for i, (spec, meter, machine) in enumerate(zip(sensors, self.meters, self.machines,
                                                        strict=True)):
            x, y = float(positions[i, 0]), float(positions[i, 1])
            g = (self.mesh.smoothed_gradient_at(error, x, y) if smoothed[i]
                 else self.mesh.gradient_at(error, x, y))
            grads[i] = g
            commands[i] = velocity_command(machine.mode, g, meter.m, spec.guidance,
                                           spec.vehicle.v_max, spec.edge)
        health = tuple(SensorHealth(s.name, mc.mode, mt.m, s.guidance.m_thresh, s.guidance.m_max)
                       for s, mt, mc in zip(sensors, self.meters, self.machines, strict=True))
        return GuidanceOutput(k, t, commands, health, tuple(new_events), grads)
