"""The plant: the true process, the vehicles and the sensors' physical readings.

Each step the plant moves every vehicle under its held command, advances the true field
``u`` one time step (the same Galerkin model and scheme the observer uses) and reads each
sensor at its new pose. A sensor's exposure is physical, so the plant also runs the sensor's
:class:`~hazard_core.mass.ExposureMeter`: once the accumulated mass reaches m_max the sensor
is inoperative, its readings are NaN ("no reading") and its vehicle is commanded to stop.

Sensor noise (``sensors.*.noise``, the std of a reading in field units): each reading gets
an independent N(0, noise^2) draw from the sensor's own generator,
``np.random.default_rng([time.seed, sensor index])``, one draw per reading taken (none once the
sensor is inoperative). A run is therefore reproducible, a sensor's noise does not depend on
how many other sensors there are, and the plant node (the same Plant) gives the same bits. A
sensor with noise 0 draws nothing. The exposure meter integrates the noisy reading: that is
what the sensor sees.

External vehicles (``Plant(..., external=True)``, the plant node's ``vehicles: external``): the
plant does not move the sensors. Each step is :meth:`Plant.advance` (the true field only) and
then :meth:`Plant.read_at` with the positions the real vehicles' odometry gives for the step's
time; a sensor whose position is withheld (None) gives no reading that step: NaN, no noise
draw, its meter not fed (the next reading's trapezoid bridges the gap). A top-edge sensor reads
on y = ly at its vehicle's x, a right-edge one on x = lx, as a simulated vehicle is projected.
The simulated path (:meth:`Plant.step`) is untouched by this.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hazard_core.arraytypes import FloatArray
from hazard_core.errors import HazardCoreError
from hazard_core.galerkin import Discretization, Stencil
from hazard_core.mass import ExposureMeter
from hazard_core.scenario import Scenario, SensorSpec
from hazard_core.stepper import Integrator
from hazard_core.vehicle import Vehicle


def sensor_stencil(disc: Discretization, spec: SensorSpec, x: float, y: float) -> Stencil:
    """The sensor's output functional at (x, y): Dirac (eq. (4)) or Gaussian kernel (eq. (3))."""
    if spec.model == "gaussian":
        return disc.mesh.gaussian_stencil(x, y, spec.sigma, disc.scenario.mesh.quadrature)
    return disc.mesh.point_stencil(x, y)


@dataclass(frozen=True)
class Measurements:
    """What the plant publishes at step k (t = k dt, s): poses (N, 2) m, velocities (N, 2) m/s
    and readings (N,), NaN where a sensor is inoperative. External vehicles: the poses read at
    (NaN where withheld) and NaN velocities (the vehicle's own odometry has them)."""

    k: int
    t: float
    positions: FloatArray
    velocities: FloatArray
    values: FloatArray


class Plant:
    """True process + vehicles + sensors for a scenario."""

    def __init__(self, scenario: Scenario, disc: Discretization | None = None, *,
                 external: bool = False) -> None:
        self.scenario = scenario
        self.disc = disc or Discretization(scenario)
        self.dt = scenario.time.dt
        self.integrator = Integrator(self.disc.M, self.disc.A, self.dt, scenario.time.scheme,
                                     self.disc.mass_matvec, label="true field")
        self.integrator.reset(self.disc.u0, self.disc.load(0.0))
        self.vehicles = [Vehicle(s, scenario.domain) for s in scenario.sensors]
        self.meters = [ExposureMeter(s.guidance.m_max, positive=s.guidance.dose == "positive")
                       for s in scenario.sensors]
        seed = scenario.time.seed
        self._noise = {i: (s.noise, np.random.default_rng([seed, i]))
                       for i, s in enumerate(scenario.sensors) if s.noise > 0.0}
        self.k = 0
        self.external = external
        self._values = np.zeros(len(self.vehicles))
        if external:  # step 0's readings wait for read_at
            self._values[:] = np.nan
            self._positions = np.full((len(self.vehicles), 2), np.nan)
            self._read_step: int | None = None
        else:
            self._read()

    @property
    def t(self) -> float:
        return self.k * self.dt

    @property
    def u(self) -> FloatArray:
        """The true state on the dofs."""
        return self.integrator.u

    def field(self) -> FloatArray:
        """The true field on the full node grid, shape (nx+1, ny+1)."""
        return self.disc.mesh.to_full(self.integrator.u)

    def alive(self) -> list[bool]:
        return [m.alive for m in self.meters]

    def _read(self) -> None:
        t = self.t
        for i, (veh, meter) in enumerate(zip(self.vehicles, self.meters, strict=True)):
            if not meter.alive:
                self._values[i] = np.nan
                continue
            x, y = veh.position.tolist()  # plain floats
            self._sample(i, x, y, t)

    def _sample(self, i: int, x: float, y: float, t: float) -> None:
        """Sensor i's reading at (x, y) m and time t: its stencil on the true state, plus its
        seeded noise; the exposure meter takes it."""
        veh, meter = self.vehicles[i], self.meters[i]
        z = sensor_stencil(self.disc, veh.spec, x, y).apply(self.integrator.u)
        noisy = self._noise.get(i)
        if noisy is not None:
            z += noisy[0] * float(noisy[1].standard_normal())
        meter.update(t, z)
        self._values[i] = z

    def measurements(self) -> Measurements:
        if self.external:
            return Measurements(self.k, self.t, self._positions.copy(),
                                np.full((len(self.vehicles), 2), np.nan), self._values.copy())
        return Measurements(
            self.k, self.t,
            np.array([v.position for v in self.vehicles]),
            np.array([v.velocity for v in self.vehicles]),
            self._values.copy(),
        )

    def read_at(self, positions: Sequence[tuple[float, float] | None]) -> None:
        """External vehicles: take step k's readings with sensor i at ``positions[i]`` (x, y)
        m in ``map``, or none for a None (withheld). Once per step.

        Raises:
            HazardCoreError: not an external plant, a second call for the step, the wrong
                number of positions, or a position that is not finite or outside the domain
                (the caller withholds those).
        """
        if not self.external:
            raise HazardCoreError("read_at: this plant moves its own vehicles (external=False)")
        if self._read_step == self.k:
            raise HazardCoreError(f"read_at: step {self.k} has been read already")
        if len(positions) != len(self.vehicles):
            raise HazardCoreError(f"read_at: {len(positions)} positions for "
                                  f"{len(self.vehicles)} sensors")
        lx, ly = self.scenario.domain.lx, self.scenario.domain.ly
        for pos in positions:
            if pos is not None and not (0.0 <= pos[0] <= lx and 0.0 <= pos[1] <= ly):
                raise HazardCoreError(f"read_at: position {pos!r} is not in the domain "
                                      f"[0, {lx!r}] x [0, {ly!r}]")
        self._read_step = self.k
        t = self.t
        for i, (veh, meter, pos) in enumerate(zip(self.vehicles, self.meters, positions,
                                                  strict=True)):
            if pos is None:
                self._positions[i] = np.nan
                self._values[i] = np.nan
                continue
            x, y = float(pos[0]), float(pos[1])
            if veh.spec.edge == "top":
                y = ly
            elif veh.spec.edge == "right":
                x = lx
            self._positions[i] = (x, y)
            if not meter.alive:
                self._values[i] = np.nan
                continue
            self._sample(i, x, y, t)

    def advance(self) -> None:
        """External vehicles: advance the true field from t_k to t_{k+1}; the new step's
        readings wait for :meth:`read_at` (NaN until then).

        Raises:
            HazardCoreError: not an external plant.
        """
        if not self.external:
            raise HazardCoreError("advance: this plant moves its own vehicles; use step()")
        self.k += 1
        self.integrator.advance(self.disc.load(self.t))
        self._values[:] = np.nan
        self._positions[:] = np.nan

    def step(self, commands: FloatArray) -> None:
        """Advance from t_k to t_{k+1} with the velocity commands (N, 2) m/s held over the step.

        Inoperative sensors' vehicles get a zero command whatever is passed.

        Raises:
            HazardCoreError: an external plant (its vehicles are not simulated).
        """
        if self.external:
            raise HazardCoreError("step: the vehicles are external; use advance() and read_at()")
        cmds = np.asarray(commands, dtype=np.float64).reshape(len(self.vehicles), 2)
        for veh, meter, c in zip(self.vehicles, self.meters, cmds, strict=True):
            veh.step(c if meter.alive else np.zeros(2), self.dt)
        self.k += 1
        self.integrator.advance(self.disc.load(self.t))
        self._read()
