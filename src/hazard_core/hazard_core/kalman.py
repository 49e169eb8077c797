"""Estimation under noise: the Galerkin model with process noise, the discrete Kalman filter,
and the error covariance of the fixed-gain (Luenberger) observer.

Noise model
-----------
The estimator does not know the source (``observer.model_source: false``), so its model is
``u' = L u + w`` with w a white-in-time, spatially correlated random field,

    E[w(x, t) w(x', t')] = q C(x, x') delta(t - t'),   C(x, x') = exp(-|x - x'|^2 / (2 l^2)),

``q = observer.process_noise`` (u^2/s) and ``l = observer.process_correlation`` (m). C is the
squared-exponential kernel: smooth, so the unknown source it stands for is smooth at scale l,
and separable, C = C_x(x, x') C_y(y, y'). Galerkin-projected, w enters as the load
``b_i = integral phi_i w``, whose covariance rate is ``q G`` with

    G = integral integral phi(x) C(x, x') phi(x')^T dx dx' = G_x (x) G_y     (n, n),

a Kronecker product of 1D matrices like the mass matrix M = M_x (x) M_y (computed by Gauss
quadrature fine enough to resolve l). Integrating the load over one implicit step of
``S u_{k+1} = E u_k + dt g + integral_step b dt`` (backward Euler: S = M + dt A, E = M;
Crank-Nicolson: S = M + dt A / 2, E = M - dt A / 2) gives the discrete model

    u_{k+1} = F u_k + S^-1 dt g + w_k,   F = S^-1 E,   w_k ~ N(0, Q),   Q = q dt S^-1 G S^-T.

This is the exact discrete covariance of that scheme for the projected noise, so the
discretization adds no noise of its own and Q scales correctly with dt and the mesh. BDF2 needs
two past states, which would double the filter's state, so with ``scheme: bdf2`` the filter
uses backward Euler (both L-stable; the O(dt) model difference is inside Q's job).

The initial error is the same field at t = 0, ``P0 = p0 C(x_i, x_j)`` on the dofs
(``p0 = observer.initial_variance``, u^2): the nodal variance is exactly p0 and the
correlation length is l.

Readings: sensor s gives y_s = h_s u + v_s, h_s the Dirac or Gaussian row
(:func:`hazard_core.plant.sensor_stencil`) at its pose, v_s ~ N(0, R_s) independent,
R_s = noise_s^2 (``sensors.*.noise``), floored at :data:`R_FLOOR` for the Kalman gain.

Kalman filter: predict u- = F u + S^-1 dt g, P- = F P F^T + Q; update with the readings of
the new step, K = P- H^T (H P- H^T + R)^-1, u+ = u- + K (y - H u-), P+ = (I - K H) P- (in
Joseph form on the dense P, as P- - V S^-1 V^T, V = P- H^T, on the low-rank one).

Luenberger error covariance: the implicit injection of eq. (5),
``(S + dt H^T D H) u_{k+1} = E u_k + dt g + dt H^T D y`` with D = diag(kappa_s), is a filter
with the fixed-structure gain ``K = dt (S + dt H^T D H)^-1 H^T D``: indeed
``(S + dt H^T D H)^-1 S = I - K H``, so its error obeys e+ = (I - K H)(F e + w) - K v and

    P+ = (I - K H) P- (I - K H)^T + K R K^T,   P- = F P F^T + Q      (Joseph form),

with R = noise^2 unfloored. It is exact for backward Euler; for bdf2 and crank_nicolson it is
the backward-Euler form of the same error equation.

Representations
---------------
:class:`DenseState` carries P (n, n): the exact reference, two n^3 products a step (3-8 ms at
n = 400). :class:`LowRankState` (the Kalman filter's default) carries ``P = Pi + W C W^T``: Pi
is the stationary open-loop covariance (F Pi F^T + Q = Pi, one discrete Lyapunov solve at the
start), so the prediction is only ``W <- F W`` (one banded solve with r right-hand sides) and
an update adds p columns. What W carries is (a) the transient P0 - Pi, whose positive parts
decay as F^k and are dropped once below round-off (1e-12 of the largest variance), and (b)
the negative parts: those of P0 - Pi and the information the readings brought, of which the
``rank`` largest are kept by an eigen-truncation of the small core matrix. Updates only lower
P and dropping information only raises it, so the reduced P is PSD by construction and never
below the exact one (conservative). The start is dearer while the transient lasts (about 0.5
s in the paper scenario, whose flow sweeps the domain out).
With rank >= n nothing is dropped and it equals the dense filter to round-off. Without a
stable F (growth, reaction < 0) there is no Pi and the filter is dense.

The Luenberger covariance is always dense: a gain that is not the Kalman gain can raise P,
which the low-rank form's guarantee excludes.

Health: every ``check_every`` steps (and at step 0) the covariance is checked: finite,
symmetric, positive semi-definite (Cholesky of P + tol I; the low-rank form, PSD by
construction, checks its factors every time and the assembled P every 10th time). A failure
raises :class:`CovarianceError` naming the step, so a run stops instead of carrying on with
NaN.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from hazard_core.arraytypes import FloatArray
from hazard_core.covariance import CovarianceView, DenseCovariance, LowRankCovariance
from hazard_core.errors import HazardCoreError, ScenarioError
from hazard_core.galerkin import Discretization, Stencil, gauss_legendre
from hazard_core.stepper import Factorization

R_FLOOR = 1e-6
"""Smallest reading variance (u^2) in the Kalman gain (a noise-free sensor): std 1e-3 u, about
2e-4 of the paper field's peak. It keeps H P H^T + R invertible when P has collapsed at the
sensor (P is only PSD) and bounds the gain's condition number."""

DEFAULT_RANK = 50
"""Negative (information) parts the low-rank W keeps after a compression, beside the decaying
positive parts of the start (up to rank // 5 more columns gather between compressions);
README, estimator: its cost and accuracy against the dense filter."""

CHECK_EVERY = 10
"""Steps between covariance health checks."""

KALMAN_MAX_STATES = 2500
"""Largest state the filter accepts: Pi, F and the dense reference are (n, n) matrices."""

SYMMETRY_TOL = 1e-8
"""Allowed relative asymmetry max|P - P^T| / max|P|; round-off stays near 1e-15."""

PSD_TOL = 1e-9
"""Allowed relative negative eigenvalue, -lambda_min / max|P|."""

FULL_CHECK_EVERY = 10
"""The low-rank form is PSD by construction; its full (dense) check runs at every 10th check
(the first included), the cheap ones (finite, symmetric core, variances >= 0) at all."""

INITIAL_TOL = 1e-6
"""Negative parts of P0 - Pi below this fraction of the largest are dropped at the start."""

POSITIVE_FLOOR = 1e-12
"""Positive parts of the low-rank core below this fraction of the largest variance are
round-off and may be dropped (a PSD error of that size at most)."""


class CovarianceError(HazardCoreError):
    """The estimator's error covariance is no longer finite, symmetric or PSD at a step."""

    def __init__(self, step: int, reason: str) -> None:
        self.step = step
        self.reason = reason
        super().__init__(f"observer covariance at step {step}: {reason}; stopping the run "
                         "rather than carrying on with it")


# --------------------------------------------------------------------------- the noise model


def _kernel_1d(nodes: FloatArray, length: float, nq: int) -> tuple[FloatArray, FloatArray]:
    """1D factors on the full node set: (G, C) with G_ij = int int N_i(x) c(x, x') N_j(x')
    dx dx' (m^2) and C_ij = c(x_i, x_j), c = exp(-(x - x')^2 / (2 l^2))."""
    h = float(nodes[1] - nodes[0])
    nq = min(max(nq, math.ceil(4.0 * h / length) + 2), 256)  # resolve l inside an element
    g, w = gauss_legendre(nq)
    n_el = len(nodes) - 1
    xq = (nodes[:-1, None] + g[None, :] * h).reshape(-1)  # (E q,)
    wq = np.tile(w * h, n_el)
    B = np.zeros((len(nodes), len(xq)))  # basis values at the quadrature points
    e = np.repeat(np.arange(n_el), nq)
    gg = np.tile(g, n_el)
    B[e, np.arange(len(xq))] = 1.0 - gg
    B[e + 1, np.arange(len(xq))] = gg
    ker = np.exp(-0.5 * ((xq[:, None] - xq[None, :]) / length) ** 2)
    Bw = B * wq[None, :]
    G = Bw @ ker @ Bw.T
    C = np.exp(-0.5 * ((nodes[:, None] - nodes[None, :]) / length) ** 2)
    return G, C


def correlation_matrices(disc: Discretization, length: float) -> tuple[FloatArray, FloatArray]:
    """(G, C0) on the dofs, both (n, n): the Galerkin-projected kernel G = G_x (x) G_y (m^4) and
    the nodal correlation C0 = C_x (x) C_y (dimensionless, unit diagonal)."""
    mesh, nq = disc.mesh, disc.scenario.mesh.quadrature
    Gx, Cx = _kernel_1d(mesh.x_nodes, length, nq)
    Gy, Cy = _kernel_1d(mesh.y_nodes, length, nq)
    fx, fy = mesh.free_x, mesh.free_y
    G: FloatArray = np.asarray(np.kron(Gx[np.ix_(fx, fx)], Gy[np.ix_(fy, fy)]), np.float64)
    C0: FloatArray = np.asarray(np.kron(Cx[np.ix_(fx, fx)], Cy[np.ix_(fy, fy)]), np.float64)
    return G, C0


class NoiseModel:
    """The discrete model u_{k+1} = F u_k + S^-1 dt g + w_k, w_k ~ N(0, Q), of the module
    docstring, for a discretization, a one-step scheme and the observer's noise entries."""

    def __init__(self, disc: Discretization, scheme: str, process_noise: float,
                 correlation: float, initial_variance: float) -> None:
        n = disc.n
        if n > KALMAN_MAX_STATES:
            raise ScenarioError("observer.kind", "kalman",
                                f"luenberger on meshes with more than {KALMAN_MAX_STATES} "
                                f"unknowns (this mesh has {n}): the covariance is (n, n)")
        self.disc, self.n = disc, n
        self.dt = disc.scenario.time.dt
        self.scheme = "crank_nicolson" if scheme == "crank_nicolson" else "backward_euler"
        dt = self.dt
        if self.scheme == "crank_nicolson":
            S, E = disc.M + 0.5 * dt * disc.A, disc.M - 0.5 * dt * disc.A
        else:
            S, E = disc.M + dt * disc.A, disc.M
        self.S, self.E = S.tocsc(), E.tocsr()
        self.fac = Factorization(self.S)
        self.F: FloatArray = self.fac.solve(np.asfortranarray(self.E.toarray()))
        G, C0 = correlation_matrices(disc, correlation)
        Y = self.fac.solve(np.asfortranarray(process_noise * dt * G))
        Q = self.fac.solve(np.asfortranarray(Y.T)).T
        self.Q: FloatArray = 0.5 * (Q + Q.T)
        self.P0: FloatArray = initial_variance * C0

    def predict_mean(self, u: FloatArray, g0: FloatArray, g1: FloatArray) -> FloatArray:
        """F u + S^-1 dt g with g the step's load (g1 = g(t_{k+1}); CN uses (g0 + g1) / 2)."""
        g = 0.5 * (g0 + g1) if self.scheme == "crank_nicolson" else g1
        out: FloatArray = self.fac.solve(self.E @ u + self.dt * g)
        return out

    def stationary(self) -> FloatArray | None:
        """Pi with F Pi F^T + Q = Pi, or None when F is not stable (spectral radius >= 1).
        Solved once (about 0.3 s at n = 400) and kept."""
        if not hasattr(self, "_stationary"):
            self._stationary = self._solve_stationary()
        return self._stationary

    def _solve_stationary(self) -> FloatArray | None:
        rho = float(np.max(np.abs(np.linalg.eigvals(self.F))))
        if not rho < 1.0 - 1e-12:
            return None
        Pi = sla.solve_discrete_lyapunov(self.F, self.Q)
        Pi = 0.5 * (Pi + Pi.T)
        return np.asarray(Pi, dtype=np.float64)

    def luenberger_gain(self, Ht: FloatArray, kappa: FloatArray) -> FloatArray:
        """K = dt (S + dt H^T D H)^-1 H^T D (n, p), D = diag(kappa) (1/s), by Woodbury:
        (S + H^T D' H)^-1 H^T = S^-1 H^T (I + D' H S^-1 H^T)^-1 with D' = dt D. The form of
        backward Euler: build the model with that scheme for the Luenberger observer."""
        if self.scheme != "backward_euler":
            raise ValueError("the Luenberger gain needs the backward_euler model")
        Z = self.fac.solve(np.asfortranarray(Ht))
        Dp = self.dt * kappa
        cap = np.eye(len(kappa)) + Dp[:, None] * (Ht.T @ Z)
        out: FloatArray = np.asarray(np.linalg.solve(cap.T, (Z * Dp[None, :]).T).T,
                                     dtype=np.float64)
        return out


_MODELS: OrderedDict[tuple[object, ...], NoiseModel] = OrderedDict()
MODEL_CACHE = 4
"""Noise models kept per process: building one costs about 1 s at n = 400 (the Lyapunov solve
and the stability test), and a policy study runs many scenarios on the same operator."""


def noise_model(disc: Discretization, scheme: str, process_noise: float, correlation: float,
                initial_variance: float) -> NoiseModel:
    """:class:`NoiseModel` for these arguments, shared between discretizations whose operator,
    mesh and time step are the same (keyed by a digest of M and A): the model holds no state
    of a run."""
    mesh = disc.mesh
    digest = hashlib.sha1()
    for mat in (disc.M, disc.A):
        for arr in (mat.data, mat.indices, mat.indptr):
            digest.update(np.ascontiguousarray(arr).tobytes())
    key = ("crank_nicolson" if scheme == "crank_nicolson" else "backward_euler",
           disc.scenario.time.dt, float(process_noise), float(correlation),
           float(initial_variance), disc.scenario.mesh.quadrature, mesh.lx, mesh.ly, mesh.nx,
           mesh.ny, tuple(sorted(mesh.dirichlet)), digest.hexdigest())
    hit = _MODELS.get(key)
    if hit is not None:
        _MODELS.move_to_end(key)
        return hit
    model = NoiseModel(disc, scheme, process_noise, correlation, initial_variance)
    _MODELS[key] = model
    while len(_MODELS) > MODEL_CACHE:
        _MODELS.popitem(last=False)
    return model


def measurement_matrix(n: int, stencils: Sequence[Stencil]) -> FloatArray:
    """H^T (n, p): column s is sensor s's row h_s."""
    Ht = np.zeros((n, len(stencils)))
    for i, st in enumerate(stencils):
        Ht[st.dofs, i] = st.weights
    return Ht


# --------------------------------------------------------------------------- pure functions


def kf_predict(u: FloatArray, P: FloatArray, F: FloatArray, Q: FloatArray,
               b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Textbook prediction on dense arrays: (F u + b, F P F^T + Q)."""
    return F @ u + b, F @ P @ F.T + Q


def kf_update(u: FloatArray, P: FloatArray, Ht: FloatArray, R: FloatArray,
              y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Textbook update (Joseph form) on dense arrays: H = Ht^T (p, n), R (p,) variances."""
    H = Ht.T
    S = H @ P @ H.T + np.diag(R)
    K = P @ H.T @ np.linalg.inv(S)
    I_KH = np.eye(len(u)) - K @ H
    return u + K @ (y - H @ u), I_KH @ P @ I_KH.T + K @ np.diag(R) @ K.T


def joseph_update(P: FloatArray, K: FloatArray, Ht: FloatArray,
                  R: FloatArray) -> FloatArray:
    """(I - K H) P (I - K H)^T + K R K^T on dense arrays, any gain K (n, p)."""
    I_KH = np.eye(P.shape[0]) - K @ Ht.T
    out: FloatArray = I_KH @ P @ I_KH.T + K @ np.diag(R) @ K.T
    return out


# --------------------------------------------------------------------------- representations


def check_dense(P: FloatArray, step: int) -> FloatArray:
    """Raise :class:`CovarianceError` unless P (n, n) is finite, symmetric to
    :data:`SYMMETRY_TOL` and PSD to :data:`PSD_TOL` (Cholesky of P + tol I); returns the
    symmetrized P, so round-off asymmetry never accumulates."""
    if not np.all(np.isfinite(P)):
        raise CovarianceError(step, "P has non-finite entries")
    scale = float(np.max(np.abs(P)))
    asym = float(np.max(np.abs(P - P.T)))
    if asym > SYMMETRY_TOL * max(scale, 1e-300):
        raise CovarianceError(step, f"P lost symmetry (max |P - P^T| = {asym:.3g}, "
                              f"max |P| = {scale:.3g})")
    P = 0.5 * (P + P.T)
    try:
        np.linalg.cholesky(P + (PSD_TOL * scale + 1e-300) * np.eye(P.shape[0]))
    except np.linalg.LinAlgError:
        lam = float(np.linalg.eigvalsh(P)[0])
        raise CovarianceError(step, f"P is not positive semi-definite (smallest "
                              f"eigenvalue {lam:.3g}, max |P| = {scale:.3g})") from None
    return P



class DenseState:
    """P as a dense (n, n) array: the exact reference."""

    def __init__(self, model: NoiseModel, P0: FloatArray) -> None:
        self.model = model
        self.P: FloatArray = np.array(P0, dtype=np.float64)

    def predict(self) -> None:
        F = self.model.F
        self.P = F @ (F @ self.P).T + self.model.Q  # F (F P)^T = F P^T F^T = F P F^T

    def kalman_update(self, Ht: FloatArray, R: FloatArray) -> FloatArray:
        """The Kalman update; returns its gain K = P H^T (H P H^T + R)^-1 (n, p)."""
        PHt = self.P @ Ht
        S = Ht.T @ PHt + np.diag(R)
        K: FloatArray = np.asarray(np.linalg.solve(S, PHt.T).T, dtype=np.float64)
        self.update(K, Ht, R)
        return K

    def update(self, K: FloatArray, Ht: FloatArray, R: FloatArray) -> None:
        """Joseph form with gain K, in rank-p products: X = P - K (H P); P = X - (X H^T) K^T
        + K R K^T."""
        X = self.P - K @ (Ht.T @ self.P)
        self.P = X - (X @ Ht) @ K.T + (K * R[None, :]) @ K.T

    def check(self, step: int) -> None:
        self.P = check_dense(self.P, step)

    def view(self) -> CovarianceView:
        return DenseCovariance(self.model.disc.mesh, self.P, self.model.disc.gram)

    def matrix(self) -> FloatArray:
        return self.P.copy()


class LowRankState:
    """P = Pi + W C W^T (module docstring): Pi (n, n) stationary, W (n, r'), C (r', r')
    symmetric; see :meth:`_compress` for which columns are kept."""

    def __init__(self, model: NoiseModel, P0: FloatArray, Pi: FloatArray, rank: int) -> None:
        if rank < 1:
            raise ValueError(f"rank = {rank}: allowed >= 1")
        self.model, self.rank = model, int(rank)
        self.slack = max(1, self.rank // 5)  # columns gathered between two compressions
        self.Pi = Pi
        self.truncated = 0.0  # sum of the |eigenvalues| dropped so far (u^2)
        # P0 - Pi keeps every positive part above the round-off floor (dropping a positive part
        # could make P indefinite, and P0 = p0 C0 has eigenvalues down to 1e-15) and its
        # negative parts above INITIAL_TOL of the largest (dropping them only raises P).
        # From then on the positive parts (the transient) decay as F^k and free their columns.
        self._scale = max(float(np.max(np.diag(Pi))), float(np.max(np.diag(P0))), 1e-300)
        lam, V = np.linalg.eigh(P0 - Pi)
        if self.rank >= model.n:  # full rank: P0 exactly
            keep = np.arange(len(lam))
        else:
            big = INITIAL_TOL * max(float(np.max(np.abs(lam))), 1e-300)
            keep = np.flatnonzero((lam > POSITIVE_FLOOR * self._scale) | (lam < -big))
        self.truncated = float(np.sum(np.abs(lam))) - float(np.sum(np.abs(lam[keep])))
        self.W: FloatArray = V[:, keep]
        self.C: FloatArray = np.diag(lam[keep])
        self._positive = int(np.sum(lam[keep] > 0.0))
        self._checks = 0
        self._since = 0  # predictions since the last compression

    def _compress(self) -> None:
        """Back to orthonormal columns: QR of W, eigen-decomposition of the core. Kept: every
        positive part above a round-off floor (by Sylvester's law of inertia their count never
        grows: updates add negative parts only), and the ``rank`` largest negative parts (the
        information the readings brought). Dropping a negative part makes P larger, so the
        reduced P stays PSD and above the exact one (conservative), up to the round-off
        floor."""
        W, C = self.W, self.C
        r = W.shape[1]
        stale = self._positive > 0 and self._since >= self.slack  # let decayed parts go
        if r <= self.rank + self.slack + self._positive and not stale:
            return
        self._since = 0
        Qm, Rm = np.linalg.qr(W)
        core = Rm @ C @ Rm.T
        lam, V = np.linalg.eigh(0.5 * (core + core.T))
        floor = POSITIVE_FLOOR * self._scale
        pos = np.flatnonzero(lam > floor)
        neg = np.flatnonzero(lam <= floor)
        neg = neg[np.argsort(-np.abs(lam[neg]))]
        keep = np.concatenate([pos, neg[:self.rank]])
        self._positive = len(pos)
        self.truncated += float(np.sum(np.abs(lam))) - float(np.sum(np.abs(lam[keep])))
        self.W = Qm @ V[:, keep]
        self.C = np.diag(lam[keep])

    def predict(self) -> None:
        """W <- F W = S^-1 (E W): one banded solve with r right-hand sides (cheaper than the
        dense F at n = 400)."""
        m = self.model
        self.W = m.fac.solve(np.asfortranarray(m.E @ self.W))
        self._since += 1
        if self._positive:
            self._compress()

    def _p_times(self, X: FloatArray) -> FloatArray:
        out: FloatArray = self.Pi @ X + self.W @ (self.C @ (self.W.T @ X))
        return out

    def kalman_update(self, Ht: FloatArray, R: FloatArray) -> FloatArray:
        """P+ = P- - V S^-1 V^T, V = P- H^T, S = H V + R: W gains the p columns V and C the
        block -S^-1 (a PSD reduction, so the update alone keeps P PSD); returns K = V S^-1."""
        V = self._p_times(Ht)
        S = Ht.T @ V + np.diag(R)
        S_inv = np.linalg.inv(0.5 * (S + S.T))
        r, p = self.W.shape[1], Ht.shape[1]
        C = np.zeros((r + p, r + p))
        C[:r, :r] = self.C
        C[r:, r:] = -S_inv
        self.W = np.hstack([self.W, V])
        self.C = C
        self._compress()
        K: FloatArray = V @ S_inv
        return K

    def check(self, step: int) -> None:
        """Finite factors, a symmetric core and no negative variance at every call; the dense
        check on the assembled P (about 1 ms at n = 400) at every FULL_CHECK_EVERY-th."""
        C = self.C
        if not (np.all(np.isfinite(self.W)) and np.all(np.isfinite(C))):
            raise CovarianceError(step, "P has non-finite entries (low-rank factor)")
        if C.size:
            scale = float(np.max(np.abs(C)))
            asym = float(np.max(np.abs(C - C.T)))
            if asym > SYMMETRY_TOL * max(scale, 1e-300):
                raise CovarianceError(step, f"P lost symmetry (core: max |C - C^T| = "
                                      f"{asym:.3g})")
        var = np.diag(self.Pi) + np.einsum("ij,ij->i", self.W @ C, self.W)
        if float(np.min(var)) < -PSD_TOL * self._scale:
            raise CovarianceError(step, f"P is not positive semi-definite (variance "
                                  f"{float(np.min(var)):.3g} at dof {int(np.argmin(var))})")
        self._checks += 1
        if self._checks % FULL_CHECK_EVERY == 1:
            check_dense(self.matrix(), step)

    def view(self) -> CovarianceView:
        d = self.model.disc
        return LowRankCovariance(d.mesh, d.gram, self.Pi, self.W, self.C)

    def matrix(self) -> FloatArray:
        out: FloatArray = self.Pi + self.W @ self.C @ self.W.T
        return out


CovarianceState = DenseState | LowRankState


def make_state(model: NoiseModel, representation: str, rank: int) -> CovarianceState:
    """The covariance representation: ``dense`` or ``reduced`` (low-rank; dense when F is not
    stable, as then no stationary Pi exists)."""
    if representation not in ("dense", "reduced"):
        raise ValueError(f"representation {representation!r}: allowed dense, reduced")
    if representation == "reduced":
        Pi = model.stationary()
        if Pi is not None:
            return LowRankState(model, model.P0, Pi, rank)
    return DenseState(model, model.P0)


@dataclass(frozen=True)
class Readings:
    """The readings of one step: H^T (n, p), the variances R (p,) (u^2) and values y (p,)."""

    Ht: FloatArray
    R: FloatArray
    y: FloatArray

    @property
    def count(self) -> int:
        return len(self.y)


class KalmanFilter:
    """The discrete Kalman filter of the module docstring (stateful form of
    :func:`kf_predict` / :func:`kf_update`). State (n,) on the dofs, P in a representation."""

    def __init__(self, model: NoiseModel, representation: str = "reduced",
                 rank: int = DEFAULT_RANK, check_every: int = CHECK_EVERY) -> None:
        if check_every < 1:
            raise ValueError(f"check_every = {check_every}: allowed >= 1")
        self.model, self.representation, self.rank = model, representation, rank
        self.check_every = check_every
        self.state: CovarianceState = make_state(model, representation, rank)
        self.u: FloatArray = np.zeros(model.n)
        self.k = -1

    def reset(self, u0: FloatArray, readings: Readings) -> None:
        """Start at step 0 from (u0, P0) and take the readings of step 0."""
        self.u = np.array(u0, dtype=np.float64)
        if self.k >= 0:  # a restart: P0 again (the model's state is built once)
            self.state = make_state(self.model, self.representation, self.rank)
        self.k = 0
        self._update(readings)
        self.state.check(0)

    def advance(self, g0: FloatArray, g1: FloatArray, readings: Readings | None) -> None:
        """One step: predict with the loads g(t_k), g(t_{k+1}), then take the readings of
        step k + 1 (None: no update, e.g. inside a gap)."""
        self.u = self.model.predict_mean(self.u, g0, g1)
        self.state.predict()
        self.k += 1
        if readings is not None:
            self._update(readings)
        if self.k % self.check_every == 0:
            self.state.check(self.k)

    def _update(self, rd: Readings) -> None:
        if not rd.count:
            return
        innovation = rd.y - rd.Ht.T @ self.u
        K = self.state.kalman_update(rd.Ht, rd.R)
        self.u = self.u + K @ innovation


class LuenbergerCovariance:
    """The error covariance of the fixed-gain observer (module docstring), propagated beside
    its estimate. The estimate itself stays in :class:`hazard_core.stepper.Integrator`.

    Always dense: a gain that is not the Kalman gain can raise P in some directions, so the
    low-rank form's guarantee (updates only lower P) does not hold; it costs the dense filter's
    3-8 ms a step, and is only computed when asked for."""

    def __init__(self, model: NoiseModel, check_every: int = CHECK_EVERY) -> None:
        self.model = model
        self.check_every = check_every
        self.state = DenseState(model, model.P0)
        self.k = -1

    def reset(self) -> None:
        if self.k >= 0:
            self.state = DenseState(self.model, self.model.P0)
        self.k = 0
        self.state.check(0)

    def advance(self, Ht: FloatArray, kappa: FloatArray, R: FloatArray) -> None:
        """One step with the injection of the new step: rows H^T (n, p), gains kappa (p,) 1/s,
        reading variances R (p,) u^2."""
        self.state.predict()
        self.k += 1
        if len(kappa):
            K = self.model.luenberger_gain(Ht, kappa)
            self.state.update(K, Ht, R)
        if self.k % self.check_every == 0:
            self.state.check(self.k)
