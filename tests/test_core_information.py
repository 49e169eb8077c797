"""Truth-free guidance (hazard_core.guidance, issue 9 item 4): the information measures
variance, gain and weighted, hazard aversion, and the footprint-averaged gradient, on hand-made
covariances (hazard_core.covariance.DenseCovariance) whose fields are known in closed form.

A rank-one P = v v^T with v the nodal values of a linear f = a + b x + c y has
sigma^2(x) = (phi(x)^T v)^2 = f(x)^2 exactly (the bilinear interpolant of a linear function is
itself), so grad sigma^2 = 2 f (b, c); the disc average of the gradient of a quadratic is its
value at the centre, so the footprint gradient must equal it too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.special import j1

from hazard_core.covariance import DenseCovariance
from hazard_core.galerkin import Discretization
from hazard_core.guidance import FOOTPRINT_RADIUS_CELLS, Guidance, footprint_gradient
from hazard_core.policy import Mode

A, B, C = 1.0, 0.5, -0.75  # f = A + B x + C y, positive on the unit square's middle
POS = np.array([[0.5, 0.45]])  # the footprint (radius 1.13 h = 0.14 m) stays in the interior
V_MAX = 0.4


def _setup(make_scenario: Callable[..., Any], **guidance: Any) -> tuple[Guidance, Any]:
    g = {"m_max": 5.0, "m_thresh": 2.5, "eps": 1.0, "direction": "unit", **guidance}
    scn = make_scenario({"guidance": g, "sensors": {"s0": {"position": [0.5, 0.45],
                                                           "vehicle": {"v_max": V_MAX}}}})
    disc = Discretization(scn)
    return Guidance(scn, disc.mesh), disc


def _nodal(disc: Any, f: Callable[[Any, Any], Any]) -> np.ndarray:
    """f at the dofs (n,)."""
    mesh = disc.mesh
    X, Y = np.meshgrid(mesh.x_nodes[mesh.free_x], mesh.y_nodes[mesh.free_y], indexing="ij")
    return np.asarray(f(X, Y), dtype=np.float64).reshape(-1)


def _rank_one(disc: Any) -> DenseCovariance:
    v = _nodal(disc, lambda x, y: A + B * x + C * y)
    return DenseCovariance(disc.mesh, np.outer(v, v), disc.M)


def _f(x: float, y: float) -> float:
    return A + B * x + C * y


def _drive(g: Guidance, readings: list[float], **fields: Any) -> list[Any]:
    """Steps k = 0.. with constant readings; the pose stays at POS."""
    return [g.update(k, POS, np.array([z]), None, **fields) for k, z in enumerate(readings)]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


# --------------------------------------------------------------------------- the footprint


def test_footprint_gradient_is_the_disc_average_of_the_gradient() -> None:
    # q = sin(3x) cos(2y) is a sum of plane waves with |k| = sqrt(13): the disc average of grad
    # q is grad q(x0) times 2 J1(|k| rho) / (|k| rho) (the disc's transfer function), exactly.
    def q(x: float, y: float) -> float:
        return math.sin(3 * x) * math.cos(2 * y)

    x0, y0 = 0.4, 0.55
    for rho in (0.05, 0.14, 0.3):
        kr = math.sqrt(13.0) * rho
        want = np.array([3 * math.cos(3 * x0) * math.cos(2 * y0),
                         -2 * math.sin(3 * x0) * math.sin(2 * y0)]) * 2 * j1(kr) / kr
        assert_allclose(footprint_gradient(q, x0, y0, rho, 1.0, 1.0), want, rtol=1e-10)


def test_footprint_gradient_of_a_zero_or_broken_field_is_zero_not_nan() -> None:
    assert footprint_gradient(lambda x, y: 0.0, 0.5, 0.5, 0.1, 1.0, 1.0) == (0.0, 0.0)
    assert footprint_gradient(lambda x, y: math.nan, 0.5, 0.5, 0.1, 1.0, 1.0) == (0.0, 0.0)
    assert footprint_gradient(lambda x, y: math.inf * x, 0.5, 0.5, 0.1, 1.0, 1.0) == (0.0, 0.0)
    assert footprint_gradient(lambda x, y: x, 0.5, 0.5, 0.0, 1.0, 1.0) == (0.0, 0.0)
    # at a wall the outside points take the wall's value: q = y at y = 0 still climbs +y
    gx, gy = footprint_gradient(lambda x, y: y, 0.5, 0.0, 0.1, 1.0, 1.0)
    assert abs(gx) < 1e-15 and gy > 0.0


# --------------------------------------------------------------------------- variance


@pytest.mark.parametrize("footprint", [None, 0.0])
def test_variance_sensitive_climbs_neutral_follows_averse_descends(
        make_scenario: Callable[..., Any], footprint: float | None) -> None:
    # Readings 0.65: m = 0.65 t, sensitive until m = 1.5, neutral until 3.5, then averse (DT
    # 0.01: steps 231 and 539). sigma^2 = f^2, grad = 2 f (B, C), pointwise and averaged alike.
    g, disc = _setup(make_scenario, information="variance")
    if footprint is not None:
        g = Guidance(g.scenario, disc.mesh, footprint=footprint)
    cov = _rank_one(disc)
    outs = _drive(g, [0.65] * 600, covariance=cov)
    grad = 2 * _f(*POS[0]) * np.array([B, C])
    n = _unit(grad)
    for out in outs:
        h = out.health[0]
        assert_allclose(out.gradients[0], grad, rtol=1e-12)
        v = (1 - h.mass / 5.0) * V_MAX
        want = {Mode.SENSITIVE: n * v, Mode.AVERSE: -n * v,
                Mode.NEUTRAL: np.array([-n[1], n[0]]) * v}[h.mode]
        assert_allclose(out.commands[0], want, rtol=1e-12, atol=1e-15)
    assert [o.health[0].mode for o in (outs[100], outs[300], outs[599])] == \
        [Mode.SENSITIVE, Mode.NEUTRAL, Mode.AVERSE]
    # the neutral command is orthogonal to grad sigma^2: it follows the level set
    assert abs(outs[300].commands[0] @ grad) < 1e-12


def test_variance_sign_law_and_slow_neutral(make_scenario: Callable[..., Any]) -> None:
    g, disc = _setup(make_scenario, information="variance", direction="sign", neutral="slow",
                     neutral_speed_factor=0.25)
    outs = _drive(g, [0.65] * 300, covariance=_rank_one(disc))
    s = np.sign(np.array([B, C]))  # f > 0 at POS
    for out in (outs[100], outs[299]):
        h = out.health[0]
        v = (1 - h.mass / 5.0) * V_MAX * (0.25 if h.mode is Mode.NEUTRAL else 1.0)
        assert_allclose(out.commands[0], s * v, rtol=1e-12)


# --------------------------------------------------------------------------- gain


@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_gain_climbs_the_a_optimal_gain(make_scenario: Callable[..., Any], noise: float) -> None:
    # P = v v^T: gain(x) = f^2 c / (f^2 + R), c = v^T M v, so grad gain = 2 c f R grad f /
    # (f^2 + R)^2. Pointwise it is that exactly; averaged over the footprint it is that to
    # O(rho^2) (the disc average of a smooth function's gradient): the direction agrees.
    scn_over = {"information": "gain"}
    g, disc = _setup(make_scenario, **scn_over)
    scn = g.scenario.with_overrides({"sensors.s0.noise": noise})
    cov = _rank_one(disc)
    v = _nodal(disc, lambda x, y: A + B * x + C * y)
    c = float(v @ (disc.M @ v))
    r = noise**2 if noise > 0 else 1e-6  # the Kalman filter's R floor, 1e-6 u^2
    f = _f(*POS[0])
    want = 2 * c * f * r * np.array([B, C]) / (f * f + r) ** 2
    point = Guidance(scn, disc.mesh, footprint=0.0)
    out = point.update(0, POS, np.array([0.1]), None, covariance=cov)
    assert_allclose(out.gradients[0], want, rtol=1e-6)  # the quotient rule cancels at R ~ 0
    avg = Guidance(scn, disc.mesh).update(0, POS, np.array([0.1]), None, covariance=cov)
    assert_allclose(avg.gradients[0], want, rtol=0.05)
    assert_allclose(avg.commands[0], _unit(want) * V_MAX, rtol=1e-3)


def test_gain_with_no_noise_and_no_variance_is_finite(make_scenario: Callable[..., Any]) -> None:
    # P = 0: h P h^T = 0 and R = 0 would be 0 / 0; the floor keeps the gain 0 and the command 0
    g, disc = _setup(make_scenario, information="gain")
    cov = DenseCovariance(disc.mesh, np.zeros((disc.n, disc.n)), disc.M)
    for fp in (None, 0.0):
        gg = Guidance(g.scenario, disc.mesh, footprint=fp)
        out = gg.update(0, POS, np.array([0.1]), None, covariance=cov)
        assert np.all(np.isfinite(out.commands)) and np.all(out.commands == 0.0)


# --------------------------------------------------------------------------- weighted, hazard


def test_weighted_climbs_the_concentration_weighted_gain(
        make_scenario: Callable[..., Any]) -> None:
    # q = gain (1 + u_hat+ / sqrt(sigma^2 + R)). With P = v v^T: gain = c f^2 / (f^2 + R),
    # c = v^T M v, sigma^2 = f^2; u_hat = g = 2 - x + 3 y > 0. Pointwise: grad q in closed
    # form. Averaged: the disc mean of that closed-form gradient, by an independent 2D Gauss
    # quadrature over the disc (q is smooth there).
    g, disc = _setup(make_scenario, information="weighted")
    scn = g.scenario.with_overrides({"sensors.s0.noise": 0.5})
    est = disc.mesh.to_full(_nodal(disc, lambda x, y: 2.0 - x + 3.0 * y))
    v = _nodal(disc, lambda x, y: A + B * x + C * y)
    c, r = float(v @ (disc.M @ v)), 0.25

    def grad_q(x: float, y: float) -> np.ndarray:
        f, gg = _f(x, y), 2.0 - x + 3.0 * y
        gain = c * f * f / (f * f + r)
        d_gain = 2 * c * f * r * np.array([B, C]) / (f * f + r) ** 2
        sd = math.sqrt(f * f + r)
        w = 1.0 + gg / sd
        d_w = np.array([-1.0, 3.0]) / sd - gg * f * np.array([B, C]) / sd**3
        return w * d_gain + gain * d_w

    x0, y0 = POS[0]
    point = Guidance(scn, disc.mesh, footprint=0.0).update(
        0, POS, np.array([0.1]), None, estimate=est, covariance=_rank_one(disc))
    assert_allclose(point.gradients[0], grad_q(x0, y0), rtol=1e-9)
    rho = FOOTPRINT_RADIUS_CELLS * disc.mesh.hx
    rq, wr = np.polynomial.legendre.leggauss(12)
    tq = 2 * np.pi * (np.arange(48) + 0.5) / 48
    mean = np.zeros(2)
    for ri, wi in zip(0.5 * rho * (rq + 1), 0.5 * rho * wr, strict=True):
        for t in tq:
            mean += wi * ri * (2 * np.pi / 48) * grad_q(x0 + ri * np.cos(t), y0 + ri * np.sin(t))
    mean /= np.pi * rho**2
    avg = Guidance(scn, disc.mesh).update(0, POS, np.array([0.1]), None, estimate=est,
                                          covariance=_rank_one(disc))
    assert_allclose(avg.gradients[0], mean, rtol=1e-6)
    assert_allclose(avg.commands[0], _unit(mean) * V_MAX, rtol=1e-5)


@pytest.mark.parametrize("information", ["variance", "error"])
def test_hazard_averse_descends_the_estimate(make_scenario: Callable[..., Any],
                                             information: str) -> None:
    # averse: hazard: -grad u_hat (u_hat = 2 - x + 3 y, grad (-1, 3)), whatever the measure
    # the other modes climb; sensitive still climbs the measure.
    g, disc = _setup(make_scenario, information=information, averse="hazard")
    est = disc.mesh.to_full(_nodal(disc, lambda x, y: 2.0 - x + 3.0 * y))
    X, Y = np.meshgrid(disc.mesh.x_nodes, disc.mesh.y_nodes, indexing="ij")
    err = X + 2.0 * Y  # grad e = (1, 2): an error field unlike the estimate
    cov = _rank_one(disc)
    outs = [g.update(k, POS, np.array([0.65]), err, estimate=est, covariance=cov)
            for k in range(600)]
    sens, av = outs[100], outs[599]
    assert sens.health[0].mode is Mode.SENSITIVE and av.health[0].mode is Mode.AVERSE
    climb = (np.array([1.0, 2.0]) if information == "error"
             else 2 * _f(*POS[0]) * np.array([B, C]))
    assert_allclose(sens.commands[0], _unit(climb) * (1 - sens.health[0].mass / 5) * V_MAX,
                    rtol=1e-12)
    assert_allclose(av.gradients[0], [-1.0, 3.0], rtol=1e-12)
    assert_allclose(av.commands[0], -_unit(np.array([-1.0, 3.0]))
                    * (1 - av.health[0].mass / 5) * V_MAX, rtol=1e-12)


# --------------------------------------------------------------------------- node parking


def _diagonal_trend(disc: Any, alpha: float) -> DenseCovariance:
    """Uncorrelated nodal variances 1 + alpha x: sigma^2 = sum phi_i^2 v_i has a local
    maximum at every node (the worst case of the parking failure), under a trend along +x."""
    return DenseCovariance(disc.mesh, np.diag(_nodal(disc, lambda x, y: 1.0 + alpha * x)),
                           disc.M)


def test_the_footprint_removes_the_node_parking_fixed_point(
        make_scenario: Callable[..., Any]) -> None:
    g, disc = _setup(make_scenario, information="variance", direction="sign")
    cov = _diagonal_trend(disc, 2.0)
    h = disc.mesh.hx
    rho = FOOTPRINT_RADIUS_CELLS * h
    xs = np.linspace(0.3, 0.7, 161)
    point = np.array([cov.variance_gradient_at(x, 0.45)[0] for x in xs])
    avg = np.array([footprint_gradient(cov.variance_at, x, 0.45, rho, 1.0, 1.0)[0] for x in xs])
    # pointwise: towards the nearest node from both sides (a fixed point at every node)
    nodes = disc.mesh.x_nodes[(disc.mesh.x_nodes > 0.3) & (disc.mesh.x_nodes < 0.7)]
    for xn in nodes:
        assert cov.variance_gradient_at(xn - 0.2 * h, 0.45)[0] > 0.0
        assert cov.variance_gradient_at(xn + 0.2 * h, 0.45)[0] < 0.0
    assert 0.3 < np.mean(point > 0) < 0.7
    # averaged: the trend's sign everywhere
    assert np.all(avg > 0.0)
    # and in a run (sign law, always sensitive: readings 0): pointwise parks within one step
    # of the node it reaches first; averaged, the sensor climbs the trend to the right
    dt, v = g.scenario.time.dt, V_MAX
    ends = {}
    for fp in (0.0, None):
        gg = Guidance(g.scenario, disc.mesh, footprint=fp)
        pos = np.array([[0.3, 0.45]])
        path = []
        for k in range(120):
            out = gg.update(k, pos, np.array([0.0]), None, covariance=cov)
            pos = np.clip(pos + dt * out.commands, 0.0, 1.0)
            path.append(pos[0, 0])
        ends[fp] = np.array(path)
    parked = ends[0.0][-40:]
    assert np.ptp(parked) <= 2 * v * dt + 1e-12
    assert np.min(np.abs(parked.mean() - disc.mesh.x_nodes)) < v * dt
    assert ends[None][-1] > 0.3 + 0.8 * 120 * v * dt * 0.5  # moved on, most steps to the right


# --------------------------------------------------------------------------- bad input


def test_the_error_gradient_rule_leaves_the_truth_free_measures_alone(
        make_scenario: Callable[..., Any]) -> None:
    # guidance.gradient says how the *error field's* gradient is taken; a truth-free measure
    # is always averaged over the footprint, so both settings give the same commands
    cmds = []
    for gradient in ("element", "smoothed"):
        g, disc = _setup(make_scenario, information="variance", gradient=gradient)
        cmds.append([o.commands for o in _drive(g, [0.1] * 3, covariance=_rank_one(disc))])
    np.testing.assert_array_equal(cmds[0], cmds[1])
    assert np.any(np.asarray(cmds[0]) != 0.0)


def test_missing_inputs_name_what_is_needed(make_scenario: Callable[..., Any]) -> None:
    g, disc = _setup(make_scenario, information="weighted")
    with pytest.raises(ValueError, match="needs the estimate"):
        g.update(0, POS, np.array([0.1]), None, covariance=_rank_one(disc))
    g, _ = _setup(make_scenario, information="variance")
    with pytest.raises(ValueError, match="needs a covariance"):
        g.update(0, POS, np.array([0.1]), None)
    g, _ = _setup(make_scenario)
    with pytest.raises(ValueError, match="needs the error field"):
        g.update(0, POS, np.array([0.1]), None)
