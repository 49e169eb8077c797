"""Mixed guidance policy (hazard_core.policy): Tables I and II, the averse latch, directions
(eqs. (10)-(11)), the speed law (13), the velocity commands of eqs. (12)/(14), and event times
located inside a step by ModeMachine."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hazard_core.mass import MassSegment
from hazard_core.policy import (
    Mode,
    ModeMachine,
    binary_mode,
    direction,
    speed,
    ternary_mode,
    velocity_command,
)
from hazard_core.scenario import GuidanceSpec

S, N, A, X = Mode.SENSITIVE, Mode.NEUTRAL, Mode.AVERSE, Mode.INOPERATIVE
PAPER = GuidanceSpec()  # m_max = 5, m_thresh = 2.5, eps = 1 (Section VI)


# --------------------------------------------------------------------------- Tables I and II


@pytest.mark.parametrize(("m", "mode"), [
    (0.0, S), (2.4999, S), (-1.0, S),            # m_thresh - m > 0: information-sensitive
    (2.5001, A), (4.0, A), (4.9999, A),          # m_thresh - m < 0: information-averse
])
def test_table_i(m: float, mode: Mode) -> None:
    assert binary_mode(m, 2.5) is mode


def test_table_i_threshold_itself_is_averse() -> None:
    # sigma(m) = 1 - 2 H(m - m_thresh) with the documented H(0) = 1 convention.
    assert binary_mode(2.5, 2.5) is A


@pytest.mark.parametrize(("m", "mode"), [
    (0.0, S), (1.4999, S),                       # m_thresh - m > eps: sensitive
    (1.5, N), (2.0, N), (2.5, N), (3.0, N), (3.5, N),  # |m_thresh - m| <= eps: neutral
    (3.5001, A), (4.9, A),                       # m - m_thresh > eps: averse
])
def test_table_ii_from_sensitive(m: float, mode: Mode) -> None:
    assert ternary_mode(m, S, 2.5, 1.0) is mode
    assert ternary_mode(m, N, 2.5, 1.0) is mode  # sensitive <-> neutral may switch both ways


@pytest.mark.parametrize("m", [0.0, 1.0, 1.5, 2.5, 3.5])
def test_table_ii_averse_latch(m: float) -> None:
    # Section I: once averse, switching to either of the other two is not allowed.
    assert ternary_mode(m, A, 2.5, 1.0) is A


@pytest.mark.parametrize(("m_thresh", "eps"), [(2.5, 1.0), (0.75, 0.25), (3.0, 0.5), (1.0, 0.125)])
def test_table_ii_band_edges_are_neutral(m_thresh: float, eps: float) -> None:
    # |m_thresh - m| <= eps includes both edges. Dyadic values make m_thresh -/+ eps exact in
    # floating point, so the edge is hit exactly; the edges are also the ModeMachine's levels.
    machine = ModeMachine(replace(PAPER, m_max=10.0, m_thresh=m_thresh, eps=eps))
    lo, hi = machine.levels
    assert (lo, hi) == (m_thresh - eps, m_thresh + eps)
    for previous in (S, N):
        assert ternary_mode(lo, previous, m_thresh, eps) is N
        assert ternary_mode(hi, previous, m_thresh, eps) is N


def test_table_ii_just_outside_the_band_edges() -> None:
    lo, hi = 1.5, 3.5
    assert ternary_mode(math.nextafter(lo, -math.inf), S, 2.5, 1.0) is S
    assert ternary_mode(math.nextafter(hi, math.inf), N, 2.5, 1.0) is A


# --------------------------------------------------------------------------- directions, speed


@pytest.mark.parametrize("law", ["sign", "unit"])
@pytest.mark.parametrize("mode", [S, N, A])
@pytest.mark.parametrize("neutral", ["level_set", "slow"])
def test_zero_gradient_gives_zero_velocity_without_nan(law: str, mode: Mode,
                                                       neutral: str) -> None:
    spec = replace(PAPER, direction=law, neutral=neutral)
    for edge in ("interior", "top", "right"):
        cmd = velocity_command(mode, (0.0, 0.0), 1.0, spec, 0.5, edge)
        assert cmd == (0.0, 0.0)
    assert direction(0.0, 0.0, law) == (0.0, 0.0)
    assert direction(math.nan, 1.0, law) == (0.0, 0.0)


@pytest.mark.parametrize(("gx", "gy"), [(0.3, -0.7), (-2.0, 1e-3), (1e-300, 0.0)])
def test_direction_laws(gx: float, gy: float) -> None:
    assert direction(gx, gy, "sign") == (np.sign(gx), np.sign(gy))
    dx, dy = direction(gx, gy, "unit")
    assert_allclose(math.hypot(dx, dy), 1.0, rtol=1e-15)  # eq. (11): unit normal
    assert dx * gx + dy * gy > 0                          # pointing up the gradient
    assert_allclose(dx * gy - dy * gx, 0.0, atol=1e-15)   # parallel to it


@pytest.mark.parametrize("m", [0.0, 1.0, 2.5, 4.0, 4.999])
def test_speed_law_eq13(m: float) -> None:
    assert_allclose(speed(m, 5.0, 0.3), (1.0 - m / 5.0) * 0.3, rtol=1e-15)
    assert speed(m, 5.0, 0.3, alive=False) == 0.0


def test_speed_law_limits() -> None:
    assert speed(5.0, 5.0, 0.3) == 0.0
    assert speed(6.0, 5.0, 0.3) == 0.0      # never negative
    assert speed(-1.0, 5.0, 0.3) == 0.3     # never above v_max


GRAD = (0.3, -0.7)


@pytest.mark.parametrize("law", ["sign", "unit"])
def test_velocity_signs_per_mode(law: str) -> None:
    spec = replace(PAPER, direction=law, neutral="slow", neutral_speed_factor=0.2)
    m, v_max = 1.0, 0.5
    v = (1 - m / spec.m_max) * v_max
    d = np.array(direction(*GRAD, law))
    sens = np.array(velocity_command(S, GRAD, m, spec, v_max))
    avrs = np.array(velocity_command(A, GRAD, m, spec, v_max))
    slow = np.array(velocity_command(N, GRAD, m, spec, v_max))
    assert_allclose(sens, v * d, rtol=1e-15)                  # eq. (14), sigma = +1
    assert_allclose(avrs, -v * d, rtol=1e-15)                 # sigma = -1
    assert_allclose(slow, 0.2 * sens, rtol=1e-15)             # neutral "slow"
    assert np.dot(sens, GRAD) > 0 > np.dot(avrs, GRAD)
    assert velocity_command(X, GRAD, m, spec, v_max) == (0.0, 0.0)


@pytest.mark.parametrize("law", ["sign", "unit"])
@pytest.mark.parametrize("grad", [(1.0, 2.0), (0.3, -0.7), (1.0, 1.0)])
def test_neutral_level_set_moves_along_the_level_set(law: str,
                                                     grad: tuple[float, float]) -> None:
    # Section IV: the neutral sensor moves along the level set of e, i.e. perpendicular to
    # grad e, so the error it measures stays constant to first order; with nonzero speed.
    spec = replace(PAPER, direction=law, neutral="level_set")
    cmd = np.array(velocity_command(N, grad, 1.0, spec, 0.5))
    assert np.linalg.norm(cmd) > 0.1
    assert_allclose(np.dot(cmd, grad) / (np.linalg.norm(cmd) * np.linalg.norm(grad)), 0.0,
                    atol=1e-12)


def test_edge_sensors_move_along_their_edge() -> None:
    for law in ("sign", "unit"):
        spec = replace(PAPER, direction=law, neutral="level_set")
        for mode in (S, N, A):
            top = velocity_command(mode, GRAD, 1.0, spec, 0.5, "top")
            right = velocity_command(mode, GRAD, 1.0, spec, 0.5, "right")
            assert top[1] == 0.0 and top[0] != 0.0
            assert right[0] == 0.0 and right[1] != 0.0
            sigma = -1.0 if mode is A else 1.0
            assert np.sign(top[0]) == sigma * np.sign(GRAD[0])
            assert np.sign(right[1]) == sigma * np.sign(GRAD[1])
        # neutral on an edge slows down (no level set in 1D)
        top_s = velocity_command(S, GRAD, 1.0, spec, 0.5, "top")
        top_n = velocity_command(N, GRAD, 1.0, spec, 0.5, "top")
        assert_allclose(top_n, np.multiply(top_s, spec.neutral_speed_factor), rtol=1e-15)


# --------------------------------------------------------------------------- ModeMachine


def _root(seg: MassSegment, level: float) -> float:
    """Smallest tau in (0, dt] with m0 + z0 tau + (z1 - z0) tau^2 / (2 dt) = level (np.roots)."""
    a = (seg.z1 - seg.z0) / (2 * seg.dt)
    roots = np.roots([a, seg.z0, seg.m0 - level]) if a else np.array([(level - seg.m0) / seg.z0])
    real = sorted(r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-14
                  and 0 < r.real <= seg.dt)
    return float(real[0])


def test_binary_event_time_is_the_root_of_the_trapezoid_quadratic() -> None:
    seg = MassSegment(t0=1.0, dt=0.1, m0=2.3, z0=1.0, z1=5.0)
    mm = ModeMachine(replace(PAPER, policy="binary"))
    assert mm.start(2.3) is S
    events = mm.advance(seg)
    assert [e.mode for e in events] == [A]
    # 20 tau^2 + tau - 0.2 = 0  ->  tau = (sqrt(17) - 1) / 40
    assert_allclose(events[0].t, 1.0 + (math.sqrt(17.0) - 1.0) / 40.0, rtol=0, atol=1e-14)
    assert_allclose(events[0].t - 1.0, _root(seg, 2.5), atol=1e-14)
    assert events[0].m == 2.5
    assert mm.mode is A


def test_step_over_the_whole_band_gives_both_events_in_order() -> None:
    spec = replace(PAPER, eps=0.5)  # band [2, 3]
    seg = MassSegment(t0=0.7, dt=0.1, m0=1.9, z0=10.0, z1=20.0)  # m1 = 3.4
    mm = ModeMachine(spec)
    mm.start(1.9)
    events = mm.advance(seg)
    assert [e.mode for e in events] == [N, A]
    assert_allclose([e.t - 0.7 for e in events], [_root(seg, 2.0), _root(seg, 3.0)], atol=1e-14)
    assert events[0].t < events[1].t
    assert [e.m for e in events] == [2.0, 3.0]


def test_ternary_event_inside_step_then_latch_when_mass_falls_back() -> None:
    # Readings turn negative within the step: m rises above m_thresh + eps and falls back
    # below it (two roots). One averse event at the first root, and averse stays.
    seg = MassSegment(t0=2.0, dt=0.2, m0=3.3, z0=8.0, z1=-8.0)  # peak 3.7 at tau = 0.1
    assert seg.m1 < 3.5 < max(seg.at(t) for t in np.linspace(0, 0.2, 101))
    mm = ModeMachine(PAPER)
    mm.start(3.3)
    assert mm.mode is N
    events = mm.advance(seg)
    assert [e.mode for e in events] == [A]
    assert_allclose(events[0].t - 2.0, _root(seg, 3.5), atol=1e-14)
    later = MassSegment(t0=2.2, dt=0.3, m0=seg.m1, z0=-8.0, z1=-8.0)
    assert mm.advance(later) == [] and mm.mode is A
    assert later.m1 < 1.5  # back below the whole band, still averse


def test_binary_mode_machine_without_crossing_has_no_event() -> None:
    mm = ModeMachine(replace(PAPER, policy="binary"))
    mm.start(0.0)
    assert mm.advance(MassSegment(0.0, 0.1, 0.0, 1.0, 1.0)) == []
    assert mm.mode is S


def test_event_exactly_at_step_end() -> None:
    # m reaches the level exactly at tau = dt: the event is at t0 + dt.
    seg = MassSegment(t0=0.0, dt=0.5, m0=2.0, z0=1.0, z1=1.0)  # m1 = 2.5 = m_thresh
    mm = ModeMachine(replace(PAPER, policy="binary"))
    mm.start(2.0)
    events = mm.advance(seg)
    assert [(e.t, e.mode) for e in events] == [(0.5, A)]


def test_advance_until_cuts_the_step_and_kill_is_final() -> None:
    seg = MassSegment(t0=0.0, dt=1.0, m0=1.0, z0=1.0, z1=1.0)  # crosses 1.5 at tau = 0.5
    mm = ModeMachine(PAPER)
    mm.start(1.0)
    assert mm.advance(seg, until=0.4) == []
    ev = mm.kill(0.4, 1.4)
    assert (ev.t, ev.mode, ev.m) == (0.4, X, 1.4)
    assert mm.advance(MassSegment(1.0, 1.0, 1.4, 5.0, 5.0)) == [] and mm.mode is X
