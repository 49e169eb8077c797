"""The plant (hazard_core.plant): the true process with a time-dependent source converges at
the scheme's order to the exact semi-discrete solution; an inoperative sensor stops."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla
from numpy.testing import assert_allclose

from hazard_core.plant import Plant

OMEGA = 3.0


def _scenario(make_scenario: Callable[..., Any], scheme: str, dt: float) -> Any:
    return make_scenario({
        "mesh": {"nx": 6, "ny": 6},
        "pde": {"diffusion_x": 0.1, "diffusion_y": 0.1, "reaction": 0.5,
                "source_b": "1 + x*y", "source_f": f"sin({OMEGA}*t)",
                "initial": "sin(pi*x)*sin(pi*y)"},
        "time": {"t_end": 1.0, "dt": dt, "scheme": scheme},
        "sensors": {"s": {"position": [0.5, 0.5], "vehicle": {"v_max": 1e-9}}},
    })


@pytest.mark.parametrize(("scheme", "order"),
                         [("backward_euler", 1.0), ("bdf2", 2.0), ("crank_nicolson", 2.0)])
def test_plant_converges_in_time_with_a_time_dependent_source(
        scheme: str, order: float, make_scenario: Callable[..., Any]) -> None:
    # Exact semi-discrete solution of M u' = -A u + sin(w t) F by modes (A symmetric here):
    # q_i(T) = e^{-l T} q_i(0) + F_i (l sin wT - w cos wT + w e^{-l T}) / (l^2 + w^2).
    # The plant evaluates the load at the new time each step; getting that wrong would drop
    # BDF2 and CN to first order.
    errs, dts = [], [0.05, 0.025, 0.0125, 0.00625]
    for dt in dts:
        plant = Plant(_scenario(make_scenario, scheme, dt))
        disc = plant.disc
        lam, V = sla.eigh(disc.A.toarray(), disc.M.toarray())
        q0, Fm = V.T @ (disc.M @ disc.u0), V.T @ disc.F
        T = 1.0
        q = q0 * np.exp(-lam * T) + Fm * (lam * np.sin(OMEGA * T) - OMEGA * np.cos(OMEGA * T)
                                          + OMEGA * np.exp(-lam * T)) / (lam**2 + OMEGA**2)
        for _ in range(round(T / dt)):
            plant.step(np.zeros((1, 2)))
        assert_allclose(plant.t, T, rtol=1e-12)
        errs.append(disc.l2_norm(plant.u - V @ q))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.1 * order, (slope, errs)  # 10 % slack on the order


def test_inoperative_sensor_reads_nan_and_its_vehicle_stops(
        make_scenario: Callable[..., Any]) -> None:
    # The reading starts at u(0.5, 0.5) = 1 and decays slowly (D = 0.01), so with m_max = 0.05
    # the sensor dies near t = 0.05 s; afterwards readings are NaN and commands are ignored.
    scn = make_scenario({
        "pde": {"initial": "sin(pi*x)*sin(pi*y)", "diffusion_x": 0.01, "diffusion_y": 0.01},
        "guidance": {"m_max": 0.05, "m_thresh": 0.025, "eps": 0.01},
        "sensors": {"s": {"position": [0.5, 0.5], "vehicle": {"v_max": 0.5}}},
    })
    plant = Plant(scn)
    cmd = np.array([[0.3, 0.0]])
    for _ in range(10):
        plant.step(cmd)
    assert plant.alive() == [False]
    meas = plant.measurements()
    assert np.isnan(meas.values[0])
    death = plant.meters[0].death_time
    assert death is not None and 0.049 < death < 0.052  # m ~ t (decay ~0.2 %/0.01 s)
    pos = meas.positions.copy()
    plant.step(cmd)
    assert_allclose(plant.measurements().positions, pos, atol=0)
    assert np.all(plant.measurements().velocities == 0.0)


def _noisy_scenario(make_scenario: Callable[..., Any], seed: int, noise: float) -> Any:
    return make_scenario({
        "pde": {"initial": "sin(pi*x)*sin(pi*y)", "diffusion_x": 0.05, "diffusion_y": 0.05},
        "time": {"seed": seed},
        "sensors": {"clean": {"position": [0.3, 0.4]},
                    "noisy": {"position": [0.6, 0.5], "noise": noise}},
    })


def _readings(plant: Plant, steps: int) -> np.ndarray:
    cmd = np.array([[0.2, 0.1], [-0.1, 0.2]])
    out = [plant.measurements().values]
    for _ in range(steps):
        plant.step(cmd)
        out.append(plant.measurements().values)
    return np.array(out)


def test_sensor_noise_is_the_seeded_per_sensor_draw_and_nothing_else(
        make_scenario: Callable[..., Any]) -> None:
    # Each reading gets noise * N(0, 1) from default_rng([time.seed, sensor index]), one draw
    # per reading; a noise-0 sensor draws nothing and the true field is untouched.
    steps, seed, noise = 40, 11, 0.05
    noisy = Plant(_noisy_scenario(make_scenario, seed, noise))
    clean = Plant(_noisy_scenario(make_scenario, seed, 0.0))
    got, ref = _readings(noisy, steps), _readings(clean, steps)
    np.testing.assert_array_equal(got[:, 0], ref[:, 0])
    np.testing.assert_array_equal(noisy.u, clean.u)
    draws = noise * np.random.default_rng([seed, 1]).standard_normal(steps + 1)
    np.testing.assert_array_equal(got[:, 1], ref[:, 1] + draws)
    # reproducible with the same seed, different with another
    np.testing.assert_array_equal(_readings(Plant(_noisy_scenario(make_scenario, seed, noise)),
                                            steps), got)
    other = _readings(Plant(_noisy_scenario(make_scenario, seed + 1, noise)), steps)
    assert np.all(other[:, 1] != got[:, 1])


def test_exposure_meter_integrates_the_noisy_reading(make_scenario: Callable[..., Any]) -> None:
    plant = Plant(_noisy_scenario(make_scenario, 3, 0.3))
    z = _readings(plant, 30)[:, 1]
    dt = plant.dt
    assert_allclose(plant.meters[1].m, dt * (np.sum(z) - 0.5 * (z[0] + z[-1])), rtol=1e-13)
