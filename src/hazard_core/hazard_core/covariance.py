"""What the guidance may ask of an estimator's error covariance P, without truth.

With the Galerkin basis phi(x) (bilinear hats on the dofs), the estimate's error variance at a
point is sigma^2(x) = phi(x)^T P phi(x) (u^2), its gradient 2 (grad phi(x))^T P phi(x) (u^2/m),
and the integrated variance is tr(M P) = integral of sigma^2 over the domain (u^2 m^2). A reading
at x with noise variance R would lower that integral by

    gain(x) = h P M P h^T / (h P h^T + R),   h = phi(x)^T (the Dirac row, eq. (4)),

the A-optimal criterion of a rank-one Kalman update. :class:`CovarianceView` is that interface;
:class:`DenseCovariance` is its exact reference implementation on a dense P, which a reduced
(low-rank, ensemble) representation must equal where it is exact.

Points follow the mesh's element rule (:meth:`TensorMesh.locate`): a point on an interior element
edge takes the element to its right / above, so gradients are the one-sided ones of that element.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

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


class DenseCovariance:
    """:class:`CovarianceView` of a dense symmetric P (n, n) with the FE mass matrix M."""

    def __init__(self, mesh: TensorMesh, P: FloatArray, M: FloatArray) -> None:
        self.mesh = mesh
        self.P = np.asarray(P, dtype=np.float64)
        self.M = np.asarray(M.toarray() if hasattr(M, "toarray") else M, dtype=np.float64)
        self._PMP: FloatArray | None = None

    def _pmp(self) -> FloatArray:
        if self._PMP is None:
            self._PMP = self.P @ self.M @ self.P
        return self._PMP

    def variance_field(self) -> FloatArray:
        return self.mesh.to_full(np.diag(self.P).copy())

    def variance_at(self, x: float, y: float) -> float:
        dofs, phi, _ = basis_at(self.mesh, x, y)
        return float(phi @ self.P[np.ix_(dofs, dofs)] @ phi)

    def variance_gradient_at(self, x: float, y: float) -> FloatArray:
        dofs, phi, grad = basis_at(self.mesh, x, y)
        out: FloatArray = 2.0 * grad.T @ (self.P[np.ix_(dofs, dofs)] @ phi)
        return out

    def gain_at(self, x: float, y: float, noise_var: float) -> float:
        dofs, phi, _ = basis_at(self.mesh, x, y)
        num = float(phi @ self._pmp()[np.ix_(dofs, dofs)] @ phi)
        den = float(phi @ self.P[np.ix_(dofs, dofs)] @ phi) + noise_var
        return num / den if den > 0.0 else 0.0

    def gain_gradient_at(self, x: float, y: float, noise_var: float) -> FloatArray:
        dofs, phi, grad = basis_at(self.mesh, x, y)
        A = self._pmp()[np.ix_(dofs, dofs)]
        B = self.P[np.ix_(dofs, dofs)]
        num, den = float(phi @ A @ phi), float(phi @ B @ phi) + noise_var
        if den <= 0.0:
            return np.zeros(2)
        out: FloatArray = (2.0 * grad.T @ (A @ phi) * den - num * 2.0 * grad.T @ (B @ phi)) \
            / den**2
        return out

    def trace_mp(self) -> float:
        return float(np.sum(self.M * self.P))
