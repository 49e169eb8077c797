"""The Luenberger observer (hazard_core.observer, paper eqs. (5)-(7)) driven by a Plant with
zero velocity commands (fixed sensors)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hazard_core.observer import Observer
from hazard_core.plant import Plant

SENSOR = (0.37, 0.58)  # inside an element, away from nodes and edges of the 12 x 12 mesh


def _fixed_sensor_scenario(make_scenario: Callable[..., Any], kappa: float,
                           scheme: str = "backward_euler", **pde: Any) -> Any:
    """Source-free diffusion (D = 0.05), u0 a smooth bump, estimator starting from 0."""
    return make_scenario({
        "mesh": {"nx": 12, "ny": 12},
        "pde": {"diffusion_x": 0.05, "diffusion_y": 0.05,
                "initial": "sin(pi*x)*sin(pi*y)*(1 + x)", **pde},
        "time": {"t_end": 2.0, "dt": 0.01, "scheme": scheme},
        "observer": {"kappa_interior": kappa},
        "sensors": {"s": {"position": list(SENSOR)}},
    })


def _run(scn: Any, steps: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """L2 error and error at the sensor per step, and the error fields (dofs)."""
    plant = Plant(scn)
    obs = Observer(scn, plant.disc)
    mesh = plant.disc.mesh
    l2, at_sensor, fields = [], [], []
    for k in range(steps + 1):
        meas = plant.measurements()
        out = obs.update(k, meas.positions, meas.values, plant.field())
        assert out.error is not None
        l2.append(out.l2_error)
        at_sensor.append(mesh.value_at(out.error, *SENSOR))
        fields.append(mesh.from_full(out.error))
        if k < steps:
            plant.step(np.zeros((1, 2)))
    return np.array(l2), np.abs(np.array(at_sensor)), fields


def test_error_obeys_the_discrete_error_equation(make_scenario: Callable[..., Any]) -> None:
    # Eq. (7) discretized by backward Euler: (M + dt (A + k q q^T)) e_{k+1} = M e_k, with q the
    # Dirac functional at the sensor. Solved densely, independently of the Woodbury path.
    scn = _fixed_sensor_scenario(make_scenario, 63.0)
    _, _, fields = _run(scn, 20)
    plant = Plant(scn)
    M, A = plant.disc.M.toarray(), plant.disc.A.toarray()
    st = plant.disc.mesh.point_stencil(*SENSOR)
    q = np.zeros(plant.disc.n)
    q[st.dofs] = st.weights
    S = M + 0.01 * (A + 63.0 * np.outer(q, q))
    e = fields[0]
    assert_allclose(e, plant.disc.u0, atol=0)  # u_hat(0) = 0
    for k in range(1, 21):
        e = np.linalg.solve(S, M @ e)
        assert_allclose(fields[k], e, rtol=0, atol=1e-12)


def test_error_decays_monotonically_and_beats_open_loop(
        make_scenario: Callable[..., Any]) -> None:
    # For symmetric positive definite A and the PSD injection, a backward-Euler step is a
    # contraction in the M-norm (e1' M e1 + dt e1'(A + K)e1 = e1' M e0), so ||e||_L2 must fall
    # strictly at every step. The open-loop error (kappa -> 0) only diffuses away.
    l2, _, _ = _run(_fixed_sensor_scenario(make_scenario, 63.0), 200)
    l2_open, _, _ = _run(_fixed_sensor_scenario(make_scenario, 1e-9), 200)
    assert np.all(np.diff(l2) < 0)
    assert l2[-1] < 0.1 * l2[0]
    assert l2[-1] < 0.5 * l2_open[-1]


@pytest.mark.parametrize("scheme", ["backward_euler", "bdf2"])
def test_larger_gain_shrinks_error_at_sensor_faster(scheme: str,
                                                    make_scenario: Callable[..., Any]) -> None:
    gains = [1e-9, 10.0, 63.0, 300.0]
    at_5, at_50 = [], []
    for kappa in gains:
        _, at_sensor, _ = _run(_fixed_sensor_scenario(make_scenario, kappa, scheme), 50)
        at_5.append(at_sensor[5])
        at_50.append(at_sensor[50])
    assert np.all(np.diff(at_5) < 0), at_5
    assert np.all(np.diff(at_50) < 0), at_50
    assert at_50[-1] < 1e-2 * at_50[0]


def test_estimator_started_at_truth_with_known_source_tracks_exactly(
        make_scenario: Callable[..., Any]) -> None:
    # u_hat(0) = u(0) and the source in the model: e solves eq. (7) with e(0) = 0, so e = 0
    # up to round-off (the readings agree with the estimate at every step).
    init = "sin(pi*x)*sin(pi*y)*(1 + x)"
    scn = make_scenario({
        "mesh": {"nx": 10, "ny": 10},
        "pde": {"diffusion_x": 0.05, "diffusion_y": 0.05, "advection_x": 1.0,
                "initial": init, "source_b": "exp(-10*((x-0.6)**2 + (y-0.3)**2))",
                "source_f": "1 + sin(5*t)"},
        "observer": {"initial": init, "model_source": True},
        "time": {"scheme": "crank_nicolson"},
    })
    l2, _, _ = _run(scn, 30)
    assert np.max(l2) < 1e-12


def test_unknown_source_leaves_an_error(make_scenario: Callable[..., Any]) -> None:
    # model_source false (the paper's f_d is a disturbance): starting from the truth, the error
    # is driven by the source alone; it must appear and grow from 0.
    init = "sin(pi*x)*sin(pi*y)"
    scn = make_scenario({"pde": {"initial": init, "source_b": 1.0, "source_f": 1.0},
                         "observer": {"initial": init, "model_source": False}})
    l2, _, _ = _run(scn, 10)
    assert l2[0] == 0.0
    assert np.all(np.diff(l2) > 0)


def test_gap_is_bridged_with_held_readings(make_scenario: Callable[..., Any]) -> None:
    scn = _fixed_sensor_scenario(make_scenario, 63.0)
    pos, val = np.array([SENSOR]), np.array([0.7])
    a, b = Observer(scn), Observer(scn)
    a.update(0, pos, val)
    b.update(0, pos, val)
    out_gap = a.update(3, pos, val)
    for k in (1, 2, 3):
        out_seq = b.update(k, pos, val)
    assert_allclose(out_gap.estimate, out_seq.estimate, atol=1e-15)
    with pytest.raises(ValueError, match="not after"):
        a.update(3, pos, val)


def test_boundary_sensor_gain_scales_with_normal_diffusion(
        make_scenario: Callable[..., Any]) -> None:
    # Module docstring: the top (right) kernel enters through the Robin flux, so the gain is
    # kappa_top * Dy (kappa_right * Dx) at the sensor.
    scn = make_scenario({
        "pde": {"diffusion_x": "1 + y", "diffusion_y": "2 + x"},
        "boundary": {"top": {"type": "robin"}, "right": {"type": "robin"}},
        "observer": {"kappa_interior": 5.0, "kappa_top": 3.0, "kappa_right": 7.0},
        "sensors": {"t": {"edge": "top", "position": [0.25, 1.0]},
                    "r": {"edge": "right", "position": [1.0, 0.5]},
                    "i": {"position": [0.5, 0.5]}},
    })
    obs = Observer(scn)
    assert_allclose(obs.gain(0, 0.25, 1.0), 3.0 * 2.25, rtol=1e-15)
    assert_allclose(obs.gain(1, 1.0, 0.5), 7.0 * 1.5, rtol=1e-15)
    assert obs.gain(2, 0.5, 0.5) == 5.0
