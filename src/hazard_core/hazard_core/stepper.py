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

The per-step path is kept lean without changing a bit (issue 12, point 4; every change was
checked bit for bit on 1000-step runs): a banded LU without row exchanges is solved by two
BLAS triangular sweeps instead of ``dgbtrs`` (:meth:`Factorization._split_sweeps`: 9.5
instead of 12.5 us at 400 unknowns), the right-hand side is solved in place, the Dirac
sensor's columns of S^-1 are kept as one block per element (:meth:`Factorization.block`),
the readings' term goes into the step's own right-hand side, and integrators of the same M
and A (the in-process plant and observer) share one factorization
(:func:`shared_factorization`). Solving the plant's and the
observer's systems in one ``dgbtrs`` call with two columns (the same matrix, and each column
gets its own bits) was measured and dropped: 19.8 us against 2 x 9.4 us for the split sweeps.
"""

from __future__ import annotations

import math
import weakref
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


BLOCK_MAX_DOFS = 4
"""Stencils with at most this many dofs (a Dirac sensor: the 4 corners of its element) have
their columns of S^-1 cached as one block per element (:meth:`Factorization.block`)."""
BLOCK_BYTES = 16 * 2**20
"""Memory budget of those blocks: 16 MiB is 1310 elements at the paper's 400 unknowns and
53 at 9801 (at least :data:`BLOCK_MIN`, so 16 sensors in distinct elements all stay cached)."""
BLOCK_MIN = 32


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
            self._lower = self._split_sweeps()
        else:
            self._lower = None
            self.lu = spla.splu(sp.csc_matrix(S), permc_spec="MMD_AT_PLUS_A")
        self.capacity = max(16, cache_bytes // (8 * self.n))
        self._cols: OrderedDict[int, FloatArray] = OrderedDict()
        self.column_solves = 0
        self._blocks: OrderedDict[tuple[int, ...], FloatArray] = OrderedDict()
        self.block_capacity = max(BLOCK_MIN, BLOCK_BYTES // (8 * BLOCK_MAX_DOFS * self.n))
        self._sources: tuple[weakref.ref[sp.spmatrix], weakref.ref[sp.spmatrix]] | None = None
        self.split_sweeps = self._lower is not None
        """True when single right-hand sides are solved by the two BLAS sweeps (see
        :meth:`_split_sweeps`); set it False to use ``dgbtrs`` (the same bits; the benchmark's
        baseline). It cannot be set True where the check failed."""

    def _split_sweeps(self) -> FloatArray | None:
        """The unit lower band of L as its own Fortran array when the LU made no row
        exchange, if the two-sweep solve reproduces ``dgbtrs`` bit for bit here; else None.

        ``dgbtrs`` without pivots is a forward sweep (one DGER per column: x[j+1:j+kl] -=
        L[:, j] x[j]) and then ``dtbsv`` on U. ``dtbsv`` on the unit lower band does the same
        axpy per column with the same alpha (-x[j]), in one BLAS call instead of n - 1, so a
        solve at the paper's 400 unknowns takes ~9.5 us instead of ~12.5 (the two solves of
        a step save ~6 us). Whether both reach the same axpy kernel is OpenBLAS's business,
        so it is checked once per factorization on three fixed vectors (~60 us); a machine
        where the bits differ keeps ``dgbtrs``, and so does every process there alike."""
        lub, piv, kl, ku = self._band
        if kl == 0 or not np.array_equal(piv, np.arange(self.n)):
            return None
        lower: FloatArray = np.asfortranarray(lub[kl + ku:, :])
        probes = np.random.default_rng(12).standard_normal((3, self.n))
        probes[1] *= 1e-7
        probes[2] = np.cumsum(probes[2])
        for b in probes:
            x, _info = lapack.dgbtrs(lub, kl, ku, b, piv)
            y = blas.dtbsv(kl, lower, b, lower=1, trans=0, diag=1)
            if not np.array_equal(x, blas.dtbsv(kl + ku, lub, y, lower=0, trans=0, diag=0)):
                return None
        return lower

    def solve(self, b: FloatArray) -> FloatArray:
        """S^-1 b for b of shape (n,) or (n, k); ``b`` is left as it is."""
        if self.banded:
            lub, piv, kl, ku = self._band
            if self.split_sweeps and self._lower is not None and b.ndim == 1:
                y = blas.dtbsv(kl, self._lower, b, lower=1, trans=0, diag=1)
                x: FloatArray = blas.dtbsv(kl + ku, lub, y, lower=0, trans=0, diag=0,
                                           overwrite_x=1)
                return x
            x, _info = lapack.dgbtrs(lub, kl, ku, b, piv)  # info != 0 only for bad args
            return np.asarray(x, dtype=np.float64)
        out: FloatArray = self.lu.solve(b)
        return out

    def solve_in_place(self, b: FloatArray) -> FloatArray:
        """S^-1 b, overwriting ``b`` where the solver can (banded: a float64 ``b`` of shape (n,)
        or a Fortran-ordered (n, k)); the result is returned either way. The same BLAS/LAPACK
        calls as :meth:`solve`, so the same bits; it only skips the copy of ``b``."""
        if self.banded:
            lub, piv, kl, ku = self._band
            if self.split_sweeps and self._lower is not None and b.ndim == 1:
                y = blas.dtbsv(kl, self._lower, b, lower=1, trans=0, diag=1, overwrite_x=1)
                x: FloatArray = blas.dtbsv(kl + ku, lub, y, lower=0, trans=0, diag=0,
                                           overwrite_x=1)
                return x
            xb: FloatArray = lapack.dgbtrs(lub, kl, ku, b, piv, overwrite_b=1)[0]
            return xb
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

    def block(self, dofs: IntArray) -> FloatArray:
        """:meth:`columns` of a stencil with at most :data:`BLOCK_MAX_DOFS` dofs (a Dirac
        sensor's element), kept as one read-only (n, p) array per dof tuple in a bounded LRU,
        so a sensor that stays in its element for several steps costs one dictionary lookup.
        Other stencils (a Gaussian kernel's many dofs) go to :meth:`columns` each time. The
        array is the one :meth:`columns` returns (same layout, same values), so a product with
        it gives the same bits."""
        if len(dofs) > BLOCK_MAX_DOFS:
            return self.columns(dofs)
        key = tuple(dofs.tolist())
        blk = self._blocks.get(key)
        if blk is not None:
            self._blocks.move_to_end(key)
            return blk
        blk = self.columns(dofs)
        blk.flags.writeable = False
        self._blocks[key] = blk
        if len(self._blocks) > self.block_capacity:
            self._blocks.popitem(last=False)
        return blk


_SHARED: weakref.WeakValueDictionary[tuple[int, int, str], Factorization] = (
    weakref.WeakValueDictionary())


def shared_factorization(M: sp.spmatrix, A: sp.spmatrix, kind: str,
                         build: Callable[[], sp.spmatrix],
                         cache_bytes: int = 64 * 2**20) -> Factorization:
    """The factorization of ``build()`` (a fixed combination ``kind`` of M and A, e.g.
    "bdf2 0.01" for 1.5 M + dt A), shared by every integrator of the same M and A objects
    while one of them holds it. The in-process loop's plant and observer step the same
    matrix: one LU (and one column cache) instead of two halves the memory the step runs
    through, and the factors, built once, are the same bits either way. Keyed on the objects'
    identity, checked through weak references, so a new matrix that reuses a freed id never
    gets a stale factorization."""
    key = (id(M), id(A), kind)
    fac = _SHARED.get(key)
    if fac is not None and fac._sources is not None and (
            fac._sources[0]() is M and fac._sources[1]() is A):
        return fac
    fac = Factorization(build(), cache_bytes=cache_bytes)
    fac._sources = (weakref.ref(M), weakref.ref(A))
    _SHARED[key] = fac
    return fac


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
            self._main = shared_factorization(M, A, f"cn {dt!r}", lambda: M + 0.5 * dt * A)
            self._explicit = (M - 0.5 * dt * A).tocsr()
            self._beta = 0.5 * dt
        elif scheme == "bdf2":
            self._main = shared_factorization(M, A, f"bdf2 {dt!r}", lambda: 1.5 * M + dt * A)
            self._beta = dt
        else:
            self._main = shared_factorization(M, A, f"be {dt!r}", lambda: M + dt * A)
            self._beta = dt
        self._start: Factorization | None = None
        self.u: FloatArray = np.zeros(self.n)
        self._u_prev: FloatArray | None = None
        self._g: FloatArray = np.zeros(self.n)
        self._inj: Injection = _NO_INJECTION
        self.steps = 0

    def reset(self, u0: FloatArray, g0: FloatArray, injection: Injection | None = None) -> None:
        self.u = np.array(u0, dtype=np.float64)
        self._u_prev = None
        self._g = g0
        self._inj = _NO_INJECTION if injection is None else injection
        self.steps = 0

    @property
    def factorization(self) -> Factorization:
        return self._main

    def advance(self, g_next: FloatArray, injection: Injection | None = None) -> FloatArray:
        """One step to t + dt with load ``g_next`` = g(t + dt) and the new-time injection.

        Raises NonFiniteStateError (the state is left at the last finite step) if the new
        state has a NaN or inf."""
        inj = _NO_INJECTION if injection is None else injection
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
                M, A = self.M, self.A
                self._start = shared_factorization(M, A, f"be {dt!r}", lambda: M + dt * A,
                                                   cache_bytes=2**20)
            fac = self._start
            r = Mv(self.u) + dt * g_next
            beta = dt
        else:
            fac = self._main
            r = Mv(self.u) + dt * g_next
            beta = dt
        if inj.stencils:
            # r is this step's own array: the readings' term beta Q K y goes in in place
            for st, k, y in zip(inj.stencils, inj.gains.tolist(), inj.readings.tolist(),
                                strict=True):
                r[st.dofs] += (beta * k * y) * st.weights
            u_new = self._woodbury(fac, fac.solve_in_place(r), beta, inj)
        else:
            u_new = fac.solve_in_place(r)
        if not math.isfinite(blas.ddot(u_new, u_new)):  # NaN, inf or |u| > 1e154 overflow
            # (BLAS ddot, 0.3 us at 400 unknowns: no numpy floating-point-error machinery)
            raise NonFiniteStateError(self.label, self.steps + 1, (self.steps + 1) * dt)
        self._u_prev, self.u = self.u, u_new
        self._g, self._inj = g_next, inj
        self.steps += 1
        return u_new

    def _woodbury(self, fac: Factorization, z: FloatArray, beta: float,
                  inj: Injection) -> FloatArray:
        """u = z - W (G)^-1 Q^T z, with z = S^-1 (r + beta Q K y), W = S^-1 Q from cached
        columns and the capacitance G = Q^T W + (beta K)^-1: the solution of
        (S + beta Q K Q^T) u = r + beta Q K y (Woodbury)."""
        p = len(inj)
        if p == 1:  # Sherman-Morrison, the paper's single sensor
            st, k = inj.stencils[0], float(inj.gains[0])
            dofs, wts = st.dofs, st.weights
            w = fac.block(dofs) @ wts
            c = float(wts @ z[dofs]) / (float(wts @ w[dofs]) + 1.0 / (beta * k))
            u1: FloatArray = z - c * w
            return u1
        # several sensors: Woodbury with the p x p capacitance matrix
        W = np.empty((self.n, p))
        G = np.empty((p, p))
        qz = np.empty(p)
        for i, st in enumerate(inj.stencils):
            W[:, i] = fac.block(st.dofs) @ st.weights
            qz[i] = st.weights @ z[st.dofs]
        for i, st in enumerate(inj.stencils):
            G[i, :] = st.weights @ W[st.dofs, :]
        G[np.diag_indices(p)] += 1.0 / (beta * inj.gains)
        u: FloatArray = z - W @ np.linalg.solve(G, qz)
        return u


_NO_INJECTION = Injection.empty()
