"""What the guidance may ask of an estimator's error covariance P, without truth.

With the Galerkin basis phi(x) (bilinear hats on the dofs), the estimate's error variance at a
point is sigma^2(x) = phi(x)^T P phi(x) (u^2), its gradient 2 (grad phi(x))^T P phi(x) (u^2/m),
and the integrated variance is tr(M P) = integral of sigma^2 over the domain (u^2 m^2). A reading
at x with noise variance R would lower that integral by

    gain(x) = h P M P h^T / (h P h^T + R),   h = phi(x)^T (the Dirac row, eq. (4)),

the A-optimal criterion of a rank-one Kalman update. :class:`CovarianceView` is that interface;
:class:`DenseCovariance` is its exact reference implementation on a dense P;
:class:`LowRankCovariance` is the estimator's reduced form P = Pi + W C W^T
(:mod:`hazard_core.kalman`), which equals it where the rank is full. Both compute from the
columns P h and products P v only (O(n) and O(n^2) work, never an n^3 product).

Points follow the mesh's element rule (:meth:`TensorMesh.locate`): a point on an interior element
edge takes the element to its right / above, so gradients are the one-sided ones of that element.
"""

from __future__ import annotations

from functools import cached_property
from typing import Protocol

import numpy as np
import scipy.sparse as sp

from hazard_core.arraytypes import FloatArray, IntArray
from hazard_core.errors import HazardCoreError
from hazard_core.galerkin import TensorMesh


def basis_at(mesh: TensorMesh, x: float, y: float) -> tuple[IntArray, FloatArray, FloatArray]:
    """The basis functions that are non-zero at (x, y) (m): their dofs (k,), values (k,) and
    gradients (k, 2) (1/m), k <= 4 (Dirichlet corners drop out)."""
    ex, ey, s, r = mesh.locate(x, y)
    c = mesh.ny + 1
    n00 = ex * c + ey
    nodes = (n00, n00 + c, n00 + 1, n00 + c + 1)
    vals = ((1 - s) * (1 - r), s * (1 - r), (1 - s) * r, s * r)
    gx = (-(1 - r) / mesh.hx, (1 - r) / mesh.hx, -r / mesh.hx, r / mesh.hx)
    gy = (-(1 - s) / mesh.hy, -s / mesh.hy, (1 - s) / mesh.hy, s / mesh.hy)
    dof_of = mesh.node_to_dof.reshape(-1)
    keep = [i for i, n in enumerate(nodes) if dof_of[n] >= 0]
    dofs = np.array([dof_of[nodes[i]] for i in keep], dtype=np.int64)
    phi = np.array([vals[i] for i in keep], dtype=np.float64)
    grad = np.array([[gx[i], gy[i]] for i in keep], dtype=np.float64).reshape(-1, 2)
    return dofs, phi, grad


class CovarianceView(Protocol):
    """The error covariance of an estimate, seen through the Galerkin basis (units above)."""

    def variance_field(self) -> FloatArray:
        """sigma^2 at every node, full nodal array (nx+1, ny+1), 0 on Dirichlet nodes."""
        ...

    def variance_at(self, x: float, y: float) -> float:
        """sigma^2(x, y) = phi^T P phi."""
        ...

    def variance_gradient_at(self, x: float, y: float) -> FloatArray:
        """grad sigma^2 at (x, y), shape (2,)."""
        ...

    def gain_at(self, x: float, y: float, noise_var: float) -> float:
        """Reduction of tr(M P) by one reading at (x, y) with noise variance R (u^2)."""
        ...

    def gain_gradient_at(self, x: float, y: float, noise_var: float) -> FloatArray:
        """grad of :meth:`gain_at` with respect to the point, shape (2,)."""
        ...

    def trace_mp(self) -> float:
        """tr(M P), the integral of sigma^2 over the domain."""
        ...


class _BasisCovariance:
    """The :class:`CovarianceView` methods from three primitives of P: its diagonal, its
    columns P[:, dofs] and products P v."""

    mesh: TensorMesh
    _M: sp.csr_matrix

    def _diag(self) -> FloatArray:
        raise NotImplementedError

    def _cols(self, dofs: IntArray) -> FloatArray:
        raise NotImplementedError

    def _matvec(self, v: FloatArray) -> FloatArray:
        raise NotImplementedError

    def _pairs(self, a: IntArray, b: IntArray) -> FloatArray:
        """The entries P[a[i], b[i]] (dofs), shape (len(a),)."""
        raise NotImplementedError

    def variance_field(self) -> FloatArray:
        return self.mesh.to_full(self._diag())

    def variance_at(self, x: float, y: float) -> float:
        dofs, phi, _ = basis_at(self.mesh, x, y)
        return float(phi @ self._cols(dofs)[dofs] @ phi)

    def variance_gradient_at(self, x: float, y: float) -> FloatArray:
        dofs, phi, grad = basis_at(self.mesh, x, y)
        out: FloatArray = 2.0 * grad.T @ (self._cols(dofs)[dofs] @ phi)
        return out

    def _gain_parts(self, x: float, y: float, noise_var: float
                    ) -> tuple[IntArray, FloatArray, FloatArray, FloatArray, float, float]:
        dofs, phi, grad = basis_at(self.mesh, x, y)
        Ph = self._cols(dofs) @ phi  # P h^T (n,)
        MPh = self._M @ Ph
        return dofs, grad, Ph, MPh, float(Ph @ MPh), float(phi @ Ph[dofs]) + noise_var

    def gain_at(self, x: float, y: float, noise_var: float) -> float:
        _, _, _, _, num, den = self._gain_parts(x, y, noise_var)
        return num / den if den > 0.0 else 0.0

    def gain_gradient_at(self, x: float, y: float, noise_var: float) -> FloatArray:
        # d num = 2 (d h) P M P h^T, d den = 2 (d h) P h^T
        dofs, grad, Ph, MPh, num, den = self._gain_parts(x, y, noise_var)
        if den <= 0.0:
            return np.zeros(2)
        PMPh = self._matvec(MPh)
        out: FloatArray = (2.0 * grad.T @ PMPh[dofs] * den - num * 2.0 * grad.T @ Ph[dofs]) \
            / den**2
        return out


class DenseCovariance(_BasisCovariance):
    """:class:`CovarianceView` of a dense symmetric P (n, n) with the FE mass matrix M."""

    def __init__(self, mesh: TensorMesh, P: FloatArray, M: FloatArray | sp.spmatrix) -> None:
        self.mesh = mesh
        self.P = np.asarray(P, dtype=np.float64)
        self._M = M if isinstance(M, sp.csr_matrix) else sp.csr_matrix(M)

    @cached_property
    def M(self) -> FloatArray:  # noqa: N802 (the mass matrix M of the module docstring)
        """The mass matrix as a dense (n, n) array."""
        out: FloatArray = self._M.toarray()
        return out

    def _diag(self) -> FloatArray:
        return np.diag(self.P).copy()

    def _cols(self, dofs: IntArray) -> FloatArray:
        out: FloatArray = self.P[:, dofs]
        return out

    def _matvec(self, v: FloatArray) -> FloatArray:
        out: FloatArray = self.P @ v
        return out

    def _pairs(self, a: IntArray, b: IntArray) -> FloatArray:
        out: FloatArray = self.P[a, b]
        return out

    def trace_mp(self) -> float:
        return float(self._M.multiply(self.P).sum())


class LowRankCovariance(_BasisCovariance):
    """:class:`CovarianceView` of P = Pi + W C W^T: Pi (n, n) symmetric (u^2), W (n, r),
    C (r, r) symmetric. The arrays are held, not copied: the estimator replaces, never
    mutates them."""

    def __init__(self, mesh: TensorMesh, M: sp.spmatrix, Pi: FloatArray, W: FloatArray,
                 C: FloatArray) -> None:
        self.mesh = mesh
        self._M = M if isinstance(M, sp.csr_matrix) else sp.csr_matrix(M)
        self.Pi, self.W, self.C = Pi, W, C

    def _diag(self) -> FloatArray:
        out: FloatArray = np.diag(self.Pi) + np.einsum("ij,ij->i", self.W @ self.C, self.W)
        return out

    def _cols(self, dofs: IntArray) -> FloatArray:
        out: FloatArray = self.Pi[:, dofs] + self.W @ (self.C @ self.W[dofs].T)
        return out

    def _matvec(self, v: FloatArray) -> FloatArray:
        out: FloatArray = self.Pi @ v + self.W @ (self.C @ (self.W.T @ v))
        return out

    def _pairs(self, a: IntArray, b: IntArray) -> FloatArray:
        out: FloatArray = self.Pi[a, b] + np.einsum("ij,ij->i", self.W[a] @ self.C, self.W[b])
        return out

    def trace_mp(self) -> float:
        MW = self._M @ self.W
        return float(self._M.multiply(self.Pi).sum() + np.sum((self.C @ self.W.T) * MW.T))

    def matrix(self) -> FloatArray:
        """P as a dense (n, n) array (for tests and diagnostics)."""
        out: FloatArray = self.Pi + self.W @ self.C @ self.W.T
        return out


LOCAL_CHANNELS = ("variance", "cov_x", "cov_y", "cov_xy", "cov_yx")
"""The entries of P that :func:`local_covariance` gives at node (i, j): its variance, its
covariance with the node to the right (i+1, j), above (i, j+1) and diagonally (i+1, j+1), and
the covariance of (i+1, j) with (i, j+1). They are every entry of P the bilinear element with
lower-left node (i, j) couples, so sigma^2(x) = phi^T P phi is exact from them."""


def local_covariance(view: CovarianceView) -> FloatArray:
    """The :data:`LOCAL_CHANNELS` of P on the full node grid, shape (5, nx+1, ny+1) (u^2);
    0 where a node is Dirichlet or off the grid. O(n r) for the reduced form.

    Raises:
        TypeError: ``view`` is not one of this module's estimator covariances.
    """
    if not isinstance(view, _BasisCovariance):
        raise TypeError(f"local_covariance needs a dense or low-rank covariance, got "
                        f"{type(view).__name__}")
    mesh = view.mesh
    nx1, ny1 = mesh.nx + 1, mesh.ny + 1
    dof = mesh.node_to_dof.reshape(nx1, ny1)
    out = np.zeros((5, nx1, ny1))
    i, j = np.meshgrid(np.arange(nx1), np.arange(ny1), indexing="ij")
    pairs = (((0, 0), (0, 0)), ((0, 0), (1, 0)), ((0, 0), (0, 1)), ((0, 0), (1, 1)),
             ((1, 0), (0, 1)))
    for ch, ((ai, aj), (bi, bj)) in enumerate(pairs):
        ok = (i + max(ai, bi) < nx1) & (j + max(aj, bj) < ny1)
        a = np.where(ok, dof[np.minimum(i + ai, nx1 - 1), np.minimum(j + aj, ny1 - 1)], -1)
        b = np.where(ok, dof[np.minimum(i + bi, nx1 - 1), np.minimum(j + bj, ny1 - 1)], -1)
        keep = (a >= 0) & (b >= 0)
        out[ch][keep] = view._pairs(a[keep], b[keep])
    return out


class ElementCovariance:
    """:class:`CovarianceView` of the variance alone, from the :func:`local_covariance`
    channels (what the observer node publishes on ``observer/variance``): sigma^2 and its
    gradient are exact; the gain measures need whole columns of P and are not available."""

    def __init__(self, mesh: TensorMesh, local: FloatArray) -> None:
        if local.shape != (5, mesh.nx + 1, mesh.ny + 1):
            raise ValueError(f"local covariance of shape {local.shape}, expected "
                             f"(5, {mesh.nx + 1}, {mesh.ny + 1})")
        self.mesh = mesh
        self.local = local

    def _block(self, x: float, y: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        ex, ey, s, r = self.mesh.locate(x, y)
        v, cx, cy, cxy, cyx = (self.local[c] for c in range(5))
        # corners in basis_at's order: (ex,ey) (ex+1,ey) (ex,ey+1) (ex+1,ey+1)
        p00, p10, p01, p11 = v[ex, ey], v[ex + 1, ey], v[ex, ey + 1], v[ex + 1, ey + 1]
        a, b = cx[ex, ey], cy[ex, ey]            # 00-10, 00-01
        c, d = cxy[ex, ey], cyx[ex, ey]          # 00-11, 10-01
        e, f = cy[ex + 1, ey], cx[ex, ey + 1]    # 10-11, 01-11
        B = np.array([[p00, a, b, c], [a, p10, d, e], [b, d, p01, f], [c, e, f, p11]])
        phi = np.array([(1 - s) * (1 - r), s * (1 - r), (1 - s) * r, s * r])
        hx, hy = self.mesh.hx, self.mesh.hy
        grad = np.array([[-(1 - r) / hx, -(1 - s) / hy], [(1 - r) / hx, -s / hy],
                         [-r / hx, (1 - s) / hy], [r / hx, s / hy]])
        return B, phi, grad

    def variance_field(self) -> FloatArray:
        out: FloatArray = self.local[0].copy()
        return out

    def variance_at(self, x: float, y: float) -> float:
        B, phi, _ = self._block(x, y)
        return float(phi @ B @ phi)

    def variance_gradient_at(self, x: float, y: float) -> FloatArray:
        B, phi, grad = self._block(x, y)
        out: FloatArray = 2.0 * grad.T @ (B @ phi)
        return out

    def _unavailable(self) -> HazardCoreError:
        return HazardCoreError("the gain measures need whole columns of the covariance, which "
                               "observer/variance does not carry: use information 'variance' "
                               "in the node graph (gain and weighted run in-process)")

    def gain_at(self, x: float, y: float, noise_var: float) -> float:
        raise self._unavailable()

    def gain_gradient_at(self, x: float, y: float, noise_var: float) -> FloatArray:
        raise self._unavailable()

    def trace_mp(self) -> float:
        raise self._unavailable()
