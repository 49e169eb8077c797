"""Guidance of all sensors (hazard_core.guidance): masses, located events and commands over a
run with synthetic readings, against the closed-form mass m(t) = z t of a constant reading."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hazard_core.guidance import Guidance
from hazard_core.policy import Mode

DT, V_MAX = 0.1, 0.4


def _guidance(make_scenario: Callable[..., Any], policy: str, readings: list[float],
              coupling: str = "individual") -> Guidance:
    sensors = {f"s{i}": {"position": [0.3 + 0.2 * i, 0.5], "vehicle": {"v_max": V_MAX}}
               for i in range(len(readings))}
    scn = make_scenario({"time": {"dt": DT, "t_end": 10.0},
                         "guidance": {"policy": policy, "m_max": 5.0, "m_thresh": 2.5,
                                      "eps": 1.0, "neutral": "level_set", "direction": "unit",
                                      "mass_coupling": coupling},
                         "sensors": sensors})
    return Guidance(scn)


def _error_field(g: Guidance) -> np.ndarray:
    X, Y = np.meshgrid(g.mesh.x_nodes, g.mesh.y_nodes, indexing="ij")
    return X + 2.0 * Y  # grad e = (1, 2) everywhere


def _expected_mode(policy: str, m: float) -> Mode:
    if m >= 5.0:
        return Mode.INOPERATIVE
    if policy == "binary":
        return Mode.SENSITIVE if m < 2.5 else Mode.AVERSE
    return Mode.SENSITIVE if m < 1.5 else (Mode.NEUTRAL if m <= 3.5 else Mode.AVERSE)


@pytest.mark.parametrize("policy", ["binary", "ternary"])
def test_constant_reading_events_speeds_and_death(policy: str,
                                                  make_scenario: Callable[..., Any]) -> None:
    # Z = 0.65: the trapezoid rule is exact, m(t) = 0.65 t; events at level / 0.65, none on a
    # step time (located inside steps), death at m_max / 0.65 = 7.69 s, then zero command.
    z = 0.65
    g = _guidance(make_scenario, policy, [z])
    err = _error_field(g)
    pos = np.array([[0.3, 0.5]])
    for k in range(0, 90):
        out = g.update(k, pos, np.array([z]), err)
        m = min(z * k * DT, 5.0)
        assert_allclose(out.health[0].mass, m, rtol=1e-12)
        mode = _expected_mode(policy, z * k * DT)
        assert out.health[0].mode is mode, k
        v = (1 - m / 5.0) * V_MAX / np.sqrt(5.0)  # unit law: N = (1, 2) / sqrt(5)
        expected = {Mode.SENSITIVE: (v, 2 * v), Mode.AVERSE: (-v, -2 * v),
                    Mode.NEUTRAL: (-2 * v, v),  # unit tangent (-e_y, e_x) of the level set
                    Mode.INOPERATIVE: (0.0, 0.0)}[mode]
        assert_allclose(out.commands[0], expected, rtol=1e-12, atol=1e-15)
        assert_allclose(out.gradients[0], (1.0, 2.0), rtol=1e-12)
    levels = [2.5] if policy == "binary" else [1.5, 3.5]
    modes = [Mode.AVERSE] if policy == "binary" else [Mode.NEUTRAL, Mode.AVERSE]
    events = g.events["s0"]
    assert [e.mode for e in events] == [*modes, Mode.INOPERATIVE]
    assert_allclose([e.t for e in events], [lv / z for lv in [*levels, 5.0]], rtol=1e-12)
    assert_allclose([e.m for e in events], [*levels, 5.0], rtol=1e-12)
    assert g.operative() == [False]
    assert g.meters[0].death_time == pytest.approx(5.0 / z, rel=1e-12)


def test_collective_coupling_follows_the_mean_mass(make_scenario: Callable[..., Any]) -> None:
    # Readings 0.45 and 0.85: the mean mass is 0.65 t, so both sensors switch together at
    # 1.5 / 0.65 and 3.5 / 0.65 s (before either dies: 5 / 0.85 = 5.88 s); speed per sensor.
    g = _guidance(make_scenario, "ternary", [0.45, 0.85], coupling="collective")
    err = _error_field(g)
    pos = np.array([[0.3, 0.5], [0.5, 0.5]])
    for k in range(0, 57):
        out = g.update(k, pos, np.array([0.45, 0.85]), err)
    for name in ("s0", "s1"):
        ev = g.events[name]
        assert [e.mode for e in ev] == [Mode.NEUTRAL, Mode.AVERSE]
        assert_allclose([e.t for e in ev], [1.5 / 0.65, 3.5 / 0.65], rtol=1e-12)
    m = np.array([0.45, 0.85]) * 56 * DT
    v = (1 - m / 5.0) * V_MAX / np.sqrt(5.0)
    assert_allclose(out.commands, -np.column_stack([v, 2 * v]), rtol=1e-12)


def test_nan_reading_marks_the_sensor_inoperative(make_scenario: Callable[..., Any]) -> None:
    g = _guidance(make_scenario, "ternary", [0.1])
    err = _error_field(g)
    pos = np.array([[0.3, 0.5]])
    g.update(0, pos, np.array([0.1]), err)
    out = g.update(1, pos, np.array([np.nan]), err)
    assert out.health[0].mode is Mode.INOPERATIVE
    assert np.all(out.commands == 0.0)
    assert [e.mode for e in g.events["s0"]] == [Mode.INOPERATIVE]
    with pytest.raises(ValueError, match="not after"):
        g.update(1, pos, np.array([0.1]), err)


@pytest.mark.parametrize("policy", ["binary", "ternary"])
def test_a_restored_guidance_resumes_exactly(make_scenario: Callable[..., Any],
                                             policy: str) -> None:
    """state() -> JSON -> restore() into a fresh Guidance mid-run (after the averse latch for
    one sensor, and after the other's death) continues bit for bit like the uninterrupted one,
    and a gap of missed steps is bridged by the trapezoid of the readings at its two ends."""
    import json

    readings = [0.9, 1.3]
    a = _guidance(make_scenario, policy, readings)
    err = _error_field(a)
    pos = np.array([[0.3, 0.5], [0.5, 0.5]])
    vals = np.array(readings)
    outs_a = [a.update(k, pos, vals, err) for k in range(60)]
    b = _guidance(make_scenario, policy, readings)
    for k in range(30):
        b.update(k, pos, vals, err)
    assert Mode.AVERSE in [m.mode for m in b.machines]  # the latch must survive
    c = _guidance(make_scenario, policy, readings)
    c.restore(json.loads(json.dumps(b.state())))
    outs_c = [c.update(k, pos, vals, err) for k in range(30, 60)]
    for oa, oc in zip(outs_a[30:], outs_c, strict=True):
        assert [h.mass for h in oa.health] == [h.mass for h in oc.health]
        assert [h.mode for h in oa.health] == [h.mode for h in oc.health]
        np.testing.assert_array_equal(oa.commands, oc.commands)
    assert c.events == a.events
    assert c.meters[1].alive is False and c.meters[1].m == 5.0
    # a gap: steps 31..39 never seen; the mass keeps growing across it, never resets
    d = _guidance(make_scenario, policy, readings)
    d.restore(b.state())
    out = d.update(40, pos, vals, err)
    assert out.health[0].mass == pytest.approx(b.meters[0].m + 0.9 * 11 * DT, abs=1e-12)


def test_restore_rejects_a_state_of_another_scenario(make_scenario: Callable[..., Any]) -> None:
    g = _guidance(make_scenario, "binary", [0.9])
    state = g.state()
    other = _guidance(make_scenario, "binary", [0.9, 0.9])
    with pytest.raises(ValueError, match="sensors"):
        other.restore(state)
    state["sensors"]["s0"]["m"] = 99.0
    with pytest.raises(ValueError, match=r"mass 99\.0 not in"):
        g.restore(state)
    with pytest.raises(ValueError, match="lacks"):
        g.restore({"sensors": {}})


def test_restore_accepts_a_negative_signed_mass(make_scenario: Callable[..., Any]) -> None:
    # Negative readings (the Galerkin undershoot) lower a signed dose below 0 legitimately: a
    # state with m = -2.83 is restored and the integral continues from it.
    g = _guidance(make_scenario, "ternary", [-0.5])
    err = _error_field(g)
    pos = np.array([[0.3, 0.5]])
    for k in range(5):
        g.update(k, pos, np.array([-0.5]), err)
    state = g.state()
    state["sensors"]["s0"]["m"] = -2.83
    h = _guidance(make_scenario, "ternary", [-0.5])
    h.restore(state)
    out = h.update(5, pos, np.array([-0.5]), err)
    assert out.health[0].mass == pytest.approx(-2.83 - 0.05, abs=1e-14)


def test_a_positive_dose_never_falls_and_cannot_restore_below_zero(
        make_scenario: Callable[..., Any]) -> None:
    scn = make_scenario({"time": {"dt": DT, "t_end": 10.0},
                         "guidance": {"dose": "positive", "mass_coupling": "collective"},
                         "sensors": {"s0": {"position": [0.3, 0.5]},
                                     "s1": {"position": [0.6, 0.5]}}})
    g = Guidance(scn)
    err = _error_field(g)
    pos = np.array([[0.3, 0.5], [0.6, 0.5]])
    readings = [(1.0, 0.5), (-1.0, 0.5), (-2.0, -0.5), (3.0, -1.0), (1.0, 1.0)]
    masses = [[h.mass for h in g.update(k, pos, np.array(z), err).health]
              for k, z in enumerate(readings)]
    # per step: trapezoid, or the triangle z+^2 dt / (2 |dz|) at a sign change
    want0 = np.cumsum([0.0, 0.5 * DT * 1.0 / 2.0, 0.0, 0.5 * 9.0 * DT / 5.0, 0.2])
    want1 = np.cumsum([0.0, 0.05, 0.5 * 0.25 * DT / 1.0, 0.0, 0.5 * DT / 2.0])
    assert_allclose(np.array(masses), np.column_stack([want0, want1]), rtol=1e-13, atol=1e-16)
    state = g.state()
    state["sensors"]["s0"]["m"] = -0.1
    with pytest.raises(ValueError, match=r"mass -0\.1 not in \[0, m_max\]"):
        g.restore(state)
