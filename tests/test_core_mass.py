"""Accumulated mass (hazard_core.mass, paper eqs. (8)-(9)): trapezoid accuracy, located death
time, the frozen mass of an inoperative sensor, and the positive dose (the exact integral of
the clipped piecewise-linear reading, split at its zero crossings)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from hazard_core.mass import ExposureMeter, MassCurve, MassSegment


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


# --------------------------------------------------------------------------- positive dose


def _positive_integral(ts: np.ndarray, zs: np.ndarray) -> float:
    """Exact int max(z, 0) dt of the piecewise-linear reading through (ts, zs), written out
    independently of MassSegment: a trapezoid per step of one sign, the triangle
    z+^2 dt / (2 |z1 - z0|) of the positive end for a step that changes sign."""
    total = 0.0
    for t0, t1, z0, z1 in zip(ts[:-1], ts[1:], zs[:-1], zs[1:], strict=True):
        dt = t1 - t0
        if z0 >= 0 and z1 >= 0:
            total += 0.5 * dt * (z0 + z1)
        elif z0 * z1 < 0:
            zp = max(z0, z1)
            total += 0.5 * zp * zp * dt / abs(z1 - z0)
    return total


def test_positive_dose_is_the_integral_of_the_clipped_reading_and_never_falls(
        rng: np.random.Generator) -> None:
    # a reading that changes sign at many steps (the Galerkin undershoot of a parked sensor)
    dt = 0.05
    ts = dt * np.arange(81)
    zs = rng.normal(0.2, 1.0, size=ts.size)
    assert np.sum(zs[:-1] * zs[1:] < 0) > 10
    pos, signed = ExposureMeter(m_max=1e3, positive=True), ExposureMeter(m_max=1e3)
    ms = []
    for t, z in zip(ts, zs, strict=True):
        pos.update(float(t), float(z))
        signed.update(float(t), float(z))
        ms.append(pos.m)
    assert np.all(np.diff(ms) >= 0.0)
    assert_allclose(pos.m, _positive_integral(ts, zs), rtol=1e-13)
    assert_allclose(signed.m, np.sum(0.5 * dt * (zs[:-1] + zs[1:])), rtol=1e-12)
    assert signed.m < pos.m
    assert pos.last_z == zs[-1]  # the raw reading, for the next step's zero crossing


def test_positive_dose_of_one_sign_change_step() -> None:
    # z: 2 at t = 0, -2 at t = 1: the positive part is the triangle of area 0.5 (crossing at
    # 0.5); the signed integral is 0. Reversed (-1 -> 3), the area is 3^2 / (2 * 4) = 1.125.
    down = ExposureMeter(m_max=10.0, positive=True)
    down.update(0.0, 2.0)
    seg = down.update(1.0, -2.0)
    assert isinstance(seg, MassCurve)
    assert [p.dt for p in seg.pieces] == [0.5, 0.5]
    assert down.m == 0.5
    assert_allclose([seg.at(tau) for tau in (0.25, 0.5, 0.75, 1.0)],
                    [2 * 0.25 - 2 * 0.25**2, 0.5, 0.5, 0.5], atol=1e-15)
    up = ExposureMeter(m_max=10.0, positive=True)
    up.update(0.0, -1.0)
    up.update(1.0, 3.0)
    assert_allclose(up.m, 1.125, rtol=1e-15)
    flat = ExposureMeter(m_max=10.0, positive=True)
    flat.update(0.0, -1.0)
    flat.update(1.0, -3.0)
    assert flat.m == 0.0


def test_positive_dose_event_roots_are_exact() -> None:
    # z0 = 4, z1 = -4, dt = 1: m = 4 tau - 4 tau^2 up to tau_c = 0.5 (m = 1), then flat. The
    # signed curve falls back through 0.75 at tau = 0.75; the positive one never falls.
    signed = MassSegment(t0=0.0, dt=1.0, m0=0.0, z0=4.0, z1=-4.0)
    seg = signed.clipped()
    assert isinstance(seg, MassCurve)
    assert_allclose(signed.crossings(0.75), [0.25, 0.75], atol=1e-15)
    assert_allclose(seg.crossings(0.75), [0.25], atol=1e-15)
    assert_allclose(seg.crossings(1.0), [0.5], atol=1e-15)  # reached at the split, once
    assert seg.crossings(1.5) == []
    # death inside the rising piece: z -1 -> 3 over dt = 1, tau_c = 0.25, then
    # m = 2 (tau - 0.25)^2 = 1 at tau = 0.25 + sqrt(0.5)
    meter = ExposureMeter(m_max=1.0, positive=True)
    meter.update(0.0, -1.0)
    meter.update(1.0, 3.0)
    assert not meter.alive and meter.m == 1.0
    assert meter.death_time is not None
    assert_allclose(meter.death_time, 0.25 + math.sqrt(0.5), rtol=0, atol=1e-15)


def test_mass_curve_mean_is_the_mean_of_the_curves() -> None:
    # collective coupling with a positive dose: the mean of a split curve and a plain segment,
    # compared pointwise with the mean of the two curves, and its crossing with brentq's.
    a = MassSegment(t0=2.0, dt=0.1, m0=1.0, z0=3.0, z1=-1.0).clipped()
    b = MassSegment(t0=2.0, dt=0.1, m0=0.5, z0=1.0, z1=2.0).clipped()
    c = MassSegment(t0=2.0, dt=0.1, m0=0.2, z0=-2.0, z1=1.0).clipped()
    mean = MassCurve.mean([a, b, c])
    taus = np.linspace(0.0, 0.1, 41)
    assert_allclose([mean.at(t) for t in taus],
                    [(a.at(t) + b.at(t) + c.at(t)) / 3 for t in taus], atol=1e-15)
    level = 0.5 * (mean.at(0.0) + mean.m1)
    root = brentq(lambda t: mean.at(t) - level, 0.0, 0.1, xtol=1e-16)
    assert_allclose(mean.crossings(level), [root], atol=1e-14)
    plain = [MassSegment(0.0, 1.0, 0.0, 1.0, 2.0), MassSegment(0.0, 1.0, 1.0, 3.0, 0.0)]
    assert MassCurve.mean(list(plain)) == MassSegment.mean(plain)  # bit for bit as before
