"""Galerkin discretization with tensor-product linear splines (bilinear elements).

Conventions (used everywhere, and by the field messages):

* nodes ``(i, j)`` at ``(x_i, y_j) = (i hx, j hy)``, ``i = 0..nx``, ``j = 0..ny``; a *full* nodal
  array has shape ``(nx + 1, ny + 1)`` indexed ``[i, j]`` and holds zeros on Dirichlet sides;
* the unknowns (*dofs*) are the nodes not on a Dirichlet side. Dirichlet sides remove whole rows
  or columns of nodes, so the free set is a tensor product ``free_x x free_y`` and dof
  ``a * len(free_y) + b`` is node ``(free_x[a], free_y[b])``: every 2D matrix of a separable
  problem is a sum of Kronecker products of 1D matrices;
* a point on an interior element edge belongs to the element on its right / above (half-open
  cells), the last row / column of elements is closed. The gradient of a bilinear field jumps
  across element edges, so this rule decides which side's gradient a sensor on an edge sees.

The semi-discrete model is ``M u' = -A u + g(t)`` (:class:`Discretization`).

Stabilization (``mesh.stabilization``)
--------------------------------------
``none`` is the paper's plain Galerkin. At the paper's cell Peclet numbers (12-30) it
oscillates: its true field is negative on 7 % of the nodes at t = 1 s (min -1.22, max 4.78,
where a diffusion-free characteristics solution peaks at 1.70). ``supg`` is the consistent
streamline-upwind Petrov-Galerkin method (Brooks & Hughes 1982): every term of the PDE (time
derivative, advection, reaction, diffusion, source) is tested with phi_i + tau_e b . grad phi_i,
b = -(ax, ay) the transport velocity (the PDE has + ax u_x + ay u_y on its right-hand side, so
material moves with -(ax, ay)). What each choice is, and why:

* tau_e = h / (2 |b|) (coth Pe - 1/Pe), Pe = |b| h / (2 D_b) (:func:`supg_tau`), from the
  coefficients at the element's centre: the standard steady formula, nodally exact in 1D. The
  time-step form (1/tau^2 = (2/dt)^2 + (2|b|/h)^2 + 9 (4 D/h^2)^2) was not taken: it would make
  the semi-discrete model M u' = -A u + g depend on dt, and refining dt would turn it back
  into plain Galerkin (tau -> dt/2 -> 0). At the paper's dt = 0.01 s the two differ by 20 %
  (tau 3.9e-3 vs 3.1e-3 s): at t = 1 s max u 1.64 vs 1.89, both without negative nodes.
* h is the streamline length, the chord of the hx x hy element through its centre along b
  (:func:`streamline_length`); D_b is the diffusion along b, (bx^2 Dx + by^2 Dy) / |b|^2.
* Diffusion in the residual: inside a bilinear element u_xx = u_yy = 0, and the diffusion is
  diagonal (no mixed u_xy term), so -div(D grad u) leaves only -(Dx_x u_x + Dy_y u_y), the
  coefficients' derivatives. That term is kept (derivatives by central differences), so the
  method stays consistent for variable diffusion.
* Robin sides and their loads stay Galerkin (SUPG acts on element interiors).
* SUPG removes the wiggles that unresolved layers spread (the paper's outflow layers are
  ~D/|b| = 0.002 m thick on a 0.048 m mesh), but it is not a monotone scheme: a resolved
  Gaussian pulse (sigma = 2.5 h, cell Peclet 10) translated by BDF2 undershoots to -3 % of its
  peak with SUPG against -1.4 % with plain Galerkin, whose consistent mass is very accurate
  for resolved transport.
* M becomes non-symmetric (its SUPG part is skew where tau is constant and the dofs vanish
  on the boundary, since int b . grad(phi_i phi_j) = 0 there; so its symmetric part is the
  Galerkin mass up to tau's variation and Robin sides). A and the implicit matrices
  alpha M + beta A keep their 9-point pattern.
  The stepper's LU (banded or SuperLU) and its Sherman-Morrison / Woodbury update of the
  sensor injection assume no symmetry; :meth:`Discretization.mass_matvec` uses M's Kronecker
  factors only without stabilization.
* ``gram`` (the Galerkin mass int phi_i phi_j) stays the L2 inner product: every norm and every
  integral of a field uses it. The observer's output injection k q (y - q . u) stays the
  Galerkin point functional q on both sides (a designed gain, not a term of the PDE: it
  vanishes when the estimate is right, so the estimator stays consistent).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from hazard_core.arraytypes import FloatArray, IntArray
from hazard_core.expr import Expr
from hazard_core.scenario import Scenario

Coefficient = Callable[[FloatArray, FloatArray], FloatArray]
DENSE_MASS_MAX = 48  # M @ v by dense Kronecker factors up to this many free nodes per axis


def gauss_legendre(n: int) -> tuple[FloatArray, FloatArray]:
    """Gauss-Legendre points and weights on [0, 1] (exact for degree 2n - 1)."""
    g, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (g + 1.0), 0.5 * w


@dataclass(frozen=True)
class Stencil:
    """A linear functional on the dofs: ``value = weights @ u[dofs]``."""

    dofs: IntArray
    weights: FloatArray

    def apply(self, u: FloatArray) -> float:
        return float(self.weights @ u[self.dofs])


class TensorMesh:
    """A uniform nx x ny mesh of [0, lx] x [0, ly] with some sides Dirichlet."""

    def __init__(self, lx: float, ly: float, nx: int, ny: int,
                 dirichlet: frozenset[str] = frozenset(("left", "right", "bottom", "top"))) -> None:
        if nx < 2 or ny < 2:
            raise ValueError(f"mesh needs nx, ny >= 2 elements, got nx={nx}, ny={ny}")
        self.lx, self.ly, self.nx, self.ny = float(lx), float(ly), int(nx), int(ny)
        self.hx, self.hy = self.lx / nx, self.ly / ny
        self.x_nodes: FloatArray = np.linspace(0.0, self.lx, nx + 1)
        self.y_nodes: FloatArray = np.linspace(0.0, self.ly, ny + 1)
        self.dirichlet = dirichlet
        self.free_x: IntArray = np.arange(1 if "left" in dirichlet else 0,
                                          nx if "right" in dirichlet else nx + 1)
        self.free_y: IntArray = np.arange(1 if "bottom" in dirichlet else 0,
                                          ny if "top" in dirichlet else ny + 1)
        self.n_dofs = len(self.free_x) * len(self.free_y)
        node_to_dof = -np.ones((nx + 1, ny + 1), dtype=np.int64)
        node_to_dof[np.ix_(self.free_x, self.free_y)] = np.arange(self.n_dofs).reshape(
            len(self.free_x), len(self.free_y))
        self.node_to_dof: IntArray = node_to_dof
        self._fx0, self._fy0 = int(self.free_x[0]), int(self.free_y[0])
        self.full_shape = (nx + 1, ny + 1)
        self._free_block = (slice(self._fx0, self._fx0 + len(self.free_x)),
                            slice(self._fy0, self._fy0 + len(self.free_y)))
        self._dof_shape = (len(self.free_x), len(self.free_y))
        self._stencils: dict[tuple[float, float], Stencil] = {}
        self._dof_list: list[int] = node_to_dof.reshape(-1).tolist()

    # ----------------------------------------------------------------- full <-> dofs
    def to_full(self, u: FloatArray) -> FloatArray:
        """Dof vector (n_dofs,) -> full nodal array (nx+1, ny+1), zeros on Dirichlet sides."""
        full = np.zeros(self.full_shape)
        full[self._free_block] = u.reshape(self._dof_shape)
        return full

    def from_full(self, full: FloatArray) -> FloatArray:
        """Full nodal array -> dof vector (drops Dirichlet nodes)."""
        if full.shape != self.full_shape:
            raise ValueError(f"field has shape {full.shape}, mesh needs {self.full_shape}")
        return np.ascontiguousarray(full[self._free_block]).reshape(-1)

    def interpolate(self, f: Expr) -> FloatArray:
        """Nodal interpolant of an expression of (x, y), as a dof vector."""
        X, Y = np.meshgrid(self.x_nodes[self.free_x], self.y_nodes[self.free_y], indexing="ij")
        return f(x=X, y=Y, lx=self.lx, ly=self.ly).reshape(-1)

    # ----------------------------------------------------------------- point evaluation
    def locate(self, x: float, y: float) -> tuple[int, int, float, float]:
        """Element ``(ex, ey)`` holding the point and local coordinates ``(s, r)`` in [0, 1]."""
        if not (0.0 <= x <= self.lx and 0.0 <= y <= self.ly) or math.isnan(x + y):
            raise ValueError(f"point ({x}, {y}) is outside [0, {self.lx}] x [0, {self.ly}]")
        ex = min(int(x / self.hx), self.nx - 1)
        ey = min(int(y / self.hy), self.ny - 1)
        return ex, ey, x / self.hx - ex, y / self.hy - ey

    def _corners(self, ex: int, ey: int) -> tuple[int, int, int, int]:
        c = self.ny + 1
        n00 = ex * c + ey
        return n00, n00 + c, n00 + 1, n00 + c + 1  # (ex,ey) (ex+1,ey) (ex,ey+1) (ex+1,ey+1)

    def value_at(self, full: FloatArray, x: float, y: float) -> float:
        """Value of the bilinear field ``full`` at (x, y) (the Dirac sensor, eq. (4))."""
        ex, ey, s, r = self.locate(x, y)
        f = full.reshape(-1)
        a, b, c, d = self._corners(ex, ey)
        return float((1 - s) * (1 - r) * f[a] + s * (1 - r) * f[b]
                     + (1 - s) * r * f[c] + s * r * f[d])

    def gradient_at(self, full: FloatArray, x: float, y: float) -> tuple[float, float]:
        """Gradient (d/dx, d/dy) of the bilinear field ``full`` at (x, y), element rule above."""
        ex, ey, s, r = self.locate(x, y)
        f = full.reshape(-1)
        a, b, c, d = self._corners(ex, ey)
        gx = ((1 - r) * (f[b] - f[a]) + r * (f[d] - f[c])) / self.hx
        gy = ((1 - s) * (f[c] - f[a]) + s * (f[d] - f[b])) / self.hy
        return float(gx), float(gy)

    def smoothed_gradient_at(self, full: FloatArray, x: float, y: float) -> tuple[float, float]:
        """Recovered (continuous) gradient: nodal gradients by central differences (the mean of
        the adjacent elements' edge gradients; one-sided on the boundary), interpolated
        bilinearly. Removes the jump of the element gradient across edges."""
        ex, ey, s, r = self.locate(x, y)
        nx, ny, hx, hy = self.nx, self.ny, self.hx, self.hy
        # the 4 x 4 patch of nodes around the element as plain floats: a few us, where
        # np.gradient on the patch cost about 100 us a call (the paper's per-step guidance)
        i0, j0 = max(ex - 1, 0), max(ey - 1, 0)
        rows = full[i0:min(ex + 3, nx + 1), j0:min(ey + 3, ny + 1)].tolist()
        w00, w10, w01, w11 = (1 - s) * (1 - r), s * (1 - r), (1 - s) * r, s * r
        if ex >= 1 and ex + 2 <= nx and ey >= 1 and ey + 2 <= ny:
            # all four corners interior: node_gradient below written out (central
            # differences, the same operations), as the per-step guidance calls it every step
            r0, r1, r2, r3 = rows
            dx, dy = 2 * hx, 2 * hy
            return (w00 * ((r2[1] - r0[1]) / dx) + w10 * ((r3[1] - r1[1]) / dx)
                    + w01 * ((r2[2] - r0[2]) / dx) + w11 * ((r3[2] - r1[2]) / dx),
                    w00 * ((r1[2] - r1[0]) / dy) + w10 * ((r2[2] - r2[0]) / dy)
                    + w01 * ((r1[3] - r1[1]) / dy) + w11 * ((r2[3] - r2[1]) / dy))

        def node_gradient(i: int, j: int) -> tuple[float, float]:
            il, ih = max(i - 1, 0), min(i + 1, nx)
            jl, jh = max(j - 1, 0), min(j + 1, ny)
            gx = (rows[ih - i0][j - j0] - rows[il - i0][j - j0]) / ((ih - il) * hx)
            gy = (rows[i - i0][jh - j0] - rows[i - i0][jl - j0]) / ((jh - jl) * hy)
            return gx, gy

        g00, g10 = node_gradient(ex, ey), node_gradient(ex + 1, ey)
        g01, g11 = node_gradient(ex, ey + 1), node_gradient(ex + 1, ey + 1)
        return (w00 * g00[0] + w10 * g10[0] + w01 * g01[0] + w11 * g11[0],
                w00 * g00[1] + w10 * g10[1] + w01 * g01[1] + w11 * g11[1])

    def point_stencil(self, x: float, y: float) -> Stencil:
        """Dirac functional u -> u(x, y) on the dofs (Dirichlet corners drop out).

        Memoized on the point: the plant's reading and the observer's injection of a step use
        the same pose.
        """
        key = (x, y)
        hit = self._stencils.get(key)
        if hit is not None:
            return hit
        st = self._point_stencil(x, y)
        if len(self._stencils) >= 64:
            self._stencils.pop(next(iter(self._stencils)))
        self._stencils[key] = st
        return st

    def _point_stencil(self, x: float, y: float) -> Stencil:
        ex, ey, s, r = self.locate(x, y)
        weights = ((1 - s) * (1 - r), s * (1 - r), (1 - s) * r, s * r)
        dof_of = self._dof_list
        c = self.ny + 1
        n00 = ex * c + ey  # the corners as in _corners
        d = (dof_of[n00], dof_of[n00 + c], dof_of[n00 + 1], dof_of[n00 + c + 1])
        if min(d) >= 0 and 0.0 not in weights:  # an interior element, off its edges
            return Stencil(np.array(d, dtype=np.int64), np.array(weights, dtype=np.float64))
        pairs = [(dof_of[n], w) for n, w in zip(self._corners(ex, ey), weights, strict=True)
                 if dof_of[n] >= 0 and w != 0.0]  # 4 entries: plain Python is cheapest
        return Stencil(np.array([d for d, _ in pairs], dtype=np.int64),
                       np.array([w for _, w in pairs], dtype=np.float64))

    def gaussian_stencil(self, x: float, y: float, sigma: float, quadrature: int) -> Stencil:
        """Kernel functional u -> integral of G_sigma(. - (x, y)) u over the domain (eq. (3)).

        G is the unit-mass 2D Gaussian of standard deviation ``sigma`` (m), truncated at 4 sigma
        and by the domain (a kernel near a wall loses the mass outside it). Integrated by Gauss
        quadrature on the part of each element the support covers.
        """
        self.locate(x, y)
        rad = 4.0 * sigma
        ex0, ex1 = max(int((x - rad) / self.hx), 0), min(int((x + rad) / self.hx), self.nx - 1)
        ey0, ey1 = max(int((y - rad) / self.hy), 0), min(int((y + rad) / self.hy), self.ny - 1)
        g, wq = gauss_legendre(max(quadrature, 20))  # ~3 points per sigma over +-4 sigma
        exs = np.arange(ex0, ex1 + 1)
        eys = np.arange(ey0, ey1 + 1)

        def axis(es: IntArray, h: float, c: float) -> FloatArray:
            # integrate over each element's overlap with [c - rad, c + rad] only, so the
            # quadrature resolves the kernel whatever sigma / h is
            a = np.maximum(es * h, c - rad)
            b = np.minimum((es + 1) * h, c + rad)
            q = a[:, None] + (b - a)[:, None] * g[None, :]  # (E, q)
            k = np.exp(-0.5 * ((q - c) / sigma) ** 2) / (math.sqrt(2 * math.pi) * sigma)
            s_loc = q / h - es[:, None]
            w = wq[None, :] * (b - a)[:, None]
            return np.stack([np.sum(k * (1 - s_loc) * w, axis=1),
                             np.sum(k * s_loc * w, axis=1)], axis=1)  # (E, 2)

        ix = axis(exs, self.hx, x)
        iy = axis(eys, self.hy, y)
        # scatter to 1D node integrals, then the 2D tensor product
        px = np.zeros(self.nx + 1)
        np.add.at(px, exs, ix[:, 0])
        np.add.at(px, exs + 1, ix[:, 1])
        py = np.zeros(self.ny + 1)
        np.add.at(py, eys, iy[:, 0])
        np.add.at(py, eys + 1, iy[:, 1])
        W = np.outer(px, py)
        dofs = self.node_to_dof
        mask = (dofs >= 0) & (W > 0.0)
        return Stencil(dofs[mask], W[mask])

    def l2_norm(self, u: FloatArray, M: sp.spmatrix) -> float:
        return math.sqrt(max(float(u @ (M @ u)), 0.0))


# --------------------------------------------------------------------------- 1D assembly


def _assemble_1d(nodes: FloatArray, coef: Coefficient | None, kind: str, nq: int,
                 y_fixed: float = 0.0) -> sp.csr_matrix:
    """1D matrices on the full node set: ``mass`` (int c N_i N_j), ``stiff`` (int c N_i' N_j'),
    ``conv`` (int c N_i N_j'). ``coef`` is evaluated at (x_q, y_fixed)."""
    n_el = len(nodes) - 1
    h = nodes[1] - nodes[0]
    g, w = gauss_legendre(nq)
    xq = nodes[:-1, None] + g[None, :] * h  # (E, q)
    c = np.ones_like(xq) if coef is None else coef(xq, np.full_like(xq, y_fixed))
    N = np.stack([1.0 - g, g])  # (2, q)
    D = np.array([-1.0, 1.0])[:, None] / h * np.ones_like(g)[None, :]
    if kind == "mass":
        loc = np.einsum("eq,aq,bq,q->eab", c, N, N, w) * h
    elif kind == "stiff":
        loc = np.einsum("eq,aq,bq,q->eab", c, D, D, w) * h
    elif kind == "conv":
        loc = np.einsum("eq,aq,bq,q->eab", c, N, D, w) * h
    else:
        raise ValueError(kind)
    e = np.arange(n_el)
    rows = (e[:, None, None] + np.array([0, 1])[None, :, None]) * np.ones((1, 1, 2), dtype=int)
    cols = (e[:, None, None] + np.array([0, 1])[None, None, :]) * np.ones((1, 2, 1), dtype=int)
    return sp.csr_matrix((loc.ravel(), (rows.ravel(), cols.ravel())), shape=(n_el + 1, n_el + 1))


def _load_1d(nodes: FloatArray, coef: Coefficient, nq: int) -> FloatArray:
    n_el = len(nodes) - 1
    h = nodes[1] - nodes[0]
    g, w = gauss_legendre(nq)
    xq = nodes[:-1, None] + g[None, :] * h
    c = coef(xq, xq)
    N = np.stack([1.0 - g, g])
    loc = np.einsum("eq,aq,q->ea", c, N, w) * h
    out = np.zeros(n_el + 1)
    np.add.at(out, np.arange(n_el), loc[:, 0])
    np.add.at(out, np.arange(n_el) + 1, loc[:, 1])
    return out


# --------------------------------------------------------------------------- 2D assembly


@dataclass(frozen=True)
class _ElementQuadrature:
    """Tensor Gauss quadrature with nq x nq points on every element, elements ``e`` in the
    order ``ex * ny + ey``: points ``X``, ``Y`` (E, nq, nq) in m; weights ``W`` (1, nq, nq)
    times hx hy (m^2); the 1D reference shape values ``N`` (2, nq) and slopes ``D`` (2, nq)
    (per unit reference length: divide by h); ``nodes`` (E, 2, 2), the full-grid node of
    local basis function (a, b) = N[a](x) N[b](y)."""

    ex: IntArray
    ey: IntArray
    X: FloatArray
    Y: FloatArray
    W: FloatArray
    N: FloatArray
    D: FloatArray
    nodes: IntArray


def _element_quadrature(mesh: TensorMesh, nq: int) -> _ElementQuadrature:
    g, w = gauss_legendre(nq)
    N = np.stack([1.0 - g, g])
    D = np.array([-1.0, 1.0])[:, None] * np.ones_like(g)[None, :]
    exg, eyg = np.meshgrid(np.arange(mesh.nx), np.arange(mesh.ny), indexing="ij")
    ex, ey = exg.reshape(-1), eyg.reshape(-1)
    X = (ex[:, None, None] + g[None, :, None]) * mesh.hx + 0 * g[None, None, :]
    Y = (ey[:, None, None] + g[None, None, :]) * mesh.hy + 0 * g[None, :, None]
    W = np.outer(w, w)[None] * mesh.hx * mesh.hy
    c = mesh.ny + 1
    local = np.array([[0, 1], [c, c + 1]])  # node offset of local (a, b)
    nodes = (ex * c + ey)[:, None, None] + local[None]  # (E, 2, 2)
    return _ElementQuadrature(ex, ey, X, Y, W, N, D, nodes)


def _dof_matrix_builder(mesh: TensorMesh, q: _ElementQuadrature
                        ) -> Callable[[FloatArray], sp.csr_matrix]:
    """Scatter of element matrices [e, a, b, c, d] (E, 2, 2, 2, 2), or (E, 4, 4) with local
    index 2a + b (row: test function (a, b), column: trial function (c, d)), into a dof
    matrix; Dirichlet nodes drop out."""
    n_el = len(q.ex)
    dof = mesh.node_to_dof.reshape(-1)[q.nodes].reshape(n_el, 4)
    rows = np.repeat(dof[:, :, None], 4, axis=2)
    cols = np.repeat(dof[:, None, :], 4, axis=1)
    keep = (rows >= 0) & (cols >= 0)
    n = mesh.n_dofs

    def build(loc: FloatArray) -> sp.csr_matrix:
        vals = loc.reshape(n_el, 4, 4)
        return sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(n, n))

    return build


def _dof_vector(mesh: TensorMesh, q: _ElementQuadrature, loc: FloatArray) -> FloatArray:
    """Scatter of element vectors (E, 2, 2) = [e, a, b] into a dof vector."""
    full = np.zeros((mesh.nx + 1) * (mesh.ny + 1))
    np.add.at(full, q.nodes.ravel(), loc.ravel())
    return mesh.from_full(full.reshape(mesh.full_shape))


def assemble_2d_general(mesh: TensorMesh, *, diffusion_x: Coefficient, diffusion_y: Coefficient,
                        advection_x: Coefficient, advection_y: Coefficient,
                        reaction: Coefficient, nq: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Mass ``M`` and operator ``A`` (volume terms only) by 2D Gauss quadrature on every
    element, for coefficients of (x, y) that need not be separable. Returns dof matrices."""
    q = _element_quadrature(mesh, nq)
    N, D, X, Y, W = q.N, q.D, q.X, q.Y, q.W
    dx, dy = diffusion_x(X, Y) * W, diffusion_y(X, Y) * W
    ax, ay, rr = advection_x(X, Y) * W, advection_y(X, Y) * W, reaction(X, Y) * W
    one = W * np.ones_like(X)
    # local basis (a, b) -> value N[a](gx) N[b](gy); derivatives with 1/h.
    Dx, Dy = D / mesh.hx, D / mesh.hy
    mass = np.einsum("eij,ai,bj,ci,dj->eabcd", one, N, N, N, N)
    stiff = (np.einsum("eij,ai,bj,ci,dj->eabcd", dx, Dx, N, Dx, N)
             + np.einsum("eij,ai,bj,ci,dj->eabcd", dy, N, Dy, N, Dy))
    adv = (np.einsum("eij,ai,bj,ci,dj->eabcd", ax, N, N, Dx, N)
           + np.einsum("eij,ai,bj,ci,dj->eabcd", ay, N, N, N, Dy))
    react = np.einsum("eij,ai,bj,ci,dj->eabcd", rr, N, N, N, N)
    build = _dof_matrix_builder(mesh, q)
    M = build(mass)
    A = build(stiff) - build(adv) + build(react)
    return M, A


def streamline_length(hx: float, hy: float, bx: FloatArray, by: FloatArray) -> FloatArray:
    """Length (m) of the chord of an hx x hy rectangle through its centre along the direction
    of (bx, by): min(hx / |cos theta|, hy / |sin theta|). It equals Tezduyar's element length
    2 |b| / sum_a |b . grad N_a| for bilinear elements at the centre. hx where b = 0."""
    speed = np.hypot(bx, by)
    safe = np.where(speed > 0.0, speed, 1.0)
    inv = np.maximum(np.abs(bx) / (hx * safe), np.abs(by) / (hy * safe))  # 1 / length
    out: FloatArray = np.where(speed > 0.0, 1.0 / np.where(inv > 0.0, inv, 1.0), hx)
    return out


def upwind_function(peclet: FloatArray) -> FloatArray:
    """xi(Pe) = coth(Pe) - 1/Pe for Pe >= 0: the optimal upwind fraction of 1D linear
    elements (nodally exact for steady constant-coefficient advection-diffusion with a
    constant source), 0 at Pe = 0 and -> 1 as Pe -> infinity. Below Pe = 0.05, where the
    closed form cancels, its Taylor series Pe/3 - Pe^3/45 + 2 Pe^5/945 - Pe^7/4725 (truncation
    < 1e-15 relative there); relative error < 1e-12 everywhere."""
    pe = np.asarray(peclet, dtype=np.float64)
    small = pe < 0.05
    big = np.where(small, 1.0, pe)
    p2 = pe * pe
    series = pe * (1.0 / 3.0 - p2 * (1.0 / 45.0 - p2 * (2.0 / 945.0 - p2 / 4725.0)))
    out: FloatArray = np.where(small, series, 1.0 / np.tanh(big) - 1.0 / big)
    return out


def supg_tau(hx: float, hy: float, bx: FloatArray, by: FloatArray, diffusion_x: FloatArray,
             diffusion_y: FloatArray) -> FloatArray:
    """The SUPG parameter (s) of an element from its centre values.

    tau = h / (2 |b|) xi(Pe),  Pe = |b| h / (2 D_b),  with b (m/s) the transport velocity,
    h = :func:`streamline_length`, D_b = (bx^2 Dx + by^2 Dy) / |b|^2 (m^2/s) the diffusion
    along the streamline and xi = :func:`upwind_function`. tau -> h / (2 |b|) where advection
    dominates and -> h^2 / (12 D_b) where diffusion does; 0 where b = 0.
    """
    speed = np.hypot(bx, by)
    moving = speed > 0.0
    safe = np.where(moving, speed, 1.0)
    h = streamline_length(hx, hy, bx, by)
    d_b = np.where(moving, (bx**2 * diffusion_x + by**2 * diffusion_y) / safe**2, 1.0)
    pe = safe * h / (2.0 * d_b)
    out: FloatArray = np.where(moving, h / (2.0 * safe) * upwind_function(pe), 0.0)
    return out


@dataclass(frozen=True)
class SupgTerms:
    """The streamline-upwind Petrov-Galerkin additions to ``M``, ``A`` and ``F``.

    With b = -(ax, ay) the transport velocity of the PDE (u_t + b . grad u = div(D grad u)
    - r u + s) and tau_e the element's :func:`supg_tau`, each test function phi_i gains
    tau_e b . grad phi_i on element e, applied to the whole strong residual
    R(u) = u_t + (b - div D) . grad u + r u - s, where div D = (d Dx/dx, d Dy/dy): for
    bilinear u, u_xx = u_yy = 0 inside an element, so the diffusion term leaves only its
    coefficients' derivatives (the diffusion is diagonal: there is no mixed u_xy term)::

        mass[i, j]     = sum_e int_e tau_e (b . grad phi_i) phi_j
        operator[i, j] = sum_e int_e tau_e (b . grad phi_i) ((b - div D) . grad phi_j + r phi_j)
        source[i]      = sum_e int_e tau_e (b . grad phi_i) b_src

    ``tau`` (E,) holds tau_e (s) per element, elements ordered ``ex * ny + ey``.
    """

    mass: sp.csr_matrix
    operator: sp.csr_matrix
    source: FloatArray
    tau: FloatArray


def assemble_supg(mesh: TensorMesh, *, diffusion_x: Coefficient, diffusion_y: Coefficient,
                  diffusion_x_dx: Coefficient, diffusion_y_dy: Coefficient,
                  advection_x: Coefficient, advection_y: Coefficient, reaction: Coefficient,
                  source: Coefficient, nq: int) -> SupgTerms:
    """:class:`SupgTerms` by nq x nq Gauss quadrature on every element (any coefficients).

    ``diffusion_x_dx`` and ``diffusion_y_dy`` are d Dx/dx and d Dy/dy (m/s); ``advection_*``
    are the PDE's ax, ay (m/s; b = -(ax, ay)); ``source`` is b_src(x, y) (u/s without f(t)).
    tau_e comes from the coefficients at the element's centre.
    """
    q = _element_quadrature(mesh, nq)
    X, Y, N, D = q.X, q.Y, q.N, q.D
    xc = ((q.ex + 0.5) * mesh.hx).astype(np.float64)
    yc = ((q.ey + 0.5) * mesh.hy).astype(np.float64)
    tau = supg_tau(mesh.hx, mesh.hy, -advection_x(xc, yc), -advection_y(xc, yc),
                   diffusion_x(xc, yc), diffusion_y(xc, yc))
    tw = tau[:, None, None] * q.W  # (E, nq, nq)
    bx, by = -advection_x(X, Y), -advection_y(X, Y)
    # reference basis (4 = 2a + b, nq, nq): values and physical gradients
    phi = np.einsum("ai,bj->abij", N, N).reshape(4, *X.shape[1:])
    gx = np.einsum("ai,bj->abij", D / mesh.hx, N).reshape(phi.shape)
    gy = np.einsum("ai,bj->abij", N, D / mesh.hy).reshape(phi.shape)
    stream = bx[:, None] * gx[None] + by[:, None] * gy[None]  # b . grad phi_a, (E, 4, nq, nq)
    wx, wy = bx - diffusion_x_dx(X, Y), by - diffusion_y_dy(X, Y)
    residual = (wx[:, None] * gx[None] + wy[:, None] * gy[None]
                + reaction(X, Y)[:, None] * phi[None])  # R(phi_c) without u_t, (E, 4, nq, nq)
    mass = np.einsum("eij,eaij,cij->eac", tw, stream, phi)
    operator = np.einsum("eij,eaij,ecij->eac", tw, stream, residual)
    load = np.einsum("eij,eaij,eij->ea", tw, stream, source(X, Y))
    build = _dof_matrix_builder(mesh, q)
    return SupgTerms(build(mass), build(operator),
                     _dof_vector(mesh, q, load.reshape(-1, 2, 2)), tau)


def load_2d(mesh: TensorMesh, coef: Coefficient, nq: int) -> FloatArray:
    """Load vector ``int b(x, y) phi_i`` by 2D Gauss quadrature, on the dofs."""
    q = _element_quadrature(mesh, nq)
    loc = np.einsum("eij,ai,bj->eab", coef(q.X, q.Y) * q.W, q.N, q.N)
    return _dof_vector(mesh, q, loc)


# --------------------------------------------------------------------------- the model


def _coef(e: Expr, lx: float, ly: float) -> Coefficient:
    def f(x: FloatArray, y: FloatArray) -> FloatArray:
        return e(x=x, y=y, lx=lx, ly=ly)
    return f


def _derivative(e: Expr, var: str, lx: float, ly: float) -> Coefficient:
    """d e / d var (var ``x`` or ``y``) by central differences with the step 6e-6 lx (or ly),
    about the cube root of the machine epsilon: error ~1e-10 relative for smooth coefficients
    (the expressions have no symbolic derivative). Exactly 0 when ``e`` does not use ``var``."""
    if var not in e.variables:
        def zero(x: FloatArray, _y: FloatArray) -> FloatArray:
            return np.zeros_like(x)
        return zero
    step = 6e-6 * (lx if var == "x" else ly)
    sx, sy = (step, 0.0) if var == "x" else (0.0, step)

    def d(x: FloatArray, y: FloatArray) -> FloatArray:
        out: FloatArray = (e(x=x + sx, y=y + sy, lx=lx, ly=ly)
                           - e(x=x - sx, y=y - sy, lx=lx, ly=ly)) / (2.0 * step)
        return out
    return d


@dataclass(frozen=True)
class BoundaryLoad:
    """``vector * f(t)``: a Robin side's contribution to g(t)."""

    vector: npt.NDArray[np.floating[Any]]
    signal: Expr


class Discretization:
    """The Galerkin model ``M u' = -A u + g(t)`` of a scenario's PDE (eq. (1) / Section VI).

    ``M`` is the mass matrix, ``A`` collects diffusion, advection, reaction and Robin terms,
    ``g(t) = f(t) F + sum_sides f_side(t) F_side``. ``separable`` tells whether the Galerkin
    volume terms were assembled as Kronecker products of 1D matrices (coefficients
    ``diffusion_x(x)``, ``diffusion_y(y)`` and constant advection and reaction) or by 2D
    quadrature.

    ``mesh.stabilization`` (``stabilization``): ``none`` is the paper's plain Galerkin.
    ``supg`` (streamline-upwind Petrov-Galerkin) adds :class:`SupgTerms` to ``M``, ``A`` and
    ``F``: every term of the PDE is tested with phi_i + tau b . grad phi_i, so the exact
    solution still satisfies the discrete equations (consistent). ``M`` is then the
    Petrov-Galerkin mass, not symmetric. ``gram`` is always the Galerkin mass
    int phi_i phi_j, the L2(Omega) inner product of two fields: the norms use it (without
    stabilization it is the same object as ``M``). Robin sides' terms and g's Robin loads stay
    Galerkin (SUPG perturbs element interiors only).
    """

    def __init__(self, scenario: Scenario, *, force_general: bool = False) -> None:
        self.scenario = scenario
        dom, msh, pde = scenario.domain, scenario.mesh, scenario.pde
        lx, ly = dom.lx, dom.ly
        dirichlet = frozenset(s for s, b in scenario.boundary.items() if b.kind == "dirichlet")
        mesh = TensorMesh(lx, ly, msh.nx, msh.ny, dirichlet)
        self.mesh = mesh
        nq = msh.quadrature
        fx, fy = mesh.free_x, mesh.free_y

        def restrict(m: sp.csr_matrix, idx: IntArray) -> sp.csr_matrix:
            return m[idx][:, idx].tocsr()

        Mx = restrict(_assemble_1d(mesh.x_nodes, None, "mass", nq), fx)
        My = restrict(_assemble_1d(mesh.y_nodes, None, "mass", nq), fy)
        self.separable = (not force_general and pde.diffusion_x.variables <= {"x"}
                          and pde.diffusion_y.variables <= {"y"}
                          and pde.advection_x.is_constant and pde.advection_y.is_constant
                          and pde.reaction.is_constant)
        if self.separable:
            Kx = restrict(_assemble_1d(mesh.x_nodes, _coef(pde.diffusion_x, lx, ly), "stiff", nq),
                          fx)
            Ky = restrict(_assemble_1d(mesh.y_nodes, lambda y, _x: pde.diffusion_y(
                x=_x, y=y, lx=lx, ly=ly), "stiff", nq), fy)
            Cx = restrict(_assemble_1d(mesh.x_nodes, None, "conv", nq), fx)
            Cy = restrict(_assemble_1d(mesh.y_nodes, None, "conv", nq), fy)
            ax, ay = pde.advection_x.scalar(), pde.advection_y.scalar()
            r = pde.reaction.scalar()
            M = sp.kron(Mx, My, format="csr")
            A = (sp.kron(Kx, My) + sp.kron(Mx, Ky) - ax * sp.kron(Cx, My)
                 - ay * sp.kron(Mx, Cy) + r * M)
        else:
            M, A = assemble_2d_general(
                mesh, diffusion_x=_coef(pde.diffusion_x, lx, ly),
                diffusion_y=_coef(pde.diffusion_y, lx, ly),
                advection_x=_coef(pde.advection_x, lx, ly),
                advection_y=_coef(pde.advection_y, lx, ly),
                reaction=_coef(pde.reaction, lx, ly), nq=nq)
        loads: list[BoundaryLoad] = []
        ix = np.zeros(len(fx))
        iy = np.zeros(len(fy))
        for side, spec in scenario.boundary.items():
            if spec.kind != "robin":
                continue
            if side in ("top", "bottom"):
                yb = ly if side == "top" else 0.0
                dn = pde.diffusion_y

                def wc(x: FloatArray, _y: FloatArray, c: Expr = spec.c, yb: float = yb,
                       dn: Expr = dn) -> FloatArray:
                    return dn(x=x, y=yb, lx=lx, ly=ly) * c(x=x, lx=lx, ly=ly)

                def wb(x: FloatArray, _y: FloatArray, b: Expr = spec.b, yb: float = yb,
                       dn: Expr = dn) -> FloatArray:
                    return dn(x=x, y=yb, lx=lx, ly=ly) * b(x=x, lx=lx, ly=ly)

                R1 = restrict(_assemble_1d(mesh.x_nodes, wc, "mass", nq), fx)
                e = iy.copy()
                e[-1 if side == "top" else 0] = 1.0
                A = A - sp.kron(R1, sp.csr_matrix(np.outer(e, e)))
                loads.append(BoundaryLoad(np.kron(_load_1d(mesh.x_nodes, wb, nq)[fx], e),
                                          spec.f))
            else:
                xb = lx if side == "right" else 0.0
                dn = pde.diffusion_x

                def wc2(y: FloatArray, _x: FloatArray, c: Expr = spec.c, xb: float = xb,
                        dn: Expr = dn) -> FloatArray:
                    return dn(x=xb, y=y, lx=lx, ly=ly) * c(y=y, lx=lx, ly=ly)

                def wb2(y: FloatArray, _x: FloatArray, b: Expr = spec.b, xb: float = xb,
                        dn: Expr = dn) -> FloatArray:
                    return dn(x=xb, y=y, lx=lx, ly=ly) * b(y=y, lx=lx, ly=ly)

                R1 = restrict(_assemble_1d(mesh.y_nodes, wc2, "mass", nq), fy)
                e = ix.copy()
                e[-1 if side == "right" else 0] = 1.0
                A = A - sp.kron(sp.csr_matrix(np.outer(e, e)), R1)
                loads.append(BoundaryLoad(np.kron(e, _load_1d(mesh.y_nodes, wb2, nq)[fy]),
                                          spec.f))
        self.stabilization = msh.stabilization
        supg: SupgTerms | None = None
        if self.stabilization == "supg":
            supg = assemble_supg(
                mesh, diffusion_x=_coef(pde.diffusion_x, lx, ly),
                diffusion_y=_coef(pde.diffusion_y, lx, ly),
                diffusion_x_dx=_derivative(pde.diffusion_x, "x", lx, ly),
                diffusion_y_dy=_derivative(pde.diffusion_y, "y", lx, ly),
                advection_x=_coef(pde.advection_x, lx, ly),
                advection_y=_coef(pde.advection_y, lx, ly),
                reaction=_coef(pde.reaction, lx, ly), source=_coef(pde.source_b, lx, ly), nq=nq)
            A = A + supg.operator
        elif self.stabilization != "none":
            raise ValueError(f"mesh.stabilization {self.stabilization!r}: allowed none, supg")
        self.tau: FloatArray | None = None if supg is None else supg.tau
        """SUPG parameter (s) per element (order ``ex * ny + ey``), None without SUPG."""
        self.gram: sp.csr_matrix = sp.csr_matrix(M)
        # gram = Mx (x) My always (no coefficient): norms use the small dense factors
        self._Mx, self._My = Mx.toarray(), My.toarray()
        self._shape = (len(fx), len(fy))
        self._dense_mass = max(self._shape) <= DENSE_MASS_MAX
        self.A: sp.csr_matrix = sp.csr_matrix(A)
        self.gram.sum_duplicates()
        self.A.sum_duplicates()
        self.gram.eliminate_zeros()
        self.A.eliminate_zeros()
        self.M: sp.csr_matrix = self.gram
        # M @ v by the Kronecker factors only where M is the Galerkin mass
        self._kron_mass = self._dense_mass and supg is None
        if supg is not None:
            self.M = sp.csr_matrix(self.gram + supg.mass)
            self.M.sum_duplicates()
            self.M.eliminate_zeros()
        self.F: FloatArray = load_2d(mesh, _coef(pde.source_b, lx, ly), nq)
        if supg is not None:
            self.F = self.F + supg.source
        self.source_f = pde.source_f
        self.boundary_loads = tuple(loads)
        self.u0: FloatArray = mesh.interpolate(pde.initial)
        self.n = mesh.n_dofs

    def load(self, t: float, *, source: bool = True) -> FloatArray:
        """g(t): the source (unless ``source`` is False) and the Robin sides' data at t (s)."""
        lx, ly = self.mesh.lx, self.mesh.ly
        g = (self.source_f.scalar(t=t, lx=lx, ly=ly) * self.F if source
             else np.zeros(self.n))
        for bl in self.boundary_loads:
            g = g + bl.signal.scalar(t=t, lx=lx, ly=ly) * bl.vector
        return g

    def l2_norm(self, u: FloatArray) -> float:
        """||u||_L2(Omega) of a dof vector, with the Galerkin mass ``gram``."""
        return self.mesh.l2_norm(u, self.gram)

    def mass_matvec(self, v: FloatArray) -> FloatArray:
        """M @ v (the matrix of u', Petrov-Galerkin under SUPG). On small meshes without
        stabilization by M's Kronecker factors, vec(Mx V My): two small dense products cost
        less than scipy's sparse dispatch; otherwise the sparse product."""
        if not self._kron_mass:
            out: FloatArray = self.M @ v
            return out
        # np.dot: the same BLAS dgemm calls as ``@`` (the same bits), ~0.2 us less dispatch each
        out = np.dot(np.dot(self._Mx, v.reshape(self._shape)), self._My).reshape(-1)
        return out

    def l2_norms(self, *vectors: FloatArray) -> list[float]:
        """L2(Omega) norms of several dof vectors at once (u^T gram u each)."""
        V = np.stack(vectors)
        if self._dense_mass:
            U = V.reshape(len(vectors), *self._shape)
            sq = np.einsum("kab,kab->k", U, self._Mx @ U @ self._My)
        else:
            sq = np.einsum("kj,jk->k", V, self.gram @ V.T)
        return [math.sqrt(max(float(v), 0.0)) for v in sq]
