"""The lean per-step path of the core (issue 12, point 4) gives the bits of the plain one.

Each shortcut is compared with an independent reference computed the plain way: LAPACK
``dgbtrs`` for the split triangular sweeps, ``Factorization.columns`` for the cached blocks,
the closure of ``smoothed_gradient_at`` for its written-out interior case, the list-built
stencil for the interior ``point_stencil``, the full truth for the truth given as dofs, and a
whole in-process run with every solve by ``dgbtrs`` for the run. Equality is exact
(``assert_array_equal``): the reference bag must keep replaying bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
from numpy.testing import assert_array_equal
from scipy.linalg import lapack

from hazard_core.galerkin import Discretization, Stencil, TensorMesh
from hazard_core.guidance import Guidance
from hazard_core.observer import Observer
from hazard_core.plant import Plant
from hazard_core.scenario import load_scenario
from hazard_core.simulation import simulate
from hazard_core.stepper import BLOCK_MAX_DOFS, Factorization, Injection, Integrator


def _paper_integrators(scheme: str, stabilization: str = "none") -> Integrator:
    scn = load_scenario("paper").with_overrides({"time.scheme": scheme,
                                                 "mesh.stabilization": stabilization})
    disc = Discretization(scn)
    integ = Integrator(disc.M, disc.A, scn.time.dt, scheme, disc.mass_matvec)
    integ.reset(disc.u0, disc.load(0.0))
    integ.advance(disc.load(scn.time.dt))  # BDF2 builds its backward-Euler start here
    return integ


@pytest.mark.parametrize(("scheme", "stabilization"), [
    ("bdf2", "none"), ("backward_euler", "none"), ("crank_nicolson", "none"), ("bdf2", "supg")])
def test_split_sweeps_reproduce_dgbtrs_bit_for_bit(scheme: str, stabilization: str,
                                                   rng: np.random.Generator) -> None:
    integ = _paper_integrators(scheme, stabilization)
    facs = [integ.factorization] + ([integ._start] if integ._start is not None else [])
    for fac in facs:
        assert fac.banded and fac.split_sweeps  # the paper's matrices take the fast path
        lub, piv, kl, ku = fac._band
        for scale in (1.0, 1e-9, 1e9):
            b = rng.normal(size=fac.n) * scale
            want, info = lapack.dgbtrs(lub, kl, ku, b, piv)
            assert info == 0
            assert_array_equal(fac.solve(b), want)
            assert_array_equal(fac.solve_in_place(b.copy()), want)
        # several right-hand sides stay with dgbtrs; each column has its single solve's bits
        B = rng.normal(size=(fac.n, 3))
        X = fac.solve(B)
        for j in range(3):
            assert_array_equal(X[:, j], fac.solve(np.ascontiguousarray(B[:, j])))


def test_split_sweeps_off_is_dgbtrs_and_pivoting_falls_back(rng: np.random.Generator) -> None:
    fac = _paper_integrators("bdf2").factorization
    b = rng.normal(size=fac.n)
    fast = fac.solve(b)
    fac.split_sweeps = False
    assert_array_equal(fac.solve(b), fast)
    # a matrix whose LU exchanges rows (zero diagonal) keeps dgbtrs and still solves right
    S = sp.diags([np.ones(5), np.ones(6), np.ones(5)], [-1, 0, 1], shape=(6, 6)).tolil()
    S[0, 0] = 0.0
    pivoting = Factorization(S.tocsr())
    assert pivoting.banded and not pivoting.split_sweeps
    x = rng.normal(size=6)
    np.testing.assert_allclose(pivoting.solve(S.tocsr() @ x), x, rtol=1e-12)


def test_block_is_columns_and_products_match(rng: np.random.Generator) -> None:
    disc = Discretization(load_scenario("paper"))
    fac = Integrator(disc.M, disc.A, 0.01, "bdf2").factorization
    st = disc.mesh.point_stencil(0.43, 0.57)
    blk = fac.block(st.dofs)
    assert_array_equal(blk, fac.columns(st.dofs))
    assert_array_equal(blk @ st.weights, fac.columns(st.dofs) @ st.weights)
    assert fac.block(st.dofs) is blk and not blk.flags.writeable
    solves = fac.column_solves
    assert solves == len(st.dofs) == BLOCK_MAX_DOFS
    # a Gaussian kernel's many dofs are not kept as blocks
    gauss = disc.mesh.gaussian_stencil(0.5, 0.5, 0.05, 4)
    assert len(gauss.dofs) > BLOCK_MAX_DOFS
    assert_array_equal(fac.block(gauss.dofs), fac.columns(gauss.dofs))
    assert len(fac._blocks) == 1
    # the LRU stays bounded (20 distinct elements along a line, 5 kept)
    fac.block_capacity = 5
    keys = {tuple(disc.mesh.point_stencil(float(x), 0.31).dofs.tolist())
            for x in np.linspace(0.03, 0.97, 20)}
    for key in keys:
        fac.block(np.array(key))
    assert len(keys) == 20 and len(fac._blocks) == 5


def _smoothed_reference(mesh: TensorMesh, full: np.ndarray, x: float,
                        y: float) -> tuple[float, float]:
    """smoothed_gradient_at's general (closure) branch, for every element."""
    ex, ey, s, r = mesh.locate(x, y)
    nx, ny, hx, hy = mesh.nx, mesh.ny, mesh.hx, mesh.hy

    def node_gradient(i: int, j: int) -> tuple[float, float]:
        il, ih = max(i - 1, 0), min(i + 1, nx)
        jl, jh = max(j - 1, 0), min(j + 1, ny)
        gx = (float(full[ih, j]) - float(full[il, j])) / ((ih - il) * hx)
        gy = (float(full[i, jh]) - float(full[i, jl])) / ((jh - jl) * hy)
        return gx, gy

    g00, g10 = node_gradient(ex, ey), node_gradient(ex + 1, ey)
    g01, g11 = node_gradient(ex, ey + 1), node_gradient(ex + 1, ey + 1)
    w00, w10, w01, w11 = (1 - s) * (1 - r), s * (1 - r), (1 - s) * r, s * r
    return (w00 * g00[0] + w10 * g10[0] + w01 * g01[0] + w11 * g11[0],
            w00 * g00[1] + w10 * g10[1] + w01 * g01[1] + w11 * g11[1])


def test_smoothed_gradient_interior_shortcut_is_the_general_rule(
        rng: np.random.Generator) -> None:
    mesh = TensorMesh(1.0, 1.0, 21, 21)
    full = rng.normal(size=mesh.full_shape)
    points = [(float(x), float(y)) for x, y in rng.uniform(0.0, 1.0, size=(400, 2))]
    points += [(0.0, 0.0), (1.0, 1.0), (mesh.hx, mesh.hy), (0.5, 1.0), (1.0 - 1e-12, 0.3)]
    for x, y in points:
        assert mesh.smoothed_gradient_at(full, x, y) == _smoothed_reference(mesh, full, x, y)


def test_interior_point_stencil_is_the_list_built_one(rng: np.random.Generator) -> None:
    mesh = TensorMesh(1.0, 1.0, 21, 21, frozenset(("left", "right", "bottom", "top")))
    for x, y in [*rng.uniform(0.0, 1.0, size=(300, 2)).tolist(), (0.5, 0.5),
                 (mesh.hx, 0.37), (0.02, 0.98), (0.0, 0.4)]:
        got = mesh._point_stencil(x, y)
        ex, ey, s, r = mesh.locate(x, y)
        weights = ((1 - s) * (1 - r), s * (1 - r), (1 - s) * r, s * r)
        dof = mesh.node_to_dof.reshape(-1)
        pairs = [(int(dof[n]), w) for n, w in zip(mesh._corners(ex, ey), weights, strict=True)
                 if dof[n] >= 0 and w != 0.0]
        want = Stencil(np.array([d for d, _ in pairs], dtype=np.int64),
                       np.array([w for _, w in pairs], dtype=np.float64))
        assert_array_equal(got.dofs, want.dofs)
        assert_array_equal(got.weights, want.weights)
        assert got.dofs.dtype == np.int64 and got.weights.dtype == np.float64


def test_truth_as_dofs_equals_truth_as_full_field() -> None:
    scn = load_scenario("paper")
    disc = Discretization(scn)
    plant = Plant(scn, disc)
    a, b = Observer(scn, disc), Observer(scn, disc)
    for k in range(4):
        meas = plant.measurements()
        oa = a.update(k, meas.positions, meas.values, plant.field())
        ob = b.update(k, meas.positions, meas.values, plant.u)
        assert_array_equal(oa.error, ob.error)
        assert oa.l2_error == ob.l2_error and oa.truth_norm == ob.truth_norm
        plant.step(np.array([[0.1, -0.2]]))
    with pytest.raises(ValueError, match=r"field has shape \(7,\)"):
        b.update(4, meas.positions, meas.values, np.zeros(7))


@pytest.mark.parametrize("overrides", [{}, {"sensors.sensor_0.noise": 0.01,
                                             "guidance.dose": "signed"}])
def test_in_process_run_equals_the_dgbtrs_run(overrides: dict[str, Any]) -> None:
    """300 steps of simulate() against the same loop with every single solve by dgbtrs."""
    scn = load_scenario("paper").with_overrides(overrides)
    res = simulate(scn, steps=300)
    disc = Discretization(scn)
    plant, observer, guidance = Plant(scn, disc), Observer(scn, disc), Guidance(scn, disc.mesh)
    for k in range(301):
        for integ in (plant.integrator, observer.integrator):
            for fac in (integ.factorization, integ._start):
                if fac is not None:
                    fac.split_sweeps = False
        meas = plant.measurements()
        obs = observer.update(k, meas.positions, meas.values, plant.field())
        guid = guidance.update(k, meas.positions, meas.values, obs.error)
        if k < 300:
            plant.step(guid.commands)
    assert_array_equal(res.plant.u, plant.u)
    assert_array_equal(res.observer.u_hat, observer.u_hat)
    assert res.events == guidance.events
    assert [m.m for m in res.guidance.meters] == [m.m for m in guidance.meters]


def test_guidance_outputs_keep_their_shapes() -> None:
    scn = load_scenario("paper")
    disc = Discretization(scn)
    guidance = Guidance(scn, disc.mesh)
    out = guidance.update(0, np.array([[0.3, 0.6]]), np.array([0.5]),
                          np.zeros(disc.mesh.full_shape))
    assert out.commands.shape == out.gradients.shape == (1, 2)
    assert out.commands.dtype == np.float64
    inj = Injection.empty()
    assert len(inj) == 0


def test_plant_and_observer_share_one_factorization() -> None:
    scn = load_scenario("paper")
    disc = Discretization(scn)
    plant, observer = Plant(scn, disc), Observer(scn, disc)
    assert plant.integrator.factorization is observer.integrator.factorization
    other = Discretization(scn)  # equal matrices, other objects: its own factorization
    assert Plant(scn, other).integrator.factorization is not plant.integrator.factorization
    shorter = Integrator(disc.M, disc.A, scn.time.dt / 2, "bdf2")
    assert shorter.factorization is not plant.integrator.factorization
    assert Integrator(disc.M, disc.A, scn.time.dt, "backward_euler").factorization is not (
        plant.integrator.factorization)
