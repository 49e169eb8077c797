"""The Luenberger observer of eq. (5) with the kernels of eq. (6), on the Galerkin model.

Each sensor s contributes the output injection ``kappa_s q_s (y_s - q_s . u_hat)``: ``q_s`` is
the sensor's functional at its pose (Dirac or Gaussian), ``kappa_s`` is ``kappa_interior`` for
an interior sensor, and ``kappa_top`` (``kappa_right``) times the normal diffusion coefficient
at the sensor for a top (right) boundary sensor, because there the kernel enters through the
Robin condition of eq. (5), i.e. through the diffusive flux. The injection is implicit (at the
new time, with the reading and pose of that time), as its stiffness requires.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from hazard_core.arraytypes import FloatArray
from hazard_core.galerkin import Discretization
from hazard_core.plant import sensor_stencil
from hazard_core.scenario import Scenario
from hazard_core.stepper import Injection, Integrator


class ObserverOutput:
    """Observer output at step k (t = k dt, s). Fields are full nodal arrays (nx+1, ny+1);
    norms are L2(Omega). Each is computed on first access only: the in-process loop needs the
    error field every step but the norms only when it records them, the node all of them."""

    def __init__(self, k: int, t: float, disc: Discretization, u_hat: FloatArray,
                 u: FloatArray | None) -> None:
        self.k, self.t = k, t
        self._disc, self._u_hat, self._u = disc, u_hat, u
        self._e = None if u is None else u - u_hat

    @cached_property
    def estimate(self) -> FloatArray:
        return self._disc.mesh.to_full(self._u_hat)

    @cached_property
    def error(self) -> FloatArray | None:
        """e = u - u_hat, or None when no truth was given."""
        return None if self._e is None else self._disc.mesh.to_full(self._e)

    @cached_property
    def _norms(self) -> tuple[float, float, float]:
        if self._u is None or self._e is None:
            return math.nan, self._disc.l2_norm(self._u_hat), math.nan
        n_e, n_hat, n_u = self._disc.l2_norms(self._e, self._u_hat, self._u)
        return n_e, n_hat, n_u

    @property
    def l2_error(self) -> float:
        return self._norms[0]

    @property
    def estimate_norm(self) -> float:
        return self._norms[1]

    @property
    def truth_norm(self) -> float:
        return self._norms[2]


class Observer:
    """Galerkin Luenberger estimator fed by all sensors (one centralized estimate)."""

    def __init__(self, scenario: Scenario, disc: Discretization | None = None) -> None:
        self.scenario = scenario
        self.disc = disc or Discretization(scenario)
        self.dt = scenario.time.dt
        self.integrator = Integrator(self.disc.M, self.disc.A, self.dt, scenario.time.scheme,
                                     self.disc.mass_matvec)
        self.k = -1
        self._source = scenario.observer.model_source

    def gain(self, index: int, x: float, y: float) -> float:
        """The injection gain (1/s) of sensor ``index`` at (x, y); see the module docstring."""
        spec, obs, sc = self.scenario.sensors[index], self.scenario.observer, self.scenario
        dom = sc.domain
        if spec.edge == "top":
            return obs.kappa_top * sc.pde.diffusion_y.scalar(x=x, y=y, lx=dom.lx, ly=dom.ly)
        if spec.edge == "right":
            return obs.kappa_right * sc.pde.diffusion_x.scalar(x=x, y=y, lx=dom.lx, ly=dom.ly)
        return obs.kappa_interior

    @property
    def u_hat(self) -> FloatArray:
        return self.integrator.u

    def injection(self, positions: FloatArray, values: FloatArray) -> Injection:
        """The injection of the sensors that have a reading (finite value)."""
        stencils, gains, ys = [], [], []
        for i, (spec, (x, y), v) in enumerate(zip(self.scenario.sensors, positions, values,
                                                  strict=True)):
            if not math.isfinite(v):
                continue
            stencils.append(sensor_stencil(self.disc, spec, float(x), float(y)))
            gains.append(self.gain(i, float(x), float(y)))
            ys.append(float(v))
        return Injection(tuple(stencils), np.array(gains), np.array(ys))

    def update(self, k: int, positions: FloatArray, values: FloatArray,
               truth: FloatArray | None = None) -> ObserverOutput:
        """Bring the estimate to step k using the readings of step k.

        ``k = 0`` (re)starts from u_hat(0). A gap (k > last + 1) is bridged with the same
        readings held (zero-order hold); a step at or before the last one raises ValueError.
        ``truth`` (full array), when given, yields the error field e = u - u_hat.
        """
        inj = self.injection(positions, values)
        if k == 0 or self.k < 0:
            u0 = self.disc.mesh.interpolate(self.scenario.observer.initial)
            self.integrator.reset(u0, self.disc.load(0.0, source=self._source), inj)
            self.k = 0
        elif k <= self.k:
            raise ValueError(f"observer step {k} is not after the last step {self.k}")
        for j in range(self.k + 1, k + 1):
            self.integrator.advance(self.disc.load(j * self.dt, source=self._source), inj)
        self.k = k
        u = None if truth is None else self.disc.mesh.from_full(truth)
        return ObserverOutput(k, k * self.dt, self.disc, self.integrator.u, u)
