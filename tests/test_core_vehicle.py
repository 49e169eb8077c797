"""Vehicles (hazard_core.vehicle): edge sensors stay on their edges through a whole simulation,
the domain rule, per-axis saturation, and the inertial platform's stopping distance."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hazard_core.simulation import TrajectoryRecorder, simulate
from hazard_core.vehicle import Vehicle

LX, LY = 1.5, 0.8  # non-square, so a swapped lx/ly shows


@pytest.mark.parametrize("model", ["kinematic", "inertial"])
def test_boundary_sensors_stay_on_their_edges(model: str,
                                              make_scenario: Callable[..., Any]) -> None:
    veh = {"model": model, "v_max": 1.0, "time_constant": 0.05, "max_accel": 20.0}
    scn = make_scenario({
        "domain": {"lx": LX, "ly": LY}, "mesh": {"nx": 12, "ny": 8},
        "pde": {"diffusion_x": 0.1, "diffusion_y": 0.1,
                "source_b": "10*exp(-((x - 0.9)**2 + (y - 0.5)**2)/0.02)", "source_f": 1.0,
                "initial": "sin(pi*x/lx)*sin(pi*y/ly)"},
        "boundary": {"top": {"type": "robin", "c": -1.0}, "right": {"type": "robin", "c": -1.0}},
        "sensors": {"top": {"edge": "top", "position": [0.3, LY], "vehicle": veh},
                    "right": {"edge": "right", "position": [LX, 0.3], "vehicle": veh},
                    "mid": {"edge": "interior", "position": [0.7, 0.4], "vehicle": veh},
                    "corner": {"edge": "interior", "position": [1.45, 0.05], "vehicle": veh}},
    })
    rec = TrajectoryRecorder()
    simulate(scn, [rec], steps=100)
    P = np.array(rec.position)  # (101, 4, 2)
    assert P.shape == (101, 4, 2)
    assert np.all(P[:, 0, 1] == LY)  # exactly on y = ly at every recorded step
    assert np.all(P[:, 1, 0] == LX)  # exactly on x = lx
    assert np.all((P[..., 0] >= 0) & (P[..., 0] <= LX) & (P[..., 1] >= 0) & (P[..., 1] <= LY))
    # ... and they did move along their edges (otherwise the check above is vacuous)
    assert np.ptp(P[:, 0, 0]) > 0.01 and np.ptp(P[:, 1, 1]) > 0.01
    assert np.all(np.isfinite(np.array(rec.commands)))


def _vehicle(make_scenario: Callable[..., Any], **veh: Any) -> Vehicle:
    scn = make_scenario({"domain": {"lx": 10.0, "ly": 10.0},
                         "sensors": {"s": {"position": [0.5, 5.0], "vehicle": veh}}})
    return Vehicle(scn.sensors[0], scn.domain)


def test_kinematic_saturates_per_axis_and_holds_the_command(
        make_scenario: Callable[..., Any]) -> None:
    v = _vehicle(make_scenario, model="kinematic", v_max=0.5)
    v.step(np.array([2.0, -0.2]), 0.1)
    assert_allclose(v.velocity, [0.5, -0.2], atol=0)
    assert_allclose(v.position, [0.55, 4.98], atol=1e-15)
    v.step(np.array([np.nan, np.inf]), 0.1)  # non-finite commands are no command
    assert_allclose(v.velocity, [0.0, 0.0], atol=0)
    assert_allclose(v.position, [0.55, 4.98], atol=1e-15)


def test_wall_clamps_position_and_zeroes_the_pushing_component(
        make_scenario: Callable[..., Any]) -> None:
    scn = make_scenario({"sensors": {"s": {"position": [0.98, 0.5],
                                           "vehicle": {"v_max": 0.5}}}})
    v = Vehicle(scn.sensors[0], scn.domain)
    v.step(np.array([0.5, 0.3]), 0.1)  # would reach x = 1.03
    assert_allclose(v.position, [1.0, 0.53], atol=1e-15)
    assert_allclose(v.velocity, [0.0, 0.3], atol=0)


@pytest.mark.parametrize(("tau", "a_max"), [(0.2, 2.0), (1e-3, 2.0), (0.05, 0.5)])
def test_inertial_vehicle_cannot_stop_instantly(tau: float, a_max: float,
                                                make_scenario: Callable[..., Any]) -> None:
    dt, v_max = 0.01, 0.5
    v = _vehicle(make_scenario, model="inertial", v_max=v_max, time_constant=tau,
                 max_accel=a_max)
    for _ in range(round(10 * (tau + v_max / a_max) / dt)):  # long enough to reach v_max
        v.step(np.array([v_max, 0.0]), dt)
    assert_allclose(v.velocity, [v_max, 0.0], rtol=1e-6)
    x0, v0 = v.position[0], v.velocity[0]
    assert x0 + v0**2 / a_max < 10.0  # far from the wall: nothing but inertia stops it
    v.step(np.zeros(2), dt)
    assert v.velocity[0] > 0.0  # still moving after one zero-command step
    assert v.velocity[0] >= v0 - a_max * dt - 1e-15  # |dv| <= a_max dt
    for _ in range(5000):
        v.step(np.zeros(2), dt)
        if v.velocity[0] < 1e-12:
            break
    dist = v.position[0] - x0
    # With |dv/dt| <= a_max the stopping distance is at least v^2 / (2 a_max). Velocity is
    # piecewise linear and positions advance by the trapezoid rule, so the bound holds exactly
    # (up to round-off); when the acceleration bound is the active limit (tau -> 0) it is met
    # with equality up to one step's travel v_max dt.
    bound = v0**2 / (2 * a_max)
    assert dist >= bound - 1e-12
    if v_max / tau > 10 * a_max:
        assert_allclose(dist, bound, rtol=0, atol=v_max * dt)
    else:  # lag-limited: exponential decay travels v tau (when v/tau <= a_max)
        assert dist > bound
