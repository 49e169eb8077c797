"""SUPG stabilization (``mesh.stabilization: supg``, hazard_core.galerkin): the parameter tau,
the assembled terms against an independent scikit-fem assembly, exactness on a 1D boundary
layer where plain Galerkin oscillates below zero, convergence on manufactured solutions, the
time-dependent (Petrov-Galerkin mass) path through the stepper and the observer, and the paper
scenario's field against a diffusion-free characteristics reference."""

from __future__ import annotations

from collections.abc import Callable
from decimal import Decimal, localcontext
from typing import Any

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from numpy.testing import assert_allclose

from hazard_core.errors import ScenarioError
from hazard_core.galerkin import (
    DENSE_MASS_MAX,
    Discretization,
    streamline_length,
    supg_tau,
    upwind_function,
)
from hazard_core.observer import Observer
from hazard_core.plant import Plant
from hazard_core.scenario import load_scenario
from hazard_core.stepper import Injection, Integrator
from test_core_galerkin import (  # the manufactured-solution machinery (tests/ is on sys.path)
    CASES,
    SIN,
    SKFEM_CASES,
    Manufactured,
    _ev,
    _skfem_reference,
    _steady_errors,
)

# --------------------------------------------------------------------------- tau


def _xi_decimal(pe: float) -> float:
    """coth Pe - 1/Pe with 60 significant digits (independent of floating point)."""
    with localcontext() as ctx:
        ctx.prec = 60
        x = Decimal(pe)
        e2 = (2 * x).exp()
        return float((e2 + 1) / (e2 - 1) - 1 / x)


def test_upwind_function_against_high_precision() -> None:
    pe = np.array([1e-9, 1e-6, 1e-3, 0.0499999, 0.05, 0.2, 0.5, 1.0, 3.0, 40.0, 1e6])
    assert_allclose(upwind_function(pe), [_xi_decimal(p) for p in pe], rtol=1e-12, atol=0)
    assert upwind_function(np.zeros(1))[0] == 0.0
    xi = upwind_function(np.linspace(0.0, 50.0, 2001))
    assert np.all(np.diff(xi) > 0) and xi[-1] < 1.0  # increasing in [0, 1)


def test_streamline_length_on_a_rectangle() -> None:
    hx, hy = 0.1, 0.05
    b = np.array([[1.0, 0.0], [0.0, -2.0], [1.0, 1.0], [3.0, 1.0], [0.0, 0.0]])
    # along x: hx; along y: hy; diagonal: the chord min(hx, hy) sqrt(2); (3, 1): the chord
    # leaves through the top/bottom sides at hy / sin(theta) = hy sqrt(10)
    expected = [hx, hy, hy * np.sqrt(2.0), min(hx * np.sqrt(10) / 3, hy * np.sqrt(10)), hx]
    assert_allclose(streamline_length(hx, hy, b[:, 0], b[:, 1]), expected, rtol=1e-14)


def test_tau_regimes() -> None:
    h = 0.05
    # advection dominated (Pe = 2.5e4): tau -> h / (2 |b|) (1 - 1/Pe)
    t_adv = supg_tau(h, h, np.array([5.0]), np.array([0.0]), np.array([1e-5]), np.array([1.0]))
    assert_allclose(t_adv, h / 10 * (1 - 1 / 12500), rtol=1e-12)
    # diffusion dominated (Pe = 2.5e-4): tau -> h^2 / (12 D); the diffusion is along b only
    t_dif = supg_tau(h, h, np.array([0.0]), np.array([1e-3]), np.array([7.0]), np.array([0.1]))
    assert_allclose(t_dif, h**2 / (12 * 0.1), rtol=1e-6)
    # no advection: no stabilization, and no NaN
    assert supg_tau(h, h, np.zeros(1), np.zeros(1), np.ones(1), np.ones(1))[0] == 0.0


def test_no_advection_means_plain_galerkin(make_scenario: Callable[..., Any]) -> None:
    # tau = 0 where b = 0: SUPG must give the Galerkin matrices exactly
    pde = {"diffusion_x": "1 + x", "reaction": 2.0, "source_b": "x*y", "source_f": 1.0}
    plain = Discretization(make_scenario({"pde": pde}))
    supg = Discretization(make_scenario({"pde": pde, "mesh": {"stabilization": "supg"}}))
    assert plain.tau is None and supg.tau is not None and np.all(supg.tau == 0.0)
    for name in ("M", "A"):
        assert_allclose(getattr(supg, name).toarray(), getattr(plain, name).toarray(),
                        rtol=0, atol=1e-15)
    assert_allclose(supg.F, plain.F, rtol=0, atol=1e-15)


def test_none_keeps_the_galerkin_mass_as_the_one_matrix(make_scenario: Callable[..., Any]
                                                       ) -> None:
    disc = Discretization(make_scenario({"pde": {"advection_x": 3.0}}))
    assert disc.stabilization == "none" and disc.M is disc.gram and disc.tau is None


def test_unknown_stabilization_is_rejected(make_scenario: Callable[..., Any]) -> None:
    with pytest.raises(ScenarioError) as ei:
        make_scenario({"mesh": {"stabilization": "upwind"}})
    msg = str(ei.value)
    assert "mesh.stabilization" in msg and "none" in msg and "supg" in msg


# --------------------------------------------------------------------------- assembly


def _tau_ref(bx: Any, by: Any, dx: Any, dy: Any, hx: float, hy: float) -> Any:
    """tau = h / (2|b|) (coth Pe - 1/Pe), written out independently of hazard_core."""
    speed = np.hypot(bx, by)
    h = 1.0 / np.maximum(np.abs(bx) / (hx * speed), np.abs(by) / (hy * speed))
    d_b = (bx**2 * dx + by**2 * dy) / speed**2
    pe = speed * h / (2 * d_b)
    return h / (2 * speed) * (np.cosh(pe) / np.sinh(pe) - 1 / pe)


# The scikit-fem cases of test_core_galerkin with the advection scaled up so that the cell
# Peclet number spans ~0.3-6 (both regimes of tau), and the derivatives of the diffusion.
SUPG_SKFEM = {
    "general": {**SKFEM_CASES["general"], "ax": "30*(1 + y)", "ay": "20*(x - 0.5) + 3",
                "dx_x": "y", "dy_y": "-1 + 0*y"},
    "separable": {**SKFEM_CASES["separable"], "ax": "21.0", "ay": "-39.0",
                  "dx_x": "2*x", "dy_y": "1 + 0*y"},
}


@pytest.mark.parametrize("case", list(SUPG_SKFEM))
def test_supg_matrices_match_scikit_fem(case: str, make_scenario: Callable[..., Any]) -> None:
    from skfem import Basis, BilinearForm, ElementQuad1, LinearForm, MeshQuad, asm

    from test_core_galerkin import _our_dof_to_skfem

    ex = SUPG_SKFEM[case]
    scn = make_scenario({
        "domain": {"lx": 1.2, "ly": 0.9}, "mesh": {"nx": 6, "ny": 5, "quadrature": 4,
                                                   "stabilization": "supg"},
        "pde": {"diffusion_x": ex["dx"], "diffusion_y": ex["dy"], "advection_x": ex["ax"],
                "advection_y": ex["ay"], "reaction": ex["r"], "source_b": ex["s"],
                "source_f": 1.0},
        "boundary": {"top": {"type": "robin", "c": ex["top_c"], "b": ex["top_b"], "f": "2.0"},
                     "right": {"type": "robin", "c": ex["right_c"], "b": ex["right_b"],
                               "f": "3.0"}},
    })
    disc = Discretization(scn)
    ref = _skfem_reference(scn, ex, intorder=6)  # the Galerkin part, Robin sides included
    hx, hy = 1.2 / 6, 0.9 / 5
    sk_mesh = MeshQuad.init_tensor(np.linspace(0, 1.2, 7), np.linspace(0, 0.9, 6))
    basis = Basis(sk_mesh, ElementQuad1(), intorder=6)

    def c(name: str, x: Any) -> Any:
        return _ev(ex[name], x[0], x[1])

    def tau_b(w: Any) -> tuple[Any, Any, Any]:
        centre = w.x.mean(axis=-1, keepdims=True)  # tensor Gauss points: their mean is it
        tau = _tau_ref(-c("ax", centre), -c("ay", centre), c("dx", centre), c("dy", centre),
                       hx, hy)
        return tau, -c("ax", w.x), -c("ay", w.x)

    @BilinearForm
    def supg_mass(u: Any, v: Any, w: Any) -> Any:
        tau, bx, by = tau_b(w)
        return tau * (bx * v.grad[0] + by * v.grad[1]) * u

    @BilinearForm
    def supg_operator(u: Any, v: Any, w: Any) -> Any:
        tau, bx, by = tau_b(w)
        residual = ((bx - c("dx_x", w.x)) * u.grad[0] + (by - c("dy_y", w.x)) * u.grad[1]
                    + c("r", w.x) * u)
        return tau * (bx * v.grad[0] + by * v.grad[1]) * residual

    @LinearForm
    def supg_source(v: Any, w: Any) -> Any:
        tau, bx, by = tau_b(w)
        return tau * (bx * v.grad[0] + by * v.grad[1]) * c("s", w.x)

    perm = _our_dof_to_skfem(disc, ref["p"])
    M = (ref["M"] + asm(supg_mass, basis)).toarray()[np.ix_(perm, perm)]
    A = (ref["A"] + asm(supg_operator, basis)).toarray()[np.ix_(perm, perm)]
    F = (ref["F"] + asm(supg_source, basis))[perm]
    # the derivative of the diffusion is a central difference (~1e-10 relative): 1e-9
    assert_allclose(disc.M.toarray(), M, rtol=0, atol=1e-12 * np.abs(M).max())
    assert_allclose(disc.A.toarray(), A, rtol=0, atol=1e-9 * np.abs(A).max())
    assert_allclose(disc.F, F, rtol=0, atol=1e-12 * np.abs(F).max())
    assert_allclose(disc.gram.toarray(), ref["M"].toarray()[np.ix_(perm, perm)], rtol=0,
                    atol=1e-15)
    expected_load = F + 2.0 * ref["side_loads"]["top"][perm] + 3.0 * ref["side_loads"][
        "right"][perm]
    assert_allclose(disc.load(0.5), expected_load, rtol=0, atol=1e-12 * np.abs(F).max())
    assert np.abs(disc.M - disc.M.T).max() > 1e-3 * np.abs(M).max()  # really Petrov-Galerkin


def test_supg_on_the_kronecker_path_equals_the_general_path() -> None:
    # The paper scenario under SUPG: the Galerkin part by Kronecker products (separable) or by
    # 2D quadrature, plus the same SUPG terms, must agree to round-off.
    scn = load_scenario("paper").with_overrides({"mesh.stabilization": "supg"})
    kron, gen = Discretization(scn), Discretization(scn, force_general=True)
    assert kron.separable and not gen.separable
    for name in ("M", "A", "gram"):
        k, g = getattr(kron, name).toarray(), getattr(gen, name).toarray()
        assert_allclose(k, g, rtol=0, atol=1e-12 * np.abs(g).max(), err_msg=name)
    assert_allclose(kron.F, gen.F, rtol=0, atol=1e-13 * np.abs(gen.F).max())


# --------------------------------------------------------------------------- 1D boundary layer

D_LAYER = 0.01


def _layer_scenario(make_scenario: Callable[..., Any], nx: int, stabilization: str,
                    **time: Any) -> Any:
    """-D u'' + u' = -1 on (0, 1), u(0) = u(1) = 0 (b = +1: ax = -1), on an nx x 2 mesh whose
    top and bottom are zero-flux Robin sides, so the 2D solution does not depend on y."""
    return make_scenario({
        "mesh": {"nx": nx, "ny": 2, "stabilization": stabilization},
        "pde": {"diffusion_x": D_LAYER, "diffusion_y": D_LAYER, "advection_x": -1.0,
                "source_b": -1.0, "source_f": 1.0},
        "boundary": {"top": {"type": "robin"}, "bottom": {"type": "robin"}},
        "time": time or {"t_end": 1.0, "dt": 0.01},
    })


def _layer_exact(x: np.ndarray) -> np.ndarray:
    """u = w + x solves -D u'' + u' = 0, u(0) = 0, u(1) = 1: (exp(x/D) - 1) / (exp(1/D) - 1),
    written with exp((x - 1)/D) so it does not overflow."""
    return (np.exp((x - 1) / D_LAYER) - np.exp(-1 / D_LAYER)) / (1 - np.exp(-1 / D_LAYER))


def _layer_nodal(disc: Discretization, w: np.ndarray) -> np.ndarray:
    """Nodal u = w + x along x (rows of the full array; asserted y-independent)."""
    full = disc.mesh.to_full(w)
    assert np.ptp(full, axis=1).max() < 1e-12
    # x is in the bilinear space and satisfies the discrete equations of -D u'' + u' = 0 up to
    # the source that w carries, for Galerkin and SUPG alike: u_h = w_h + x exactly
    return full[:, 0] + disc.mesh.x_nodes


@pytest.mark.parametrize("nx", [10, 20, 40])
def test_boundary_layer_supg_is_nodally_exact_and_galerkin_undershoots(
        nx: int, make_scenario: Callable[..., Any]) -> None:
    # Cell Peclet |b| h / (2 D) = 5, 2.5, 1.25. With the coth tau, SUPG on linear elements is
    # nodally exact in 1D (Brooks & Hughes 1982): the exact layer sits between the last two
    # nodes, and nothing is negative. Plain Galerkin's nodal values go like r^i with
    # r = (1 + Pe) / (1 - Pe) < 0: they alternate in sign next to the layer.
    x = np.linspace(0.0, 1.0, nx + 1)
    exact = _layer_exact(x)
    out = {}
    for st in ("none", "supg"):
        disc = Discretization(_layer_scenario(make_scenario, nx, st))
        w = spla.spsolve(disc.A.tocsc(), disc.load(0.0))
        out[st] = _layer_nodal(disc, w)
    assert_allclose(out["supg"], exact, rtol=0, atol=1e-12)
    assert out["supg"].min() >= -1e-12
    pe = 1.0 / nx / (2 * D_LAYER)
    # Galerkin: u_i = (r^i - 1) / (r^N - 1) exactly (the discrete solution of the 3-point
    # scheme D (-u_{i-1} + 2u_i - u_{i+1})/h^2 + (u_{i+1} - u_{i-1})/(2h) = 0)
    r = (1 + pe) / (1 - pe)
    gal = (r ** np.arange(nx + 1) - 1) / (r**nx - 1)
    assert_allclose(out["none"], gal, rtol=0, atol=1e-10)
    # the last interior node is about 1/r = (1 - Pe) / (1 + Pe): -0.69, -0.43, -0.11
    assert out["none"].min() < min(-0.1, 0.9 * (1 - pe) / (1 + pe))


def test_boundary_layer_transient_reaches_the_exact_steady_state(
        make_scenario: Callable[..., Any]) -> None:
    # From w = 0 (u = x) the PG-mass model M u' = -A u + g, integrated by BDF2 through the
    # stepper (non-symmetric M and S, banded LU), settles on the nodally exact layer; all the
    # way it stays within [0, 1] (SUPG) while Galerkin leaves it (undershoots below 0).
    nx = 20
    x = np.linspace(0.0, 1.0, nx + 1)
    lows = {}
    for st in ("none", "supg"):
        scn = _layer_scenario(make_scenario, nx, st, t_end=3.0, dt=0.02)
        disc = Discretization(scn)
        integ = Integrator(disc.M, disc.A, scn.time.dt, "bdf2", disc.mass_matvec)
        assert integ.factorization.banded
        integ.reset(np.zeros(disc.n), disc.load(0.0))
        low = 0.0
        for k in range(1, scn.time.steps + 1):
            low = min(low, float(_layer_nodal(disc, integ.advance(disc.load(k * 0.02))).min()))
        lows[st] = low
        if st == "supg":
            # the transient has decayed (measured 2e-15 off the exact nodal values at 3 s)
            assert_allclose(_layer_nodal(disc, integ.u), _layer_exact(x), rtol=0, atol=1e-9)
    assert lows["supg"] >= -1e-12  # measured -2e-15
    assert lows["none"] < -0.3  # measured -0.43


# --------------------------------------------------------------------------- convergence

# Advection dominated (cell Peclet |b| h / (2 D) = 7.0 at h = 1/8 down to 0.87 at 1/64), on a
# smooth solution without layers: SUPG's error analysis gives L2 order 1.5 while the cell
# Peclet number is large, 2 once it falls below 1.
HIGH_PECLET = Manufactured(**SIN, dx="0.01*(1 + 0.5*x)", dx_x="0.005", dy="0.01", dy_y="0",
                           ax="1 + y", ay="-x", r="0.2")


@pytest.mark.parametrize("case", [*CASES, "high-peclet"])
def test_supg_manufactured_solution_convergence(case: str,
                                                make_scenario: Callable[..., Any]) -> None:
    m, boundary, force_general = CASES.get(case, (HIGH_PECLET, None, True))
    ns = np.array([8, 16, 32, 64])
    errs = np.array([_steady_errors(make_scenario, m, int(n), boundary, force_general,
                                    stabilization="supg") for n in ns])
    slope_l2 = np.polyfit(np.log(1.0 / ns), np.log(errs[:, 0]), 1)[0]
    slope_h1 = np.polyfit(np.log(1.0 / ns), np.log(errs[:, 1]), 1)[0]
    # measured: 2.000 (all low-Peclet cases, as plain Galerkin) and 1.67 at high Peclet
    # (local orders 1.66, 1.59, 1.78: rising towards 2 as the cell Peclet number falls below 1)
    assert slope_l2 >= (1.5 if case == "high-peclet" else 1.8), (slope_l2, errs)
    assert slope_h1 >= 0.9, (slope_h1, errs)
    assert errs[-1, 0] < 1e-3 and errs[-1, 1] < 5e-2


# --------------------------------------------------------------------------- in the model


def test_norms_use_the_galerkin_mass_and_products_the_pg_mass(rng: np.random.Generator) -> None:
    for n in (21, DENSE_MASS_MAX + 10):  # the dense-factor and the sparse paths
        scn = load_scenario("paper").with_overrides({"mesh.nx": n, "mesh.ny": n,
                                                     "mesh.stabilization": "supg"})
        disc = Discretization(scn)
        plain = Discretization(scn.with_overrides({"mesh.stabilization": "none"}))
        assert (disc.gram != plain.M).nnz == 0  # the Galerkin mass, bit for bit
        v = rng.standard_normal(disc.n)
        assert_allclose(disc.mass_matvec(v), disc.M @ v, rtol=0, atol=0)
        assert np.abs(disc.M @ v - disc.gram @ v).max() > 1e-6
        ref = float(np.sqrt(v @ (plain.M @ v)))
        assert_allclose(disc.l2_norm(v), ref, rtol=1e-13)
        assert_allclose(disc.l2_norms(v, 2 * v), [ref, 2 * ref], rtol=1e-12)


def test_injection_solve_with_a_non_symmetric_model(rng: np.random.Generator) -> None:
    # Sherman-Morrison with columns of S^-1 needs no symmetry: one BDF2 start step (backward
    # Euler) with a Dirac injection against a dense direct solve of the SUPG system.
    disc = Discretization(load_scenario("paper").with_overrides({"mesh.stabilization": "supg"}))
    dt, k, y = 0.01, 63.0, 0.7
    st = disc.mesh.point_stencil(0.3913, 0.7908)
    q = np.zeros(disc.n)
    q[st.dofs] = st.weights
    u0, g = rng.standard_normal(disc.n), rng.standard_normal(disc.n)
    integ = Integrator(disc.M, disc.A, dt, "bdf2", disc.mass_matvec)
    integ.reset(u0, g)
    got = integ.advance(g, Injection((st,), np.array([k]), np.array([y])))
    M, A = disc.M.toarray(), disc.A.toarray()
    want = np.linalg.solve(M + dt * (A + k * np.outer(q, q)), M @ u0 + dt * g + dt * k * y * q)
    assert_allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())


def test_plant_and_observer_integrate_the_same_supg_model() -> None:
    # An observer that knows the source and the initial field has nothing to correct: its
    # estimate stays the truth to round-off only if it integrates the plant's SUPG model.
    paper = load_scenario("paper")
    scn = paper.with_overrides({"mesh.stabilization": "supg", "observer.model_source": True,
                                "observer.initial": paper.pde.initial.source})
    plant = Plant(scn)
    disc = plant.disc
    obs = Observer(scn, disc)
    integ = Integrator(disc.M, disc.A, scn.time.dt, scn.time.scheme)
    integ.reset(disc.u0, disc.load(0.0))
    for k in range(31):
        meas = plant.measurements()
        out = obs.update(k, meas.positions, meas.values, plant.field())
        assert out.l2_error <= 1e-12 * out.truth_norm
        if k:
            assert_allclose(plant.u, integ.advance(disc.load(k * scn.time.dt)), rtol=0,
                            atol=1e-12)
        plant.step(np.zeros((1, 2)))


# --------------------------------------------------------------------------- paper scenario


def _characteristics_max(scn: Any, t: float) -> float:
    """max over a 101 x 101 grid of the diffusion-free solution of the paper PDE at t (s):
    u_t + b . grad u = -r u + b_src f, b = -(ax, ay) = (-5, 6), zero inflow on x = 1 and y = 0,
    integrated along the characteristics (trapezoid, 400 points) after the initial field has
    left (t > 1/6 s). Independent of the mesh; diffusion (D = 0.01 over the ~0.13 s transit)
    would lower the peak by a few per cent."""
    pde, prm = scn.pde, scn.to_dict()["parameters"]
    ax, ay, r = pde.advection_x.scalar(), pde.advection_y.scalar(), pde.reaction.scalar()
    assert (ax, ay) == (5.0, -6.0) and t > 1 / 6
    a, x0, y0 = prm["source_amplitude"], prm["source_x"], prm["source_y"]
    w, dec = prm["source_width"], prm["source_decay"]
    X, Y = np.meshgrid(np.linspace(0, 1, 101), np.linspace(0, 1, 101), indexing="ij")
    s_in = np.minimum((1 - X) / ax, Y / -ay)  # time back to the inflow boundary
    s = np.linspace(0.0, 1.0, 400)[None, None, :] * s_in[..., None]
    f = (a * np.exp(-dec * (t - s)) * np.exp(-r * s)
         * np.exp(-((X[..., None] + ax * s - x0) ** 2 + (Y[..., None] + ay * s - y0) ** 2)
                  / (2 * w * w)))
    return float(np.trapezoid(f, s, axis=-1).max())


def test_paper_field_at_one_second() -> None:
    # The figures for plain Galerkin (min -1.22, max 4.78, 7 % of the nodes negative)
    # and SUPG's against the characteristics maximum 1.697: SUPG 1.639 (3 % low: diffusion and
    # the nodes' spacing), Galerkin 2.8x over.
    # (the source values of the scenario; the shipped paper.yaml has since been refitted)
    base = load_scenario("paper").with_overrides({
        "parameters.source_amplitude": 37.75, "parameters.source_x": 0.78,
        "parameters.source_y": 0.2371, "parameters.source_width": 0.2177,
        "parameters.source_decay": 0.3895})
    ref = _characteristics_max(base, 1.0)
    assert_allclose(ref, 1.697, atol=2e-3)
    out = {}
    for st in ("none", "supg"):
        scn = base.with_overrides({"mesh.stabilization": st})
        plant = Plant(scn)
        for _ in range(round(1.0 / scn.time.dt)):
            plant.step(np.zeros((1, 2)))
        out[st] = plant.field()
    gal, supg = out["none"], out["supg"]
    assert_allclose([gal.min(), gal.max()], [-1.2215, 4.7781], atol=1e-4)
    assert 0.07 < np.mean(gal < 0) < 0.08
    assert gal.max() > 2.5 * ref
    assert supg.min() >= 0.0 and np.mean(supg < 0) == 0.0
    assert 0.95 * ref < supg.max() < 1.01 * ref
