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

    def trace_mp(self) -> float:
        MW = self._M @ self.W
        return float(self._M.multiply(self.Pi).sum() + np.sum((self.C @ self.W.T) * MW.T))

    def matrix(self) -> FloatArray:
        """P as a dense (n, n) array (for tests and diagnostics)."""
        out: FloatArray = self.Pi + self.W @ self.C @ self.W.T
        return out
