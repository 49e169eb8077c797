"""Time stepping (hazard_core.stepper): convergence orders against the exact semi-discrete
solution, amplification factors of stiff modes, and the Woodbury injection solve against a
direct sparse solve."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla
from numpy.testing import assert_allclose

from hazard_core.galerkin import Discretization, Stencil
from hazard_core.stepper import Injection, Integrator

OMEGA = 3.0  # angular frequency (rad/s) of the load
T_END = 1.0


def _modal_problem(make_scenario: Callable[..., Any]) -> tuple[Discretization, np.ndarray,
                                                                np.ndarray]:
    """Pure diffusion (D = 0.1) on a 6 x 6 Dirichlet mesh: A is symmetric, so the generalized
    eigenvectors V (V^T M V = I, V^T A V = diag(lam)) decouple M u' = -A u + g."""
    disc = Discretization(make_scenario({"mesh": {"nx": 6, "ny": 6},
                                         "pde": {"diffusion_x": 0.1, "diffusion_y": 0.1}}))
    M, A = disc.M.toarray(), disc.A.toarray()
    assert_allclose(A, A.T, atol=1e-14)
    lam, V = sla.eigh(A, M)
    return disc, lam, V


def _exact_mode(lam: float, q0: float, amp: float, t: float) -> float:
    """q' = -lam q + amp sin(OMEGA t), q(0) = q0, solved in closed form."""
    w = OMEGA
    forced = amp * (lam * np.sin(w * t) - w * np.cos(w * t) + w * np.exp(-lam * t)) / (
        lam**2 + w**2)
    return float(q0 * np.exp(-lam * t) + forced)


def _run(disc: Discretization, V: np.ndarray, scheme: str, n_steps: int) -> np.ndarray:
    """u0 = v0 + 0.5 v1; load g(t) = sin(OMEGA t) M (v0 - 2 v2) (so only three modes move)."""
    dt = T_END / n_steps
    u0 = V[:, 0] + 0.5 * V[:, 1]
    shape = disc.M @ (V[:, 0] - 2.0 * V[:, 2])
    integ = Integrator(disc.M, disc.A, dt, scheme)
    integ.reset(u0, 0.0 * shape)
    for k in range(1, n_steps + 1):
        integ.advance(np.sin(OMEGA * k * dt) * shape)
    return integ.u


@pytest.mark.parametrize(("scheme", "order"),
                         [("backward_euler", 1.0), ("bdf2", 2.0), ("crank_nicolson", 2.0)])
def test_temporal_order(scheme: str, order: float, make_scenario: Callable[..., Any]) -> None:
    disc, lam, V = _modal_problem(make_scenario)
    exact = (_exact_mode(lam[0], 1.0, 1.0, T_END) * V[:, 0]
             + _exact_mode(lam[1], 0.5, 0.0, T_END) * V[:, 1]
             + _exact_mode(lam[2], 0.0, -2.0, T_END) * V[:, 2])
    ns = np.array([20, 40, 80, 160])
    errs = np.array([disc.l2_norm(_run(disc, V, scheme, int(n)) - exact) for n in ns])
    slope = np.polyfit(np.log(T_END / ns), np.log(errs), 1)[0]
    # lam dt <= 2.2 on the coarsest step: asymptotic; 10 % slack on the theoretical order.
    assert abs(slope - order) < 0.1 * order, (slope, errs)
    # errors are small, not just decaying (|u| ~ 0.3)
    assert errs[-1] < (5e-3 if order == 1 else 1e-4)


@pytest.mark.parametrize("scheme", ["backward_euler", "bdf2", "crank_nicolson"])
def test_stiff_mode_amplification(scheme: str, make_scenario: Callable[..., Any]) -> None:
    # One step on the stiffest eigenvector v (A v = lam M v), z = lam dt >> 1:
    #   BE: R = 1/(1+z);  CN: R = (1 - z/2)/(1 + z/2) -> -1 (rings);  BDF2: first step BE,
    #   second (1.5 + z) u2 = 2 u1 - 0.5 u0. Exact formulas, so round-off tolerance.
    disc, lam, V = _modal_problem(make_scenario)
    dt = 1.0  # lam_max ~ 71 /s here
    v, z = V[:, -1], lam[-1] * dt
    assert z > 50
    integ = Integrator(disc.M, disc.A, dt, scheme)
    integ.reset(v, np.zeros(disc.n))
    u1 = integ.advance(np.zeros(disc.n)).copy()
    u2 = integ.advance(np.zeros(disc.n))
    if scheme == "backward_euler":
        r1, r2 = 1 / (1 + z), 1 / (1 + z) ** 2
    elif scheme == "crank_nicolson":
        r1 = (1 - z / 2) / (1 + z / 2)
        r2 = r1**2
        assert r1 < -0.9  # the documented ringing of a stiff mode
    else:
        r1 = 1 / (1 + z)
        r2 = (2 * r1 - 0.5) / (1.5 + z)
    assert_allclose(u1, r1 * v, atol=1e-12)
    assert_allclose(u2, r2 * v, atol=1e-12)


def _stencils(disc: Discretization) -> list[Stencil]:
    mesh = disc.mesh
    return [mesh.point_stencil(0.31, 0.62), mesh.gaussian_stencil(0.7, 0.4, 0.08, 4)]


def _k_matrix(n: int, stencils: list[Stencil], gains: np.ndarray) -> np.ndarray:
    K = np.zeros((n, n))
    for st, k in zip(stencils, gains, strict=True):
        q = np.zeros(n)
        q[st.dofs] = st.weights
        K += k * np.outer(q, q)
    return K


def _q_y(n: int, stencils: list[Stencil], gains: np.ndarray, ys: np.ndarray) -> np.ndarray:
    out = np.zeros(n)
    for st, k, y in zip(stencils, gains, ys, strict=True):
        out[st.dofs] += k * y * st.weights
    return out


@pytest.mark.parametrize("scheme", ["backward_euler", "bdf2", "crank_nicolson"])
def test_injection_steps_match_direct_dense_solve(scheme: str, rng: np.random.Generator,
                                                  make_scenario: Callable[..., Any]) -> None:
    # Three steps of M u' = -A u + g - sum_s k_s q_s (q_s.u - y_s), written out densely per
    # scheme and solved with numpy; the Woodbury path must agree to round-off (~1e-10 rel.).
    scn = make_scenario({"mesh": {"nx": 7, "ny": 6},
                         "pde": {"advection_x": 2.0, "reaction": 0.5}})
    disc = Discretization(scn)
    n, dt = disc.n, 0.02
    M, A = disc.M.toarray(), disc.A.toarray()
    sts = _stencils(disc)
    gains = np.array([63.0, 7.0])
    u0 = rng.normal(size=n)
    loads = [rng.normal(size=n) for _ in range(4)]
    readings = [rng.normal(size=2) for _ in range(4)]
    K = _k_matrix(n, sts, gains)
    integ = Integrator(disc.M, disc.A, dt, scheme)
    integ.reset(u0, loads[0], Injection(tuple(sts), gains, readings[0]))
    ref = [u0]
    for k in range(1, 4):
        inj = Injection(tuple(sts), gains, readings[k])
        got = integ.advance(loads[k], inj)
        new_rhs = loads[k] + _q_y(n, sts, gains, readings[k])  # g + K-part at t_{k}
        if scheme == "backward_euler" or (scheme == "bdf2" and k == 1):
            u = np.linalg.solve(M + dt * (A + K), M @ ref[-1] + dt * new_rhs)
        elif scheme == "bdf2":
            u = np.linalg.solve(1.5 * M + dt * (A + K),
                                M @ (2 * ref[-1] - 0.5 * ref[-2]) + dt * new_rhs)
        else:
            old_rhs = loads[k - 1] + _q_y(n, sts, gains, readings[k - 1])
            u = np.linalg.solve(M + 0.5 * dt * (A + K),
                                (M - 0.5 * dt * (A + K)) @ ref[-1]
                                + 0.5 * dt * (old_rhs + new_rhs))
        ref.append(u)
        assert_allclose(got, u, rtol=1e-10, atol=1e-10 * np.abs(u).max())


def test_column_cache_is_reused_for_a_fixed_sensor(make_scenario: Callable[..., Any]) -> None:
    disc = Discretization(make_scenario({"mesh": {"nx": 10, "ny": 10}}))
    integ = Integrator(disc.M, disc.A, 0.01, "backward_euler")
    st = disc.mesh.point_stencil(0.43, 0.57)
    integ.reset(np.ones(disc.n), np.zeros(disc.n))
    for _ in range(5):
        integ.advance(np.zeros(disc.n), Injection((st,), np.array([63.0]), np.array([1.0])))
    assert integ.factorization.column_solves == len(st.dofs) == 4


def test_unknown_scheme_is_rejected(make_scenario: Callable[..., Any]) -> None:
    disc = Discretization(make_scenario())
    with pytest.raises(ValueError, match="forward_euler"):
        Integrator(disc.M, disc.A, 0.01, "forward_euler")

