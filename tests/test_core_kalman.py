"""The Kalman estimator and the estimators' error covariance (hazard_core.kalman,
hazard_core.covariance, the noise model of hazard_core.observer): convergence, statistical
consistency (NEES), the reduced covariance against the dense one, the Luenberger covariance
against Monte Carlo, the pure-function form against the class, and bad covariances stopped."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.stats import chi2

from hazard_core.covariance import DenseCovariance, LowRankCovariance
from hazard_core.galerkin import Discretization
from hazard_core.kalman import (
    CovarianceError,
    KalmanFilter,
    NoiseModel,
    Readings,
    kf_predict,
    kf_update,
    measurement_matrix,
)
from hazard_core.observer import Observer
from hazard_core.plant import Plant, sensor_stencil

SMALL = {"mesh": {"nx": 5, "ny": 5}, "time": {"dt": 0.02, "scheme": "backward_euler"},
         "pde": {"diffusion_x": 0.05, "diffusion_y": 0.05, "advection_x": 0.3}}


def _scn(make_scenario: Callable[..., Any], observer: dict[str, Any],
         sensors: dict[str, Any] | None = None, **over: Any) -> Any:
    data: dict[str, Any] = {**SMALL, "observer": observer, **over}
    if sensors is not None:
        data["sensors"] = sensors
    return make_scenario(data)


class NoisyModelPlant:
    """A test plant that really is the filter's model: x_{k+1} = F x_k + w_k, w_k ~ N(0, Q),
    x_0 ~ N(0, P0), readings y = h x + v, v ~ N(0, noise^2) (no source, no boundary data)."""

    def __init__(self, model: NoiseModel, rng: np.random.Generator) -> None:
        self.model, self.rng = model, rng
        self._lq = _sqrt_psd(model.Q)
        self.x = _sqrt_psd(model.P0) @ rng.standard_normal(model.n)

    def step(self) -> None:
        self.x = self.model.F @ self.x + self._lq @ self.rng.standard_normal(self.model.n)

    def read(self, disc: Discretization, scn: Any, positions: np.ndarray) -> np.ndarray:
        out = []
        for spec, (x, y) in zip(scn.sensors, positions, strict=True):
            z = sensor_stencil(disc, spec, float(x), float(y)).apply(self.x)
            out.append(z + spec.noise * self.rng.standard_normal())
        return np.array(out)


def _sqrt_psd(A: np.ndarray) -> np.ndarray:
    lam, V = np.linalg.eigh(0.5 * (A + A.T))
    return V * np.sqrt(np.clip(lam, 0.0, None))[None, :]


def _path(k: int) -> np.ndarray:
    """Two sensors moving on circles (m), so H changes every step."""
    a = 0.2 * k
    return np.array([[0.5 + 0.3 * np.cos(a), 0.5 + 0.3 * np.sin(a)],
                     [0.3 + 0.1 * np.sin(a), 0.6]])


def test_known_source_noise_free_fixed_sensor_converges(
        make_scenario: Callable[..., Any]) -> None:
    # The model is exact (source known, no noise), so the Kalman error must fall to 0, and
    # faster than the open-loop error (the same model with no readings), which only decays
    # with the slowest diffusion mode, rate 2 pi^2 D (the 1D factor decays on the scale dx).
    scn = make_scenario({
        "mesh": {"nx": 8, "ny": 8},
        "time": {"t_end": 6.0, "dt": 0.01, "scheme": "backward_euler"},
        "pde": {"diffusion_x": 0.02, "diffusion_y": 0.02,
                "initial": "sin(pi*x)*sin(pi*y)*(1+x)",
                "source_b": "exp(-20*((x-0.4)**2 + (y-0.6)**2))", "source_f": 1.0},
        "observer": {"kind": "kalman", "model_source": True, "process_noise": 0.01},
        "sensors": {"s": {"position": [0.37, 0.58]}},  # zero commands: fixed
    })
    plant = Plant(scn)
    obs = Observer(scn, plant.disc)
    l2 = []
    for k in range(scn.time.steps + 1):
        meas = plant.measurements()
        l2.append(obs.update(k, meas.positions, meas.values, plant.field()).l2_error)
        if k < scn.time.steps:
            plant.step(np.zeros((1, 2)))
    lam_min = 2 * np.pi**2 * 0.02
    open_loop = l2[0] * np.exp(-lam_min * 6.0)
    assert np.all(np.diff(l2[::10]) < 0)
    assert l2[-1] < 0.1 * open_loop, (l2[0], l2[-1], open_loop)
    assert l2[-1] < 0.01 * l2[0]


@pytest.mark.parametrize("representation", ["dense", "reduced"])
def test_nees_is_inside_its_chi_square_band(representation: str,
                                            make_scenario: Callable[..., Any],
                                            rng: np.random.Generator) -> None:
    # On a plant driven by the modelled noise the filter is exact: e^T P^-1 e ~ chi2(n) at
    # every step, so the mean over N seeds lies in the chi2(N n) / N 95 % band. The reduced
    # form at its default rank (50 > n = 16 here) is exact too.
    scn = _scn(make_scenario, {"kind": "kalman", "process_noise": 0.5,
                               "process_correlation": 0.3, "initial_variance": 2.0},
               sensors={"a": {"position": [0.5, 0.5], "noise": 0.05},
                        "b": {"position": [0.3, 0.6], "noise": 0.1}})
    disc = Discretization(scn)
    n, seeds, checks = disc.n, 60, (5, 25, 60)
    nees: dict[int, list[float]] = {k: [] for k in checks}
    obs = Observer(scn, disc, representation=representation)  # k = 0 restarts it
    assert obs.kalman is not None
    for _ in range(seeds):
        truth = NoisyModelPlant(obs.kalman.model, rng)
        for k in range(max(checks) + 1):
            if k:
                truth.step()
            pos = _path(k)
            obs.update(k, pos, truth.read(disc, scn, pos))
            if k in checks:
                e = truth.x - obs.u_hat
                P = obs.kalman.state.matrix()
                nees[k].append(float(e @ np.linalg.solve(P, e)))
    lo, hi = chi2.ppf([0.025, 0.975], seeds * n) / seeds
    for k in checks:
        assert lo <= np.mean(nees[k]) <= hi, (k, np.mean(nees[k]), lo, hi)


def test_reduced_covariance_at_full_rank_equals_the_dense_one(
        make_scenario: Callable[..., Any]) -> None:
    scn = _scn(make_scenario, {"kind": "kalman", "initial_variance": 0.7},
               sensors={"a": {"position": [0.5, 0.5], "noise": 0.05},
                        "b": {"position": [0.3, 0.6], "noise": 0.0}})
    disc = Discretization(scn)
    dense = Observer(scn, disc, representation="dense")
    reduced = Observer(scn, disc, representation="reduced", rank=disc.n)
    assert type(reduced.kalman.state).__name__ == "LowRankState"  # type: ignore[union-attr]
    values = np.array([0.3, -0.1])
    for k in range(60):
        a = dense.update(k, _path(k), values * np.cos(0.1 * k))
        b = reduced.update(k, _path(k), values * np.cos(0.1 * k))
        Pd = dense.kalman.state.matrix()  # type: ignore[union-attr]
        Pr = reduced.kalman.state.matrix()  # type: ignore[union-attr]
        assert_allclose(Pr, Pd, rtol=0, atol=1e-10 * np.max(np.abs(Pd)))
        assert_allclose(b.estimate, a.estimate, rtol=0, atol=1e-10)
    assert reduced.kalman.state.W.shape[1] <= disc.n + disc.n // 5  # type: ignore[union-attr]


def test_reduced_default_rank_is_conservative_and_close_on_a_larger_mesh(
        make_scenario: Callable[..., Any]) -> None:
    # n = 225 > rank 50: a compression drops information only, so P_reduced >= P_dense up to
    # what the start dropped of P0 - Pi (positive parts beyond rank / 2, which decay as F^k),
    # and the variance field stays close to the dense one.
    scn = make_scenario({"mesh": {"nx": 16, "ny": 16},
                         "pde": {"diffusion_x": 0.01, "diffusion_y": 0.01, "advection_x": 2.0},
                         "time": {"scheme": "backward_euler"},
                         "observer": {"kind": "kalman"},
                         "sensors": {"a": {"position": [0.5, 0.5], "noise": 0.01}}})
    disc = Discretization(scn)
    dense = Observer(scn, disc, representation="dense")
    reduced = Observer(scn, disc)
    for k in range(100):
        pos = _path(k)[:1]
        dense.update(k, pos, np.array([0.2]))
        reduced.update(k, pos, np.array([0.2]))
    Pd = dense.kalman.state.matrix()  # type: ignore[union-attr]
    Pr = reduced.kalman.state.matrix()  # type: ignore[union-attr]
    assert np.linalg.eigvalsh(Pr - Pd)[0] > -1e-6 * np.max(np.abs(Pd))
    rel = np.max(np.abs(np.diag(Pr) - np.diag(Pd))) / np.max(np.diag(Pd))
    assert rel < 0.05, rel


def test_variance_falls_where_the_sensor_has_been(make_scenario: Callable[..., Any]) -> None:
    # Slow pure diffusion: the information a reading brings stays near where it was taken.
    scn = make_scenario({"mesh": {"nx": 12, "ny": 12},
                         "pde": {"diffusion_x": 0.002, "diffusion_y": 0.002},
                         "observer": {"kind": "kalman", "process_noise": 0.1,
                                      "process_correlation": 0.08},
                         "sensors": {"a": {"position": [0.2, 0.25], "noise": 0.01}}})
    obs = Observer(scn)
    start = obs.update(0, np.array([[0.2, 0.25]]), np.array([0.0])).covariance
    assert start is not None
    var0 = start.variance_field()
    for k in range(1, 61):  # sweep y = 0.25 from x = 0.2 to 0.8
        out = obs.update(k, np.array([[0.2 + 0.01 * k, 0.25]]), np.array([0.0]))
    cov = out.covariance
    assert cov is not None
    for x in (0.3, 0.5, 0.7):
        visited, far = cov.variance_at(x, 0.25), cov.variance_at(x, 0.75)
        assert visited < 0.2 * far, (x, visited, far)
    # and nowhere does a reading raise the variance above the no-reading level
    mesh = obs.disc.mesh
    assert cov.variance_at(0.5, 0.75) <= mesh.value_at(var0, 0.5, 0.75) * 1.5


def test_luenberger_covariance_matches_monte_carlo(make_scenario: Callable[..., Any],
                                                   rng: np.random.Generator) -> None:
    # The fixed-gain observer's error e = x - u_hat on the modelled noisy plant: its sample
    # covariance over N runs must match the propagated P within sampling error
    # (std of a sample variance = sqrt(2 / N) sigma^2; 4.5 of those for each diagonal entry).
    scn = _scn(make_scenario, {"kappa_interior": 20.0, "process_noise": 0.5,
                               "process_correlation": 0.3, "initial_variance": 1.0},
               sensors={"a": {"position": [0.45, 0.55], "noise": 0.2}})
    disc = Discretization(scn)
    runs, steps = 600, 25
    errors = []
    P = None
    obs = Observer(scn, disc, track_covariance=True)  # k = 0 restarts it
    assert obs.luenberger_covariance is not None
    for _ in range(runs):
        truth = NoisyModelPlant(obs.luenberger_covariance.model, rng)
        for k in range(steps + 1):
            if k:
                truth.step()
            pos = _path(k)[:1]
            out = obs.update(k, pos, truth.read(disc, scn, pos))
        errors.append(truth.x - obs.u_hat)
        P = out.covariance
    assert isinstance(P, DenseCovariance)
    E = np.array(errors)
    sample = E.T @ E / runs
    d = np.diag(P.P)
    assert np.all(np.abs(np.diag(sample) - d) <= 4.5 * np.sqrt(2.0 / runs) * d), \
        np.max(np.abs(np.diag(sample) / d - 1))
    # and the readings did lower it below the open-loop (no-gain) covariance
    open_obs = Observer(make_scenario({**SMALL, "observer": {
        "kappa_interior": 1e-12, "process_noise": 0.5, "process_correlation": 0.3},
        "sensors": {"a": {"position": [0.45, 0.55], "noise": 0.2}}}), disc,
        track_covariance=True)
    for k in range(steps + 1):
        open_out = open_obs.update(k, _path(k)[:1], np.array([0.0]))
    assert open_out.covariance is not None
    assert P.trace_mp() < open_out.covariance.trace_mp()


@pytest.mark.parametrize("scheme", ["backward_euler", "crank_nicolson"])
def test_pure_functions_and_the_class_agree(scheme: str,
                                            make_scenario: Callable[..., Any]) -> None:
    # filterpy's test_procedure_form: textbook dense formulas (kf_predict, kf_update with
    # explicit (I - K H) products) against the class's rank-p updates and banded solves.
    scn = _scn(make_scenario, {"kind": "kalman", "model_source": True},
               sensors={"a": {"position": [0.5, 0.5], "noise": 0.05},
                        "b": {"position": [0.3, 0.6], "noise": 0.2}},
               )
    scn = scn.with_overrides({"pde.source_b": "x*y", "pde.source_f": "1 + t"})
    disc = Discretization(scn)
    model = NoiseModel(disc, scheme, 0.8, 0.2, 1.5)
    kf = KalmanFilter(model, "dense")
    rng = np.random.default_rng(7)
    R = np.array([0.05**2, 0.2**2])

    def readings(k: int) -> Readings:
        st = [sensor_stencil(disc, s, *map(float, p)) for s, p in zip(scn.sensors, _path(k),
                                                                         strict=True)]
        return Readings(measurement_matrix(disc.n, st), R, rng.standard_normal(2))

    rd = readings(0)
    kf.reset(np.zeros(disc.n), rd)
    u, P = kf_update(np.zeros(disc.n), model.P0, rd.Ht, rd.R, rd.y)
    theta = 0.5 if scheme == "crank_nicolson" else 1.0
    M, A = disc.M.toarray(), disc.A.toarray()
    S, E = M + theta * model.dt * A, M - (1.0 - theta) * model.dt * A
    assert_allclose(model.F, np.linalg.solve(S, E), rtol=0, atol=1e-13)
    for k in range(1, 40):
        g0, g1 = disc.load((k - 1) * model.dt), disc.load(k * model.dt)
        rd = readings(k)
        kf.advance(g0, g1, rd)
        b = np.linalg.solve(S, model.dt * ((1.0 - theta) * g0 + theta * g1))
        u, P = kf_predict(u, P, model.F, model.Q, b)
        u, P = kf_update(u, P, rd.Ht, rd.R, rd.y)
        assert_allclose(kf.u, u, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(u))))
        assert_allclose(kf.state.matrix(), P, rtol=0, atol=1e-12 * np.max(np.abs(P)))


def test_covariance_views_agree_and_the_gain_gradient_is_its_derivative(
        make_scenario: Callable[..., Any], rng: np.random.Generator) -> None:
    disc = Discretization(make_scenario({"mesh": {"nx": 6, "ny": 7}}))
    n = disc.n
    Pi = 0.3 * np.eye(n) + 0.01 * np.ones((n, n))
    W = 0.1 * rng.standard_normal((n, 5))  # P = Pi + W C W^T stays positive definite
    C = np.diag([0.5, 0.2, -0.01, 0.1, -0.02])
    P = Pi + W @ C @ W.T
    dense, low = DenseCovariance(disc.mesh, P, disc.M), LowRankCovariance(disc.mesh, disc.M,
                                                                         Pi, W, C)
    assert_allclose(low.variance_field(), dense.variance_field(), atol=1e-12)
    assert_allclose(low.trace_mp(), dense.trace_mp(), rtol=1e-12)
    assert_allclose(low.trace_mp(), np.trace(disc.M.toarray() @ P), rtol=1e-12)
    h = 1e-6
    for x, y in [(0.31, 0.47), (0.72, 0.2), (0.52, 0.9)]:  # off element edges
        assert_allclose(low.variance_at(x, y), dense.variance_at(x, y), rtol=1e-12)
        assert_allclose(low.variance_gradient_at(x, y), dense.variance_gradient_at(x, y),
                        rtol=1e-10, atol=1e-12)
        assert_allclose(low.gain_at(x, y, 0.01), dense.gain_at(x, y, 0.01), rtol=1e-12)
        g = low.gain_gradient_at(x, y, 0.01)
        assert_allclose(g, dense.gain_gradient_at(x, y, 0.01), rtol=1e-10, atol=1e-12)
        fd = [(low.gain_at(x + h, y, 0.01) - low.gain_at(x - h, y, 0.01)) / (2 * h),
              (low.gain_at(x, y + h, 0.01) - low.gain_at(x, y - h, 0.01)) / (2 * h)]
        assert_allclose(g, fd, rtol=1e-5, atol=1e-8)
        # the gain is the drop of tr(M P) by one exact rank-one update at (x, y)
        st = disc.mesh.point_stencil(x, y)
        hv = np.zeros(n)
        hv[st.dofs] = st.weights
        Ph = P @ hv
        P1 = P - np.outer(Ph, Ph) / (hv @ Ph + 0.01)
        assert_allclose(dense.trace_mp() - np.trace(disc.M.toarray() @ P1),
                        dense.gain_at(x, y, 0.01), rtol=1e-10)


def test_an_asymmetric_covariance_stops_the_run_at_the_check(
        make_scenario: Callable[..., Any]) -> None:
    scn = _scn(make_scenario, {"kind": "kalman"})
    obs = Observer(scn, representation="dense", check_every=5)
    pos, val = np.array([[0.5, 0.5]]), np.array([0.1])
    for k in range(3):
        obs.update(k, pos, val)
    obs.kalman.state.P[0, 1] += 1.0  # type: ignore[union-attr]
    obs.update(3, pos, val)
    obs.update(4, pos, val)
    with pytest.raises(CovarianceError, match=r"at step 5: P lost symmetry") as err:
        obs.update(5, pos, val)
    assert err.value.step == 5


def test_a_diverging_covariance_stops_the_run_before_nan(
        make_scenario: Callable[..., Any]) -> None:
    # Reaction -40 1/s with dt = 0.02: F ~ 1 / (1 - 0.8) has |F| > 1, so P grows until it
    # overflows. No stationary Pi exists, so the filter is dense; the check finds it.
    pde: dict[str, Any] = {**SMALL["pde"], "reaction": -40.0}  # type: ignore[dict-item]
    scn = _scn(make_scenario, {"kind": "kalman"}, pde=pde)
    obs = Observer(scn, check_every=10)
    assert type(obs.kalman.state).__name__ == "DenseState"  # type: ignore[union-attr]
    pos, val = np.array([[0.5, 0.5]]), np.array([0.1])
    with np.errstate(all="ignore"), pytest.raises(CovarianceError) as err:
        for k in range(5000):
            obs.update(k, pos, val)
    assert err.value.step % 10 == 0 and f"at step {err.value.step}:" in str(err.value)
    assert any(why in str(err.value) for why in ("non-finite", "semi-definite", "symmetry"))


def test_a_gap_is_predicted_through_and_updated_at_its_end(
        make_scenario: Callable[..., Any]) -> None:
    # A held reading is no new information: across k = 1 -> 4 the filter predicts three times
    # and takes the readings of step 4 once.
    scn = _scn(make_scenario, {"kind": "kalman"},
               sensors={"a": {"position": [0.5, 0.5], "noise": 0.05}})
    disc = Discretization(scn)
    obs = Observer(scn, disc, representation="dense")
    pos = np.array([[0.5, 0.5]])
    obs.update(0, pos, np.array([0.2]))
    obs.update(1, pos, np.array([0.3]))
    out = obs.update(4, pos, np.array([0.4]))
    model = obs.kalman.model  # type: ignore[union-attr]
    kf = KalmanFilter(model, "dense")
    st = disc.mesh.point_stencil(0.5, 0.5)
    Ht = measurement_matrix(disc.n, [st])

    def rd(y: float) -> Readings:
        return Readings(Ht, np.array([0.05**2]), np.array([y]))

    kf.reset(np.zeros(disc.n), rd(0.2))
    g = np.zeros(disc.n)
    kf.advance(g, g, rd(0.3))
    kf.advance(g, g, None)
    kf.advance(g, g, None)
    kf.advance(g, g, rd(0.4))
    assert_allclose(disc.mesh.from_full(out.estimate), kf.u, rtol=0, atol=1e-14)
    assert_allclose(obs.kalman.state.matrix(), kf.state.matrix(),  # type: ignore[union-attr]
                    rtol=0, atol=1e-14)


def test_which_observer_tracks_a_covariance(make_scenario: Callable[..., Any]) -> None:
    # None for the paper's default (no covariance work at all); tracked when asked for, for a
    # truth-free information measure, and always for the Kalman filter.
    pos, val = np.array([[0.5, 0.5]]), np.array([0.1])
    plain = Observer(_scn(make_scenario, {}))
    assert plain.update(0, pos, val).covariance is None
    assert plain.luenberger_covariance is None and plain.kalman is None
    asked = Observer(_scn(make_scenario, {}), track_covariance=True)
    assert isinstance(asked.update(0, pos, val).covariance, DenseCovariance)
    truth_free = Observer(_scn(make_scenario, {}, guidance={"information": "variance"}))
    assert isinstance(truth_free.update(0, pos, val).covariance, DenseCovariance)
    kalman = Observer(_scn(make_scenario, {"kind": "kalman"}))
    assert kalman.update(0, pos, val).covariance is not None


def test_the_noise_model_is_shared_by_runs_on_the_same_operator(
        make_scenario: Callable[..., Any]) -> None:
    # Its build (Lyapunov solve) is the dear part of a short run; a study's scenarios that
    # differ only in source and sensors share it, any change of the operator or noise does not.
    base = _scn(make_scenario, {"kind": "kalman"})
    a = Observer(base).kalman
    b = Observer(base.with_overrides({"pde.source_b": "x", "sensors.s0.position": [0.2, 0.3]}))
    c = Observer(base.with_overrides({"observer.process_noise": 2.0})).kalman
    d = Observer(base.with_overrides({"pde.diffusion_x": 0.06})).kalman
    assert a is not None and b.kalman is not None and c is not None and d is not None
    assert b.kalman.model is a.model
    assert c.model is not a.model and d.model is not a.model
    assert_allclose(c.model.Q, 2.0 * a.model.Q, rtol=1e-12)
