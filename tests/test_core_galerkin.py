"""Galerkin discretization (hazard_core.galerkin): convergence against manufactured solutions,
an independent cross-check of the assembled matrices with scikit-fem, Kronecker vs 2D assembly,
and evaluation of bilinear fields."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.testing import assert_allclose

from hazard_core.galerkin import Discretization, TensorMesh
from hazard_core.scenario import load_scenario

# The namespace our own test expressions are evaluated in (independently of hazard_core.expr).
_NS: dict[str, Any] = {"sin": np.sin, "cos": np.cos, "exp": np.exp, "pi": np.pi}


def _ev(src: str, x: Any, y: Any) -> Any:
    out = eval(src, {"__builtins__": {}}, {**_NS, "x": x, "y": y})  # our own strings only
    return np.broadcast_to(np.asarray(out, dtype=float), np.broadcast(x, y).shape)


@dataclass(frozen=True)
class Manufactured:
    """An exact u with its derivatives, and the PDE coefficients, all as expression strings.

    The PDE is  -d/dx(Dx u_x) - d/dy(Dy u_y) - ax u_x - ay u_y + r u = s  (the steady state of
    paper eq. (1) in the sign convention of PdeSpec); ``s`` is derived by the product rule.
    """

    u: str
    ux: str
    uy: str
    uxx: str
    uyy: str
    dx: str
    dx_x: str  # d(Dx)/dx
    dy: str
    dy_y: str  # d(Dy)/dy
    ax: str
    ay: str
    r: str

    @property
    def source(self) -> str:
        return (f"-({self.dx_x})*({self.ux}) - ({self.dx})*({self.uxx})"
                f" - ({self.dy_y})*({self.uy}) - ({self.dy})*({self.uyy})"
                f" - ({self.ax})*({self.ux}) - ({self.ay})*({self.uy}) + ({self.r})*({self.u})")

    def pde(self) -> dict[str, Any]:
        return {"diffusion_x": self.dx, "diffusion_y": self.dy, "advection_x": self.ax,
                "advection_y": self.ay, "reaction": self.r, "source_b": self.source,
                "source_f": 1.0, "initial": 0.0}


SIN = {"u": "sin(pi*x)*sin(pi*y)", "ux": "pi*cos(pi*x)*sin(pi*y)", "uy": "pi*sin(pi*x)*cos(pi*y)",
       "uxx": "-pi**2*sin(pi*x)*sin(pi*y)", "uyy": "-pi**2*sin(pi*x)*sin(pi*y)"}
# Separable coefficients (Kronecker path). |a| <= 1.1 and D >= 0.8, so the cell Peclet number
# |a| h / (2 D) <= 0.09 at the coarsest h = 1/8: plain Galerkin is in its asymptotic regime.
SEPARABLE = Manufactured(**SIN, dx="1 + 0.5*x", dx_x="0.5", dy="0.8 + 0.4*y", dy_y="0.4",
                         ax="1.0", ay="-0.5", r="2.0")
# Non-separable, variable coefficients (2D quadrature path); cell Peclet <= 2 * (1/8) / 2 = 0.125.
GENERAL = Manufactured(**SIN, dx="1 + 0.5*x*y", dx_x="0.5*y", dy="1 + 0.3*sin(pi*x)*y",
                       dy_y="0.3*sin(pi*x)", ax="1 + y", ay="-x", r="1 + x*y")
# Robin on top and right (left/bottom Dirichlet): u = sin(a x) sin(a y), a = 1.5, does not
# vanish on y = 1 or x = 1. With du/dn = b + c u there, b = du/dn - c u on each side.
A_R = 1.5
ROBIN = Manufactured(
    u=f"sin({A_R}*x)*sin({A_R}*y)", ux=f"{A_R}*cos({A_R}*x)*sin({A_R}*y)",
    uy=f"{A_R}*sin({A_R}*x)*cos({A_R}*y)", uxx=f"-{A_R}**2*sin({A_R}*x)*sin({A_R}*y)",
    uyy=f"-{A_R}**2*sin({A_R}*x)*sin({A_R}*y)", dx="1 + 0.5*x", dx_x="0.5", dy="0.8 + 0.4*y",
    dy_y="0.4", ax="1.0", ay="0.5", r="1.0")
ROBIN_BOUNDARY = {
    "top": {"type": "robin", "c": "-(1 + x)",
            "b": f"{A_R}*sin({A_R}*x)*cos({A_R}) + (1 + x)*sin({A_R}*x)*sin({A_R})", "f": 1.0},
    "right": {"type": "robin", "c": -2.0,
              "b": f"{A_R}*cos({A_R})*sin({A_R}*y) + 2*sin({A_R})*sin({A_R}*y)", "f": 1.0},
}


def _fd_operator(m: Manufactured, x: Any, y: Any, h: float = 1e-4) -> Any:
    """The PDE operator applied to m.u by central differences in flux form (independent of the
    hand-derived derivative strings)."""
    def u(a: Any, b: Any) -> Any:
        return _ev(m.u, a, b)

    def dx(a: Any, b: Any) -> Any:
        return _ev(m.dx, a, b)

    def dy(a: Any, b: Any) -> Any:
        return _ev(m.dy, a, b)

    flux_x = (dx(x + h / 2, y) * (u(x + h, y) - u(x, y))
              - dx(x - h / 2, y) * (u(x, y) - u(x - h, y))) / h**2
    flux_y = (dy(x, y + h / 2) * (u(x, y + h) - u(x, y))
              - dy(x, y - h / 2) * (u(x, y) - u(x, y - h))) / h**2
    ux = (u(x + h, y) - u(x - h, y)) / (2 * h)
    uy = (u(x, y + h) - u(x, y - h)) / (2 * h)
    return (-flux_x - flux_y - _ev(m.ax, x, y) * ux - _ev(m.ay, x, y) * uy
            + _ev(m.r, x, y) * u(x, y))


@pytest.mark.parametrize("m", [SEPARABLE, GENERAL, ROBIN], ids=["separable", "general", "robin"])
def test_manufactured_source_matches_finite_differences(m: Manufactured,
                                                        rng: np.random.Generator) -> None:
    # Guards the hand derivation: central differences with h = 1e-4 have truncation error
    # ~h^2 |u''''| D ~ 1e-7 and round-off ~1e-16 |u| / h^2 ~ 1e-8; |s| is O(10).
    x, y = rng.uniform(0.05, 0.95, (2, 50))
    assert_allclose(_ev(m.source, x, y), _fd_operator(m, x, y), rtol=0, atol=1e-5)


def fe_errors(mesh: TensorMesh, full: np.ndarray, m: Manufactured, nq: int = 5
              ) -> tuple[float, float]:
    """L2 and H1-seminorm errors of the bilinear field ``full`` against m.u, by nq x nq Gauss
    quadrature on every element (our own evaluation of the bilinear field)."""
    g, w = np.polynomial.legendre.leggauss(nq)
    g, w = 0.5 * (g + 1), 0.5 * w
    ex, ey = np.meshgrid(np.arange(mesh.nx), np.arange(mesh.ny), indexing="ij")
    ex, ey = ex.reshape(-1, 1, 1), ey.reshape(-1, 1, 1)
    s, r = g.reshape(1, -1, 1), g.reshape(1, 1, -1)
    X, Y = (ex + s) * mesh.hx, (ey + r) * mesh.hy
    f00, f10 = full[ex, ey], full[ex + 1, ey]
    f01, f11 = full[ex, ey + 1], full[ex + 1, ey + 1]
    uh = (1 - s) * (1 - r) * f00 + s * (1 - r) * f10 + (1 - s) * r * f01 + s * r * f11
    uhx = ((1 - r) * (f10 - f00) + r * (f11 - f01)) / mesh.hx
    uhy = ((1 - s) * (f01 - f00) + s * (f11 - f10)) / mesh.hy
    W = np.outer(w, w)[None] * mesh.hx * mesh.hy
    l2 = np.sqrt(np.sum(W * (uh - _ev(m.u, X, Y)) ** 2))
    h1 = np.sqrt(np.sum(W * ((uhx - _ev(m.ux, X, Y)) ** 2 + (uhy - _ev(m.uy, X, Y)) ** 2)))
    return float(l2), float(h1)


def _steady_errors(make_scenario: Callable[..., Any], m: Manufactured, n: int,
                   boundary: dict[str, Any] | None, force_general: bool,
                   stabilization: str = "none") -> tuple[float, float]:
    scn = make_scenario({"mesh": {"nx": n, "ny": n, "quadrature": 4,
                                  "stabilization": stabilization},
                         "pde": m.pde(), "boundary": boundary or {}})
    disc = Discretization(scn, force_general=force_general)
    u = spla.spsolve(disc.A.tocsc(), disc.load(0.0))  # steady state: A u = g
    return fe_errors(disc.mesh, disc.mesh.to_full(u), m)


CASES = {
    "separable-kron": (SEPARABLE, None, False),
    "separable-forced-general": (SEPARABLE, None, True),
    "general": (GENERAL, None, False),
    "robin-kron": (ROBIN, ROBIN_BOUNDARY, False),
    "robin-general": (ROBIN, ROBIN_BOUNDARY, True),
}


@pytest.mark.parametrize("case", list(CASES))
def test_manufactured_solution_convergence(case: str, make_scenario: Callable[..., Any]) -> None:
    m, boundary, force_general = CASES[case]
    ns = np.array([8, 16, 32, 64])
    errs = np.array([_steady_errors(make_scenario, m, int(n), boundary, force_general)
                     for n in ns])
    # Bilinear elements: ||u - u_h||_L2 = O(h^2), |u - u_h|_H1 = O(h). Least-squares slope over
    # four meshes (three refinements); the bounds leave 10 % for pre-asymptotic effects.
    slope_l2 = np.polyfit(np.log(1.0 / ns), np.log(errs[:, 0]), 1)[0]
    slope_h1 = np.polyfit(np.log(1.0 / ns), np.log(errs[:, 1]), 1)[0]
    assert slope_l2 >= 1.8, (slope_l2, errs)
    assert slope_h1 >= 0.9, (slope_h1, errs)
    # ... and the errors are small in absolute terms, not just decaying (|u|_L2 ~ 0.5).
    assert errs[-1, 0] < 1e-3
    assert errs[-1, 1] < 5e-2


def test_robin_side_data_matches_normal_derivative(rng: np.random.Generator) -> None:
    # The side data of ROBIN_BOUNDARY must satisfy du/dn = b + c u (guards the derivation).
    s = rng.uniform(0.0, 1.0, 20)
    top, right = ROBIN_BOUNDARY["top"], ROBIN_BOUNDARY["right"]
    one = np.ones_like(s)
    assert_allclose(_ev(ROBIN.uy, s, one),
                    _ev(top["b"], s, one) + _ev(top["c"], s, one) * _ev(ROBIN.u, s, one),
                    atol=1e-13)
    assert_allclose(_ev(ROBIN.ux, one, s),
                    _ev(right["b"], one, s) + _ev(str(right["c"]), one, s) * _ev(ROBIN.u, one, s),
                    atol=1e-13)


# --------------------------------------------------------------------------- scikit-fem


def _skfem_reference(scn: Any, exprs: dict[str, str], intorder: int) -> dict[str, Any]:
    """Mass, operator and load assembled by scikit-fem (MeshQuad + ElementQuad1) on the same
    uniform mesh, with the sign conventions of the Discretization docstring:
    A = int Dx u_x v_x + Dy u_y v_y - (ax u_x + ay u_y) v + r u v - sum_robin int_side Dn c u v.
    Returns full (all nodes) matrices and the node coordinates."""
    from skfem import Basis, BilinearForm, ElementQuad1, FacetBasis, LinearForm, MeshQuad, asm

    dom, msh = scn.domain, scn.mesh
    mesh = MeshQuad.init_tensor(np.linspace(0, dom.lx, msh.nx + 1),
                                np.linspace(0, dom.ly, msh.ny + 1))
    elem = ElementQuad1()
    basis = Basis(mesh, elem, intorder=intorder)

    def c(name: str, w: Any) -> Any:
        return _ev(exprs[name], w.x[0], w.x[1])

    @BilinearForm
    def mass(u: Any, v: Any, w: Any) -> Any:
        return u * v

    @BilinearForm
    def operator(u: Any, v: Any, w: Any) -> Any:
        return (c("dx", w) * u.grad[0] * v.grad[0] + c("dy", w) * u.grad[1] * v.grad[1]
                - (c("ax", w) * u.grad[0] + c("ay", w) * u.grad[1]) * v + c("r", w) * u * v)

    @LinearForm
    def source(v: Any, w: Any) -> Any:
        return c("s", w) * v

    M = asm(mass, basis)
    A = asm(operator, basis)
    F = asm(source, basis)
    side_loads = {}
    for side, (axis, at, dn) in {"top": (1, dom.ly, "dy"), "right": (0, dom.lx, "dx")}.items():
        if f"{side}_c" not in exprs:
            continue
        fb = FacetBasis(mesh, elem, intorder=intorder,
                        facets=mesh.facets_satisfying(lambda x, a=axis, v=at: np.isclose(x[a], v)))

        @BilinearForm
        def robin(u: Any, v: Any, w: Any, s: str = side, d: str = dn) -> Any:
            return c(d, w) * _ev(exprs[f"{s}_c"], w.x[0], w.x[1]) * u * v

        @LinearForm
        def robin_load(v: Any, w: Any, s: str = side, d: str = dn) -> Any:
            return c(d, w) * _ev(exprs[f"{s}_b"], w.x[0], w.x[1]) * v

        A = A - asm(robin, fb)
        side_loads[side] = asm(robin_load, fb)
    return {"M": M, "A": A, "F": F, "side_loads": side_loads, "p": mesh.p}


def _our_dof_to_skfem(disc: Discretization, p: np.ndarray) -> np.ndarray:
    """skfem node index of each of our dofs, matched by coordinates."""
    mesh = disc.mesh
    ij = np.rint(np.stack([p[0] / mesh.hx, p[1] / mesh.hy])).astype(int)
    assert_allclose(ij[0] * mesh.hx, p[0], atol=1e-12)  # the two meshes share their nodes
    assert_allclose(ij[1] * mesh.hy, p[1], atol=1e-12)
    dof = mesh.node_to_dof[ij[0], ij[1]]
    perm = -np.ones(mesh.n_dofs, dtype=int)
    perm[dof[dof >= 0]] = np.nonzero(dof >= 0)[0]
    assert np.all(perm >= 0)
    return perm


# Polynomial coefficients make every integrand polynomial of degree <= 3 per axis (bilinear
# basis x degree-(1,1) coefficient), so 4-point Gauss (ours) and intorder 6 (skfem) are both
# exact and the matrices must agree to round-off. A non-square, non-uniform-count mesh
# (lx = 1.2, ly = 0.9, 6 x 5) catches x/y mix-ups.
SKFEM_CASES = {
    "general": {"dx": "1 + x*y", "dy": "2 + x - y", "ax": "1 + y", "ay": "x - 0.5",
                "r": "0.5 + x*y", "s": "x + y*y", "top_c": "1 + x", "top_b": "x*x",
                "right_c": "2 - y", "right_b": "1 + y"},
    "separable": {"dx": "1 + x*x", "dy": "2 + y", "ax": "0.7", "ay": "-1.3", "r": "0.4",
                  "s": "x*y", "top_c": "0.5 + x", "top_b": "1 - x",
                  "right_c": "-1 + 0*y", "right_b": "y*y"},
}


@pytest.mark.parametrize("case", list(SKFEM_CASES))
def test_matrices_match_scikit_fem(case: str, make_scenario: Callable[..., Any]) -> None:
    ex = SKFEM_CASES[case]
    scn = make_scenario({
        "domain": {"lx": 1.2, "ly": 0.9}, "mesh": {"nx": 6, "ny": 5, "quadrature": 4},
        "pde": {"diffusion_x": ex["dx"], "diffusion_y": ex["dy"], "advection_x": ex["ax"],
                "advection_y": ex["ay"], "reaction": ex["r"], "source_b": ex["s"],
                "source_f": 1.0},
        "boundary": {"top": {"type": "robin", "c": ex["top_c"], "b": ex["top_b"], "f": "2.0"},
                     "right": {"type": "robin", "c": ex["right_c"], "b": ex["right_b"],
                               "f": "3.0"}},
    })
    disc = Discretization(scn)
    assert disc.separable is (case == "separable")
    ref = _skfem_reference(scn, ex, intorder=6)
    perm = _our_dof_to_skfem(disc, ref["p"])
    # round-off of sums of O(1) entries: 1e-12 relative to the largest entry
    for name in ("M", "A"):
        ours = disc.__dict__[name].toarray()
        theirs = ref[name].toarray()[np.ix_(perm, perm)]
        assert_allclose(ours, theirs, rtol=0, atol=1e-12 * np.abs(theirs).max(), err_msg=name)
    assert_allclose(disc.F, ref["F"][perm], rtol=0, atol=1e-13)
    # g(t) = f(t) F + 2 F_top + 3 F_right (f = 1 here)
    expected_load = ref["F"] + 2.0 * ref["side_loads"]["top"] + 3.0 * ref["side_loads"]["right"]
    assert_allclose(disc.load(0.5), expected_load[perm], rtol=0, atol=1e-13)
    assert_allclose(disc.load(0.5, source=False), (expected_load - ref["F"])[perm],
                    rtol=0, atol=1e-13)


def test_robin_side_only_changes_its_boundary_block(make_scenario: Callable[..., Any]) -> None:
    # The Robin term is a boundary mass matrix: removing it (c = 0) changes only the block of
    # the nodes on that side, by int Dn c phi_i phi_j = Dn c (h/6) tridiag(1, 4, 1) for
    # constants Dn = 2, c = 1.5 (the Dirichlet corners are not dofs).
    pde = {"diffusion_y": 2.0}
    a = Discretization(make_scenario({"pde": pde,
                                      "boundary": {"top": {"type": "robin", "c": 1.5}}}))
    b = Discretization(make_scenario({"pde": pde,
                                      "boundary": {"top": {"type": "robin", "c": 0.0}}}))
    diff = (b.A - a.A).toarray()
    mesh = a.mesh
    on_top = mesh.node_to_dof[:, -1]
    on_top = on_top[on_top >= 0]
    assert len(on_top) == mesh.nx - 1
    mask = np.zeros_like(diff, dtype=bool)
    mask[np.ix_(on_top, on_top)] = True
    assert np.all(diff[~mask] == 0.0)
    k = len(on_top)
    tri = 4 * np.eye(k) + np.eye(k, k=1) + np.eye(k, k=-1)
    assert_allclose(diff[np.ix_(on_top, on_top)], 2.0 * 1.5 * mesh.hx / 6 * tri,
                    rtol=0, atol=1e-14)


def test_kronecker_path_equals_general_path_on_paper_scenario() -> None:
    # The paper coefficients are separable (alpha(x), alpha(y)/2, constant advection and
    # reaction), so the tensor-product quadrature of the 2D path factorizes exactly into the
    # 1D quadratures of the Kronecker path: equal to round-off.
    scn = load_scenario("paper")
    kron = Discretization(scn)
    gen = Discretization(scn, force_general=True)
    assert kron.separable and not gen.separable
    for name in ("M", "A"):
        k, g = kron.__dict__[name].toarray(), gen.__dict__[name].toarray()
        assert_allclose(k, g, rtol=0, atol=1e-12 * np.abs(g).max(), err_msg=name)
    assert_allclose(kron.F, gen.F, rtol=0, atol=1e-13)
    assert_allclose(kron.u0, gen.u0, rtol=0, atol=0)


def test_kronecker_path_equals_general_path_with_robin_sides(
        make_scenario: Callable[..., Any]) -> None:
    scn = make_scenario({
        "domain": {"lx": 1.3, "ly": 0.7}, "mesh": {"nx": 7, "ny": 5},
        "pde": {"diffusion_x": "1 + 0.5*sin(3*x)", "diffusion_y": "0.3 + y**2",
                "advection_x": 2.0, "advection_y": -1.0, "reaction": 0.3},
        "boundary": {"top": {"type": "robin", "c": "cos(x)", "b": "x", "f": "sin(t)"},
                     "right": {"type": "robin", "c": "-y", "b": 1.0, "f": 1.0}},
    })
    kron, gen = Discretization(scn), Discretization(scn, force_general=True)
    assert kron.separable
    for name in ("M", "A"):
        k, g = kron.__dict__[name].toarray(), gen.__dict__[name].toarray()
        assert_allclose(k, g, rtol=0, atol=1e-12 * np.abs(g).max(), err_msg=name)
    assert_allclose(kron.load(0.4), gen.load(0.4), rtol=0, atol=1e-13)


def test_mass_matrix_integrates_constants_exactly(make_scenario: Callable[..., Any]) -> None:
    # With no Dirichlet side every node is a dof and sum_ij M_ij = int 1 = lx ly.
    sides = {s: {"type": "robin"} for s in ("left", "right", "bottom", "top")}
    scn = make_scenario({"domain": {"lx": 1.7, "ly": 0.6}, "boundary": sides,
                         "mesh": {"nx": 5, "ny": 3}})
    disc = Discretization(scn)
    assert disc.n == 6 * 4
    assert_allclose(disc.M.sum(), 1.7 * 0.6, rtol=1e-13)
    assert_allclose(disc.l2_norm(np.ones(disc.n)), np.sqrt(1.7 * 0.6), rtol=1e-13)
    # M is symmetric positive definite
    Md = disc.M.toarray()
    assert_allclose(Md, Md.T, atol=0)
    assert np.linalg.eigvalsh(Md).min() > 0


# --------------------------------------------------------------------------- bilinear fields


def _no_dirichlet_mesh(lx: float = 1.3, ly: float = 0.8, nx: int = 7, ny: int = 5) -> TensorMesh:
    return TensorMesh(lx, ly, nx, ny, dirichlet=frozenset())


def test_value_and_gradient_reproduce_bilinear_functions(rng: np.random.Generator) -> None:
    # f = 1 + 2x - 3y + 0.7xy lies in the bilinear space: its interpolant is itself, so value
    # and gradient are exact (to round-off) everywhere, edges and corners included.
    mesh = _no_dirichlet_mesh()
    X, Y = np.meshgrid(mesh.x_nodes, mesh.y_nodes, indexing="ij")
    full = 1 + 2 * X - 3 * Y + 0.7 * X * Y
    pts = np.vstack([rng.uniform(0, 1, (40, 2)) * [mesh.lx, mesh.ly],
                     [[0, 0], [mesh.lx, mesh.ly], [mesh.lx, 0], [3 * mesh.hx, 2 * mesh.hy]]])
    for x, y in pts:
        assert_allclose(mesh.value_at(full, x, y), 1 + 2 * x - 3 * y + 0.7 * x * y, atol=1e-13)
        assert_allclose(mesh.gradient_at(full, x, y), (2 + 0.7 * y, -3 + 0.7 * x), atol=1e-12)
        assert_allclose(mesh.smoothed_gradient_at(full, x, y), (2 + 0.7 * y, -3 + 0.7 * x),
                        atol=1e-12)


def test_element_gradient_jumps_and_smoothed_gradient_is_continuous() -> None:
    # f = x^2: the element gradient of its interpolant on [x_i, x_i+1] is x_i + x_{i+1}, so it
    # jumps by 2 hx across the edge x = x_3 (half-open cells: the edge belongs to the right
    # element). The recovered gradient is continuous there.
    mesh = _no_dirichlet_mesh()
    X, _ = np.meshgrid(mesh.x_nodes, mesh.y_nodes, indexing="ij")
    full = X**2
    xe, y, d = 3 * mesh.hx, 0.37, 1e-9
    left = mesh.gradient_at(full, xe - d, y)[0]
    on, right = mesh.gradient_at(full, xe, y)[0], mesh.gradient_at(full, xe + d, y)[0]
    assert_allclose(left, 2 * xe - mesh.hx, atol=1e-12)
    assert_allclose([on, right], 2 * xe + mesh.hx, atol=1e-12)
    sm = [mesh.smoothed_gradient_at(full, xe + s, y)[0] for s in (-d, 0.0, d)]
    assert_allclose(sm, 2 * xe, atol=1e-7)  # central difference of x^2 is exact at nodes


def test_dirichlet_sides_hold_zero_and_round_trip(rng: np.random.Generator) -> None:
    mesh = TensorMesh(1.0, 1.0, 6, 4, dirichlet=frozenset(("left", "bottom")))
    assert mesh.n_dofs == 6 * 4  # (7 - 1) x (5 - 1)
    u = rng.normal(size=mesh.n_dofs)
    full = mesh.to_full(u)
    assert np.all(full[0, :] == 0) and np.all(full[:, 0] == 0)
    assert_allclose(mesh.from_full(full), u, atol=0)
    assert mesh.node_to_dof[1, 1] == 0 and mesh.node_to_dof[6, 4] == mesh.n_dofs - 1
    with pytest.raises(ValueError):
        mesh.value_at(full, 1.0 + 1e-9, 0.5)


def test_interpolate_uses_node_coordinates(make_scenario: Callable[..., Any]) -> None:
    scn = make_scenario({"domain": {"lx": 2.0, "ly": 0.5}, "mesh": {"nx": 4, "ny": 5},
                         "pde": {"initial": "x*(lx - x)*y*(ly - y)"}})
    disc = Discretization(scn)
    X, Y = np.meshgrid(np.linspace(0, 2, 5), np.linspace(0, 0.5, 6), indexing="ij")
    assert_allclose(disc.mesh.to_full(disc.u0), X * (2 - X) * Y * (0.5 - Y), atol=1e-15)


def test_operator_is_sparse_with_nine_point_stencil(make_scenario: Callable[..., Any]) -> None:
    disc = Discretization(make_scenario({"mesh": {"nx": 6, "ny": 6}}))
    assert sp.issparse(disc.A)
    # bilinear elements couple a node with its 8 neighbours: at most 9 nonzeros per row
    assert np.count_nonzero(disc.A.toarray(), axis=1).max() == 9


def test_batched_l2_norms_equal_the_mass_matrix_norms(rng: np.random.Generator) -> None:
    from hazard_core.galerkin import Discretization
    from hazard_core.scenario import load_scenario

    disc = Discretization(load_scenario("paper"))
    vs = [rng.standard_normal(disc.n) for _ in range(3)]
    np.testing.assert_allclose(disc.l2_norms(*vs), [disc.l2_norm(v) for v in vs], rtol=1e-12)


def test_kronecker_mass_product_equals_the_sparse_one(rng: np.random.Generator) -> None:
    from hazard_core.galerkin import Discretization
    from hazard_core.scenario import load_scenario

    disc = Discretization(load_scenario("paper"))
    v = rng.standard_normal(disc.n)
    np.testing.assert_allclose(disc.mass_matvec(v), disc.M @ v, rtol=1e-12, atol=1e-15)


def test_mass_products_agree_on_a_large_mesh(rng: np.random.Generator) -> None:
    # above DENSE_MASS_MAX the sparse path is taken; both paths must give the same numbers
    from hazard_core.galerkin import DENSE_MASS_MAX, Discretization
    from hazard_core.scenario import load_scenario

    n = DENSE_MASS_MAX + 10
    disc = Discretization(load_scenario("paper").with_overrides({"mesh.nx": n, "mesh.ny": n}))
    v = rng.standard_normal(disc.n)
    np.testing.assert_allclose(disc.mass_matvec(v), disc.M @ v, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(disc.l2_norms(v, 2 * v), [disc.l2_norm(v), 2 * disc.l2_norm(v)],
                               rtol=1e-12)
