"""Accumulated mass (hazard_core.mass, paper eqs. (8)-(9)): trapezoid accuracy, located death
time, and the frozen mass of an inoperative sensor."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from hazard_core.mass import ExposureMeter, MassSegment


def _feed(meter: ExposureMeter, z: Callable[[float], float], dt: float, t_end: float) -> None:
    """Readings z(t_k) at the step times t_k = k dt, k = 0 .. t_end / dt."""
    for k in range(round(t_end / dt) + 1):
        meter.update(k * dt, z(k * dt))


def test_mass_is_the_time_integral_with_second_order_error() -> None:
    # Z(t) = 1 + sin t on [0, 3]: int = 3 + 1 - cos 3. By Euler-Maclaurin the composite
    # trapezoid error is (dt^2 / 12)(Z'(3) - Z'(0)) + O(dt^4): it must match that leading term
    # and shrink 4x per halving of dt.
    t_end = 3.0
    exact = t_end + 1.0 - math.cos(t_end)
    errs = []
    for dt in (0.1, 0.05, 0.025, 0.0125):
        meter = ExposureMeter(m_max=100.0)
        _feed(meter, lambda t: 1.0 + math.sin(t), dt, t_end)
        errs.append(meter.m - exact)
        # O(dt^4) / O(dt^2) remainder < 2 % at dt = 0.1
        assert_allclose(meter.m - exact, dt**2 / 12 * (math.cos(t_end) - 1.0), rtol=2e-2)
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert_allclose(ratios, 4.0, rtol=0.02)  # O(dt^4) correction: < 1 % at dt = 0.1


def test_death_time_is_the_analytic_crossing_for_a_linear_reading() -> None:
    # Z = 2t: trapezoid exact, m = t^2, and inside a step the located root is exact:
    # death at sqrt(m_max) = sqrt(2), inside the step [1.4, 1.5].
    meter = ExposureMeter(m_max=2.0)
    for k in range(30):
        t = 0.1 * k
        meter.update(t, 2.0 * t)
        if meter.alive:
            assert_allclose(meter.m, t * t, rtol=1e-12, atol=1e-15)
    assert not meter.alive and meter.indicator == 0
    assert meter.death_time is not None
    assert_allclose(meter.death_time, math.sqrt(2.0), rtol=0, atol=1e-13)


def test_death_time_for_a_smooth_reading_within_trapezoid_accuracy() -> None:
    # Z = 1 + sin t, m_max = 2.5: exact crossing t* solves t + 1 - cos t = 2.5. The located time
    # inherits the O(dt^2) mass error divided by Z(t*) ~ 1.9: |dt_err| < dt^2 / 12 * 2 / 1.9.
    t_star = brentq(lambda t: t + 1.0 - math.cos(t) - 2.5, 0.0, 3.0)
    for dt in (0.1, 0.05):
        meter = ExposureMeter(m_max=2.5)
        _feed(meter, lambda t: 1.0 + math.sin(t), dt, 3.0)
        assert meter.death_time is not None
        assert abs(meter.death_time - t_star) < dt**2 / 12 * 2 / 1.9
        assert math.floor(t_star / dt) * dt < meter.death_time  # inside the step, not rounded


def test_mass_is_frozen_at_m_max_after_death() -> None:
    meter = ExposureMeter(m_max=1.0)
    meter.update(0.0, 3.0)
    meter.update(0.5, 3.0)  # m would be 1.5: dies at 1/3 s
    assert meter.m == 1.0 and not meter.alive
    assert_allclose(meter.death_time, 1.0 / 3.0, rtol=1e-14)
    for k in range(2, 6):
        assert meter.update(0.5 * k, 10.0) is None
    assert meter.m == 1.0
    assert_allclose(meter.death_time, 1.0 / 3.0, rtol=1e-14)
    meter.kill(9.0)  # already dead: the located time stays
    assert_allclose(meter.death_time, 1.0 / 3.0, rtol=1e-14)


def test_reaching_m_max_exactly_is_death() -> None:
    # eq. (9): 1_m = 0 once m >= m_max.
    meter = ExposureMeter(m_max=1.0)
    meter.update(0.0, 2.0)
    meter.update(0.5, 2.0)
    assert not meter.alive and meter.m == 1.0 and meter.death_time == 0.5
    assert not ExposureMeter(m_max=1.0, m0=1.0).alive


def test_invalid_m_max() -> None:
    with pytest.raises(ValueError, match="m_max"):
        ExposureMeter(m_max=0.0)


@pytest.mark.parametrize(("z0", "z1"), [(1.0, 3.0), (3.0, 1.0), (2.0, 2.0), (-1.0, 5.0)])
def test_segment_is_the_integral_of_the_linear_reading(z0: float, z1: float) -> None:
    # m(t0 + tau) = m0 + int_0^tau (z0 + (z1 - z0) s / dt) ds, compared at 5 points.
    seg = MassSegment(t0=1.0, dt=0.4, m0=0.3, z0=z0, z1=z1)
    for tau in np.linspace(0.0, 0.4, 5):
        assert_allclose(seg.at(tau), 0.3 + z0 * tau + (z1 - z0) * tau**2 / 0.8, atol=1e-15)
    assert_allclose(seg.m1, seg.at(0.4), atol=1e-15)


def test_segment_crossings() -> None:
    seg = MassSegment(t0=0.0, dt=1.0, m0=0.0, z0=4.0, z1=-4.0)  # m = 4 tau - 4 tau^2, peak 1
    assert_allclose(seg.crossings(0.75), [0.25, 0.75], atol=1e-15)  # up and down again
    assert seg.crossings(1.5) == []                                 # never reached
    assert seg.crossings(-0.1) == []                                # below the whole curve
    lin = MassSegment(t0=0.0, dt=1.0, m0=0.0, z0=2.0, z1=2.0)
    assert_allclose(lin.crossings(1.0), [0.5], atol=1e-15)
    assert_allclose(lin.crossings(2.0), [1.0], atol=1e-15)
    mean = MassSegment.mean([seg, lin])
    assert (mean.m0, mean.z0, mean.z1) == (0.0, 3.0, -1.0)
