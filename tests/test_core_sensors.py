"""Sensor functionals (TensorMesh.point_stencil, TensorMesh.gaussian_stencil; paper eqs. (3)-(4))
and the plant's readings."""

from __future__ import annotations

from collections.abc import Callable
from math import erf, sqrt
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.interpolate import RegularGridInterpolator

from hazard_core.galerkin import TensorMesh
from hazard_core.plant import Plant

# Mass of the 2D unit Gaussian outside the 4-sigma box: 1 - erf(4/sqrt 2)^2 = 1.27e-4. The
# stencil integrates over whole elements covering the box, so it keeps at least that much.
TAIL = 1.0 - erf(4.0 / sqrt(2.0)) ** 2


def _open_mesh(n: int = 20) -> TensorMesh:
    """Unit square without Dirichlet sides: every node is a dof (linear fields representable)."""
    return TensorMesh(1.0, 1.0, n, n, dirichlet=frozenset())


def _nodal(mesh: TensorMesh, f: Callable[[Any, Any], Any]) -> np.ndarray:
    X, Y = np.meshgrid(mesh.x_nodes, mesh.y_nodes, indexing="ij")
    return mesh.from_full(f(X, Y))


def test_point_stencil_is_the_bilinear_value(rng: np.random.Generator) -> None:
    mesh = TensorMesh(1.0, 1.0, 9, 7)  # Dirichlet all round
    u = rng.normal(size=mesh.n_dofs)
    full = mesh.to_full(u)
    for x, y in rng.uniform(0, 1, (30, 2)):
        st = mesh.point_stencil(x, y)
        assert_allclose(st.apply(u), mesh.value_at(full, x, y), atol=1e-14)
        assert len(st.dofs) <= 4 and np.all(st.weights > 0)
    assert_allclose(mesh.point_stencil(0.5, 1.0).apply(u), 0.0, atol=0)  # on a Dirichlet side


@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
def test_gaussian_weights_sum_to_one_far_from_walls(ratio: float) -> None:
    # sigma = ratio * h; the kernel is a unit-mass Gaussian, truncated (>= 4 sigma), integrated
    # by Gauss quadrature with >= 3 points per sigma: |sum - 1| <= TAIL + quadrature error.
    mesh = _open_mesh()
    st = mesh.gaussian_stencil(0.512, 0.487, ratio * mesh.hx, 4)
    assert_allclose(st.weights.sum(), 1.0, rtol=0, atol=TAIL + 1e-5)
    assert np.all(st.weights > 0)


@pytest.mark.parametrize(("x", "y", "mass"), [(0.0, 0.5, 0.5), (0.5, 1.0, 0.5), (0.0, 0.0, 0.25)])
def test_gaussian_loses_the_mass_outside_a_wall(x: float, y: float, mass: float) -> None:
    # Centred on a wall (corner), exactly half (a quarter) of the Gaussian is inside.
    mesh = _open_mesh()
    st = mesh.gaussian_stencil(x, y, 0.03, 4)
    assert_allclose(st.weights.sum(), mass, rtol=0, atol=TAIL + 1e-5)


@pytest.mark.parametrize("ratio", [2.0, 1.0, 0.5, 0.25, 0.1, 0.05, 0.02])
def test_gaussian_reading_of_a_linear_field_is_its_point_value(ratio: float) -> None:
    # f = 1 + 2x - y is represented exactly; by the kernel's symmetry int G f = f(x0) times its
    # mass, for every sigma (first moments vanish; the truncation asymmetry moves it by
    # <= TAIL * 4 sigma |grad f|). So the reading must equal f(x0) to ~2e-4 for any sigma.
    mesh = _open_mesh()
    u = _nodal(mesh, lambda X, Y: 1 + 2 * X - Y)
    x0, y0 = 0.512, 0.487
    st = mesh.gaussian_stencil(x0, y0, ratio * mesh.hx, 4)
    assert_allclose(st.apply(u), 1 + 2 * x0 - y0, rtol=0, atol=3 * TAIL)


def test_gaussian_reading_converges_to_point_value_as_sigma_shrinks() -> None:
    # Smooth field, bilinear interpolant u_h: for sigma -> 0 the reading int G_sigma u_h tends
    # to u_h(x0) (the Dirac reading). x0 is inside an element, where u_h is bilinear: the error
    # is the truncated mass (<= TAIL) once 4 sigma < the distance to the element's edges.
    mesh = _open_mesh()
    u = _nodal(mesh, lambda X, Y: np.sin(3 * X) * np.cos(2 * Y) + X * Y)
    x0, y0 = 0.512, 0.487  # 0.012 and 0.013 from the nearest element edges (h = 0.05)
    point = mesh.point_stencil(x0, y0).apply(u)
    sigmas = mesh.hx * np.array([1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01])
    errs = np.array([abs(mesh.gaussian_stencil(x0, y0, s, 4).apply(u) - point)
                     for s in sigmas])
    assert np.all(np.diff(errs[:4]) < 0), errs            # converging while sigma ~ h
    assert np.all(errs[4:] <= TAIL * abs(point) + 1e-6), errs  # and stays converged


def test_plant_reads_the_true_field_at_the_sensor(make_scenario: Callable[..., Any]) -> None:
    init = "sin(pi*x)*sin(pi*y)"
    scn = make_scenario({"pde": {"initial": init},
                         "sensors": {"d": {"position": [0.3, 0.6]},
                                     "g": {"position": [0.5, 0.5], "model": "gaussian",
                                           "sigma": 0.05}}})
    plant = Plant(scn)
    meas = plant.measurements()
    u = plant.u
    mesh = plant.disc.mesh
    assert_allclose(meas.values[0], mesh.value_at(plant.field(), 0.3, 0.6), atol=1e-15)
    assert_allclose(meas.values[1], mesh.gaussian_stencil(0.5, 0.5, 0.05, 4).apply(u),
                    atol=1e-15)
    # Independent reference for the Gaussian reading: a midpoint rule (spacing sigma / 25 over
    # the 4-sigma box) of G * u_h, with u_h evaluated by scipy's bilinear grid interpolator.
    # Differences: truncation (<= TAIL) and the midpoint rule on a kinked integrand (~1e-5).
    interp = RegularGridInterpolator((mesh.x_nodes, mesh.y_nodes), plant.field())
    sig, n = 0.05, 200
    c = 0.5 - 4 * sig + (np.arange(n) + 0.5) * (8 * sig / n)
    X, Y = np.meshgrid(c, c, indexing="ij")
    G = np.exp(-((X - 0.5) ** 2 + (Y - 0.5) ** 2) / (2 * sig**2)) / (2 * np.pi * sig**2)
    ref = np.sum(G * interp(np.stack([X, Y], axis=-1))) * (8 * sig / n) ** 2
    assert_allclose(meas.values[1], ref, rtol=0, atol=TAIL + 1e-4)
