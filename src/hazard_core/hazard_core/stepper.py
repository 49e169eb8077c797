"""Implicit time stepping of ``M u' = -A u + g(t) - sum_s k_s q_s (q_s . u - y_s)``.

The last term is the observer's output injection (eq. (5) with the kernels of eq. (6)): one
rank-one term per sensor, whose vector ``q_s`` moves with the sensor. The constant part
``S = alpha M + beta A`` is factored once (sparse LU); each step solves with ``S`` once and adds
the moving low-rank term by the Woodbury identity, using columns of ``S^-1`` at the at most four
dofs under each Dirac sensor. Those columns come from a bounded cache and are solved for in one
batch when a sensor enters new elements, so no step does dense n x n work and nothing is
refactored.

Schemes (``TimeSpec.scheme``):

* ``bdf2`` (default): L-stable, second order; the first step is backward Euler.
* ``backward_euler``: L-stable, first order.
* ``crank_nicolson``: A-stable, second order, but not L-stable: a stiff mode (the injection
  makes eigenvalues ~1e4-8e4) is multiplied by about -1 each step and rings.

Every step checks that the new state's squared norm u . u is finite (one BLAS dot product,
0.3 us at 400 unknowns) and raises :class:`~hazard_core.errors.NonFiniteStateError` naming the
step at the first NaN, inf or entry beyond ~1e154 (where every L2 norm of it overflows), so a
scenario whose gains or signals overflow (``kappa_interior: 1e300``) stops with a clear error
instead of running on with NaN.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import blas, lapack

from hazard_core.arraytypes import FloatArray, IntArray
from hazard_core.errors import NonFiniteStateError
from hazard_core.galerkin import Stencil


@dataclass(frozen=True)
class Injection:
    """Output injection of one step: sensor functionals, gains (1/s) and readings."""

    stencils: Sequence[Stencil]
    gains: FloatArray
    readings: FloatArray

    @staticmethod
    def empty() -> Injection:
        return Injection((), np.zeros(0), np.zeros(0))

    def __len__(self) -> int:
        return len(self.stencils)

    def residual_force(self, u: FloatArray, n: int) -> FloatArray:
        """sum_s k_s q_s (y_s - q_s . u): the injection evaluated at a known state."""
        out = np.zeros(n)
        for st, k, y in zip(self.stencils, self.gains, self.readings, strict=True):
            out[st.dofs] += k * st.weights * (y - st.apply(u))
        return out


BANDED_MAX_BANDWIDTH = 32
"""Matrices whose half-bandwidth is at most this are factored as banded LU (LAPACK gbtrf):
for the paper's 20 x 20 unknowns (half-bandwidth 21) a banded solve takes about half the time
of SuperLU's, whose fixed cost dominates at that size; wider bands (100 x 100 meshes) go to
SuperLU with a minimum-degree ordering. The rule depends only on the matrix, so every process
of the node graph picks the same solver and gets the same bits."""


class Factorization:
    """LU of a fixed matrix (banded LAPACK or SuperLU) with a bounded LRU cache of its
    inverse's columns."""

    def __init__(self, S: sp.spmatrix, cache_bytes: int = 64 * 2**20) -> None:
        self.n = S.shape[0]
        coo = sp.coo_matrix(S)
        self.bandwidth = int(np.max(np.abs(coo.row - coo.col))) if coo.nnz else 0
        self.banded = self.bandwidth <= BANDED_MAX_BANDWIDTH
        if self.banded:
            kl = ku = self.bandwidth
            ab = np.zeros((2 * kl + ku + 1, self.n), order="F")
            ab[kl + ku + coo.row - coo.col, coo.col] = coo.data
            lub, piv, info = lapack.dgbtrf(ab, kl, ku)
            if info != 0:
                raise np.linalg.LinAlgError(f"banded LU failed (info {info})")
            self._band = (lub, piv, kl, ku)
        else:
            self.lu = spla.splu(sp.csc_matrix(S), permc_spec="MMD_AT_PLUS_A")
        self.capacity = max(16, cache_bytes // (8 * self.n))
        self._cols: OrderedDict[int, FloatArray] = OrderedDict()
        self.column_solves = 0

    def solve(self, b: FloatArray) -> FloatArray:
        """S^-1 b for b of shape (n,) or (n, k)."""
        if self.banded:
            lub, piv, kl, ku = self._band
            x, _info = lapack.dgbtrs(lub, kl, ku, b, piv)  # info != 0 only for bad args
            return np.asarray(x, dtype=np.float64)
        out: FloatArray = self.lu.solve(b)
        return out

    def columns(self, dofs: IntArray) -> FloatArray:
        """``S^-1 e_j`` for each j in ``dofs``, shape (n, len(dofs))."""
        missing = [int(j) for j in dict.fromkeys(dofs.tolist()) if j not in self._cols]
        if missing:
            E = np.zeros((self.n, len(missing)))
            E[missing, np.arange(len(missing))] = 1.0
            X = self.solve(E)
            self.column_solves += len(missing)
            for i, j in enumerate(missing):
                self._cols[j] = np.ascontiguousarray(X[:, i])
            while len(self._cols) > self.capacity:
                self._cols.popitem(last=False)
        out = np.empty((self.n, len(dofs)))
        for i, j in enumerate(dofs.tolist()):
            col = self._cols[j]
            self._cols.move_to_end(j)
            out[:, i] = col
        return out


class Integrator:
    """Advances one semi-discrete state by one step of ``dt`` (s).

    Usage: ``reset(u0, g0)``, then ``advance(g_next, injection)`` per step. The injection is
    implicit (evaluated at the new time), as the stiffness of the 63-delta kernel requires.
    """

    def __init__(self, M: sp.csr_matrix, A: sp.csr_matrix, dt: float, scheme: str,
                 mass_matvec: Callable[[FloatArray], FloatArray] | None = None, *,
                 label: str = "state") -> None:
        """``mass_matvec`` (optional) computes M @ v faster than the sparse product, e.g. by
        M's Kronecker factors (:meth:`Discretization.mass_matvec`). ``label`` names the state
        in a :class:`~hazard_core.errors.NonFiniteStateError` ("true field", "estimate")."""
        self.label = label
        if scheme not in ("bdf2", "backward_euler", "crank_nicolson"):
            raise ValueError(f"scheme {scheme!r}: allowed bdf2, backward_euler, crank_nicolson")
        self.M, self.A, self.dt, self.scheme = M, A, float(dt), scheme
        self._Mv: Callable[[FloatArray], FloatArray] = mass_matvec or M.dot
        self.n = M.shape[0]
        if scheme == "crank_nicolson":
            self._main = Factorization(M + 0.5 * dt * A)
            self._explicit = (M - 0.5 * dt * A).tocsr()
            self._beta = 0.5 * dt
        elif scheme == "bdf2":
            self._main = Factorization(1.5 * M + dt * A)
            self._beta = dt
        else:
            self._main = Factorization(M + dt * A)
            self._beta = dt
        self._start: Factorization | None = None
        self.u: FloatArray = np.zeros(self.n)
        self._u_prev: FloatArray | None = None
        self._g: FloatArray = np.zeros(self.n)
        self._inj: Injection = Injection.empty()
        self.steps = 0

    def reset(self, u0: FloatArray, g0: FloatArray, injection: Injection | None = None) -> None:
        self.u = np.array(u0, dtype=np.float64)
        self._u_prev = None
        self._g = g0
        self._inj = injection or Injection.empty()
        self.steps = 0

    @property
    def factorization(self) -> Factorization:
        return self._main

    def advance(self, g_next: FloatArray, injection: Injection | None = None) -> FloatArray:
        """One step to t + dt with load ``g_next`` = g(t + dt) and the new-time injection.

        Raises NonFiniteStateError (the state is left at the last finite step) if the new
        state has a NaN or inf."""
        inj = injection or Injection.empty()
        dt, Mv = self.dt, self._Mv
        if self.scheme == "crank_nicolson":
            fac = self._main
            r = self._explicit @ self.u + 0.5 * dt * (self._g + g_next)
            if len(self._inj):
                r += 0.5 * dt * self._inj.residual_force(self.u, self.n)
            beta = self._beta
        elif self.scheme == "bdf2" and self._u_prev is not None:
            fac = self._main
            r = Mv(2.0 * self.u - 0.5 * self._u_prev) + dt * g_next
            beta = dt
        elif self.scheme == "bdf2":
            if self._start is None:
                self._start = Factorization(self.M + dt * self.A, cache_bytes=2**20)
            fac = self._start
            r = Mv(self.u) + dt * g_next
            beta = dt
        else:
            fac = self._main
            r = Mv(self.u) + dt * g_next
            beta = dt
        u_new = self._solve(fac, r, beta, inj)
        if not math.isfinite(blas.ddot(u_new, u_new)):  # NaN, inf or |u| > 1e154 overflow
            # (BLAS ddot, 0.3 us at 400 unknowns: no numpy floating-point-error machinery)
            raise NonFiniteStateError(self.label, self.steps + 1, (self.steps + 1) * dt)
        self._u_prev, self.u = self.u, u_new
        self._g, self._inj = g_next, inj
        self.steps += 1
        return u_new

    def _solve(self, fac: Factorization, r: FloatArray, beta: float, inj: Injection) -> FloatArray:
        """(S + beta Q K Q^T) u = r + beta Q K y by Woodbury with cached columns of S^-1."""
        if not len(inj):
            return fac.solve(r)
        p = len(inj)
        if p == 1:  # Sherman-Morrison, the paper's single sensor
            st, k, y = inj.stencils[0], float(inj.gains[0]), float(inj.readings[0])
            rhs = r.copy()
            rhs[st.dofs] += (beta * k * y) * st.weights
            z = fac.solve(rhs)
            w = fac.columns(st.dofs) @ st.weights
            c = float(st.weights @ z[st.dofs]) / (float(st.weights @ w[st.dofs])
                                                   + 1.0 / (beta * k))
            u1: FloatArray = z - c * w
            return u1
        # several sensors: Woodbury with the p x p capacitance matrix
        rhs = r.copy()
        for st, k, y in zip(inj.stencils, inj.gains, inj.readings, strict=True):
            rhs[st.dofs] += beta * k * y * st.weights
        z = fac.solve(rhs)
        W = np.empty((self.n, p))
        G = np.empty((p, p))
        qz = np.empty(p)
        for i, st in enumerate(inj.stencils):
            W[:, i] = fac.columns(st.dofs) @ st.weights
            qz[i] = st.weights @ z[st.dofs]
        for i, st in enumerate(inj.stencils):
            G[i, :] = st.weights @ W[st.dofs, :]
        G[np.diag_indices(p)] += 1.0 / (beta * inj.gains)
        u: FloatArray = z - W @ np.linalg.solve(G, qz)
        return u
