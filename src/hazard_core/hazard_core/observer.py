"""The Luenberger observer of eq. (5) with the kernels of eq. (6), on the Galerkin model.

Each sensor s contributes the output injection ``kappa_s q_s (y_s - q_s . u_hat)``: ``q_s`` is
the sensor's functional at its pose (Dirac or Gaussian), ``kappa_s`` is ``kappa_interior`` for
an interior sensor, and ``kappa_top`` (``kappa_right``) times the normal diffusion coefficient
at the sensor for a top (right) boundary sensor, because there the kernel enters through the
Robin condition of eq. (5), i.e. through the diffusive flux. The injection is implicit (at the
new time, with the reading and pose of that time), as its stiffness requires.

``observer.kind: kalman`` replaces the fixed gain by a discrete Kalman filter on the same
Galerkin model (:mod:`hazard_core.kalman`, which writes down the noise model). The estimator
then also has an error covariance P, seen through :class:`~hazard_core.covariance.CovarianceView`
(variance field, its gradient, the A-optimal gain). The Luenberger observer propagates its own
error covariance under the same noise model when asked (``track_covariance``, or a sensor whose
``guidance.information`` is not ``error``); otherwise it does no covariance work at all.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from hazard_core.arraytypes import FloatArray
from hazard_core.covariance import CovarianceView
from hazard_core.galerkin import Discretization
from hazard_core.kalman import (
    CHECK_EVERY,
    DEFAULT_RANK,
    R_FLOOR,
    KalmanFilter,
    LuenbergerCovariance,
    Readings,
    measurement_matrix,
    noise_model,
)
from hazard_core.plant import sensor_stencil
from hazard_core.scenario import Scenario
from hazard_core.stepper import Injection, Integrator


class ObserverOutput:
    """Observer output at step k (t = k dt, s). Fields are full nodal arrays (nx+1, ny+1);
    norms are L2(Omega). Each is computed on first access only: the in-process loop needs the
    error field every step but the norms only when it records them, the node all of them."""

    def __init__(self, k: int, t: float, disc: Discretization, u_hat: FloatArray,
                 u: FloatArray | None, covariance: CovarianceView | None = None) -> None:
        self.k, self.t = k, t
        self._disc, self._u_hat, self._u = disc, u_hat, u
        self._e = None if u is None else u - u_hat
        self.covariance = covariance
        """The estimate's error covariance at step k, or None when none is tracked."""
        # the fields' caches: plain attributes, since functools.cached_property takes a lock
        # on every first access in Python 3.11 (about 1 us of the in-process step)
        self._estimate: FloatArray | None = None
        self._error: FloatArray | None = None

    @property
    def estimate(self) -> FloatArray:
        if self._estimate is None:
            self._estimate = self._disc.mesh.to_full(self._u_hat)
        return self._estimate

    @property
    def error(self) -> FloatArray | None:
        """e = u - u_hat, or None when no truth was given."""
        if self._error is None and self._e is not None:
            self._error = self._disc.mesh.to_full(self._e)
        return self._error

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
    """Galerkin estimator fed by all sensors (one centralized estimate): the Luenberger
    observer of eq. (5) or, with ``observer.kind: kalman``, a Kalman filter.

    Keywords (no scenario entry yet): ``track_covariance`` makes the Luenberger observer
    propagate its error covariance even when no sensor asks for it (always dense);
    ``representation`` (``reduced`` | ``dense``) and ``rank`` choose how the Kalman filter
    carries P, ``check_every`` how often its health is checked (:mod:`hazard_core.kalman`).
    """

    def __init__(self, scenario: Scenario, disc: Discretization | None = None, *,
                 track_covariance: bool = False, representation: str = "reduced",
                 rank: int = DEFAULT_RANK, check_every: int = CHECK_EVERY) -> None:
        self.scenario = scenario
        self.disc = disc or Discretization(scenario)
        self.dt = scenario.time.dt
        self.k = -1
        self._source = scenario.observer.model_source
        obs = scenario.observer
        self.kind = obs.kind
        wants = track_covariance or any(s.guidance.information != "error"
                                        for s in scenario.sensors)
        self.kalman: KalmanFilter | None = None
        self.luenberger_covariance: LuenbergerCovariance | None = None
        if self.kind == "kalman":
            model = noise_model(self.disc, scenario.time.scheme, obs.process_noise,
                                obs.process_correlation, obs.initial_variance)
            self.kalman = KalmanFilter(model, representation, rank, check_every)
        else:
            self.integrator = Integrator(self.disc.M, self.disc.A, self.dt,
                                         scenario.time.scheme, self.disc.mass_matvec,
                                         label="estimate")
            if wants:
                model = noise_model(self.disc, "backward_euler", obs.process_noise,
                                    obs.process_correlation, obs.initial_variance)
                self.luenberger_covariance = LuenbergerCovariance(model, check_every)
        self._noise_var = np.array([s.noise**2 for s in scenario.sensors])
        self._g = np.zeros(self.disc.n)  # the Kalman filter's load at its last step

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
        return self.kalman.u if self.kalman is not None else self.integrator.u

    def injection(self, positions: FloatArray, values: FloatArray) -> Injection:
        """The injection of the sensors that have a reading (finite value)."""
        stencils, gains, ys = [], [], []
        sensors, kappa = self.scenario.sensors, self.scenario.observer.kappa_interior
        # plain floats (tolist: the same values as float() of each entry, in one call)
        for i, ((x, y), v) in enumerate(zip(np.asarray(positions, dtype=np.float64).tolist(),
                                            np.asarray(values, dtype=np.float64).tolist(),
                                            strict=True)):
            if not math.isfinite(v):
                continue
            spec = sensors[i]
            stencils.append(sensor_stencil(self.disc, spec, x, y))
            gains.append(kappa if spec.edge == "interior" else self.gain(i, x, y))
            ys.append(v)
        return Injection(tuple(stencils), np.array(gains), np.array(ys))

    def _readings(self, inj: Injection, values: FloatArray, floor: float) -> Readings:
        """The Kalman/covariance view of the sensors with a reading: H^T, R = noise^2 (at
        least ``floor``), y."""
        R = np.maximum(self._noise_var[np.isfinite(values)], floor)
        return Readings(measurement_matrix(self.disc.n, inj.stencils), R, inj.readings)

    def update(self, k: int, positions: FloatArray, values: FloatArray,
               truth: FloatArray | None = None) -> ObserverOutput:
        """Bring the estimate to step k using the readings of step k.

        ``k = 0`` (re)starts from u_hat(0). A gap (k > last + 1) is bridged: the Luenberger
        observer holds the readings (zero-order hold); the Kalman filter predicts through it
        and takes the readings at step k only (a held reading is not new information). A step
        at or before the last one raises ValueError. ``truth``, when given, yields the error
        field e = u - u_hat: the true field as a full nodal array (nx+1, ny+1) (what the
        node receives) or as the dof vector (n,) (the in-process loop passes ``Plant.u``:
        the same values without a to_full / from_full round trip). Raises
        :class:`~hazard_core.kalman.CovarianceError` when the covariance goes bad.
        """
        inj = self.injection(positions, values)
        restart = k == 0 or self.k < 0
        if not restart and k <= self.k:
            raise ValueError(f"observer step {k} is not after the last step {self.k}")
        if self.kalman is not None:
            self._update_kalman(k, restart, inj, values)
        else:
            self._update_luenberger(k, restart, inj, values)
        self.k = k
        if truth is None:
            u = None
        elif truth.ndim == 1 and truth.shape[0] == self.disc.n:
            u = np.array(truth, dtype=np.float64)  # a copy, as from_full makes
        else:
            u = self.disc.mesh.from_full(truth)
        return ObserverOutput(k, k * self.dt, self.disc, self.u_hat, u, self.covariance())

    def covariance(self) -> CovarianceView | None:
        """The current error covariance, or None when none is tracked."""
        if self.kalman is not None:
            return self.kalman.state.view()
        if self.luenberger_covariance is not None:
            return self.luenberger_covariance.state.view()
        return None

    def _update_luenberger(self, k: int, restart: bool, inj: Injection,
                           values: FloatArray) -> None:
        cov = self.luenberger_covariance
        rd = self._readings(inj, values, 0.0) if cov is not None else None
        if restart:
            u0 = self.disc.mesh.interpolate(self.scenario.observer.initial)
            self.integrator.reset(u0, self.disc.load(0.0, source=self._source), inj)
            self.k = 0
            if cov is not None:
                cov.reset()
        for j in range(self.k + 1, k + 1):
            self.integrator.advance(self.disc.load(j * self.dt, source=self._source), inj)
            if cov is not None and rd is not None:
                cov.advance(rd.Ht, inj.gains, rd.R)

    def _update_kalman(self, k: int, restart: bool, inj: Injection, values: FloatArray) -> None:
        kf = self.kalman
        assert kf is not None
        rd = self._readings(inj, values, R_FLOOR)
        if restart:
            u0 = self.disc.mesh.interpolate(self.scenario.observer.initial)
            kf.reset(u0, rd if k == 0 else Readings(np.zeros((self.disc.n, 0)), np.zeros(0),
                                                     np.zeros(0)))
            self.k = 0
            self._g = self.disc.load(0.0, source=self._source)
        for j in range(self.k + 1, k + 1):
            g1 = self.disc.load(j * self.dt, source=self._source)
            kf.advance(self._g, g1, rd if j == k else None)
            self._g = g1
