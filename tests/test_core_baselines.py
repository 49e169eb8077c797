"""Baselines (hazard_core.baselines, policy static | lawnmower; issue 9 item 5): the lawnmower
covers the domain within spacing / 2 under the vehicle's domain rule, boundary sensors sweep
their edge, static stays put, and both accumulate mass, report Table II's modes and die at m_max.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hazard_core.baselines import Lawnmower
from hazard_core.errors import ScenarioError
from hazard_core.guidance import Guidance
from hazard_core.policy import Mode
from hazard_core.scenario import Domain, GuidanceSpec, SensorSpec, VehicleSpec
from hazard_core.simulation import TrajectoryRecorder, simulate
from hazard_core.vehicle import Vehicle


def _distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Exact distance of each point (P, 2) to the polyline ``path`` (K, 2)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    ll = np.einsum("ij,ij->i", ab, ab)
    out = np.full(len(points), np.inf)
    for i in range(0, len(a), 256):  # chunks of segments
        aa, dd, lc = a[i:i + 256], ab[i:i + 256], ll[i:i + 256]
        rel = points[:, None, :] - aa[None, :, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(lc > 0, np.einsum("pkj,kj->pk", rel, dd) / lc, 0.0)
        t = np.clip(t, 0.0, 1.0)
        d = rel - t[..., None] * dd[None, :, :]
        out = np.minimum(out, np.sqrt(np.einsum("pkj,pkj->pk", d, d)).min(axis=1))
    return out


def _sweep(domain: Domain, start: tuple[float, float], spacing: float, v_max: float,
           dt: float, steps: int, edge: str = "interior") -> tuple[np.ndarray, np.ndarray]:
    """Drive a kinematic Vehicle (the plant's domain rule) with the lawnmower's commands;
    returns the poses (steps + 1, 2) and the commands (steps, 2)."""
    spec = SensorSpec("s", edge, start, VehicleSpec(v_max=v_max), "dirac", 0.02, GuidanceSpec())
    veh = Vehicle(spec, domain)
    lm = Lawnmower(domain, start, spacing, v_max, dt, edge)
    poses, cmds = [veh.position.copy()], []
    for _ in range(steps):
        c = np.array(lm.command(float(veh.position[0]), float(veh.position[1])))
        veh.step(c, dt)
        # the domain rule never had to cut the command: the velocity is the command
        assert_allclose(veh.velocity, c, atol=0.0)
        poses.append(veh.position.copy())
        cmds.append(c)
    return np.array(poses), np.array(cmds)


@pytest.mark.parametrize(("lx", "ly", "start", "spacing"), [
    (1.0, 1.0, (0.3913, 0.7908), 0.2),   # the paper's start, the default spacing
    (1.0, 0.8, (0.3, 0.33), 0.2),        # a start between lanes
    (2.0, 0.7, (0.0, 0.0), 0.15),        # a corner start; 0.7 / 0.15 is not whole: 5 lanes
    (1.0, 1.0, (1.0, 0.5), 1.5),         # one lane (spacing > ly), start on the right wall
])
def test_the_lawnmower_covers_the_domain(lx: float, ly: float, start: tuple[float, float],
                                         spacing: float) -> None:
    dom = Domain(lx, ly)
    v_max, dt = 0.37, 0.01
    n_lanes = int(np.ceil(ly / spacing))
    # one full cycle down and back: every lane swept twice, plus the turns and the approach
    cycle = (2 * n_lanes * lx + 2 * ly + ly) / (v_max * dt)
    poses, cmds = _sweep(dom, start, spacing, v_max, dt, int(cycle) + 10)
    assert np.all((poses >= 0.0) & (poses <= [lx, ly]))
    X, Y = np.meshgrid(np.linspace(0.0, lx, 41), np.linspace(0.0, ly, 29))
    grid = np.column_stack([X.ravel(), Y.ravel()])
    d = _distance_to_path(grid, poses)
    assert d.max() <= spacing / 2 + 1e-9
    # and spacing / 2 is the bound: the point half-way between two lanes is that far
    if n_lanes > 1:
        assert d.max() > 0.9 * (ly / n_lanes) / 2
    # it sweeps at v_max: one axis at v_max except on the approach steps
    assert np.all(np.abs(cmds) <= v_max)
    at_v_max = np.isclose(np.abs(cmds).max(axis=1), v_max)
    assert at_v_max.mean() > 0.95


@pytest.mark.parametrize("edge", ["top", "right"])
def test_a_boundary_sensor_sweeps_its_edge(edge: str) -> None:
    dom = Domain(1.0, 0.8)
    start = (0.3, 0.8) if edge == "top" else (1.0, 0.3)
    poses, _ = _sweep(dom, start, 0.2, 0.4, 0.01, 800, edge)
    axis, fixed = (0, 1) if edge == "top" else (1, 0)
    assert np.all(poses[:, fixed] == start[fixed])  # stays on its edge
    along = poses[:, axis]
    end = dom.lx if edge == "top" else dom.ly
    assert along.min() == 0.0 and along.max() == end  # end to end, both ways
    turns = np.sum(np.diff(np.sign(np.diff(along))) != 0)
    assert turns >= 2


def test_the_lawnmower_rejects_a_bad_spacing() -> None:
    with pytest.raises(ScenarioError, match=r"'sensors\.s0\.guidance\.lawnmower_spacing' = nan"):
        Lawnmower(Domain(), (0.5, 0.5), float("nan"), 0.4, 0.01,
                  key="sensors.s0.guidance.lawnmower_spacing")


# --------------------------------------------------------------------------- in the guidance


def _baseline(make_scenario: Callable[..., Any], policy: str) -> Guidance:
    return Guidance(make_scenario({
        "time": {"dt": 0.1, "t_end": 10.0},
        "guidance": {"policy": policy, "m_max": 5.0, "m_thresh": 2.5, "eps": 1.0},
        "sensors": {"s0": {"position": [0.3, 0.5], "vehicle": {"v_max": 0.4}}}}))


@pytest.mark.parametrize("policy", ["static", "lawnmower"])
def test_baselines_accumulate_report_ternary_modes_and_die(make_scenario: Callable[..., Any],
                                                           policy: str) -> None:
    # constant reading 0.65: m = 0.65 t, Table II's events at 1.5 / 0.65 and 3.5 / 0.65 s,
    # death at 5 / 0.65 s, located inside steps; no error field is needed
    g = _baseline(make_scenario, policy)
    pos = np.array([[0.3, 0.5]])
    outs = [g.update(k, pos, np.array([0.65]), None) for k in range(90)]
    ev = g.events["s0"]
    assert [e.mode for e in ev] == [Mode.NEUTRAL, Mode.AVERSE, Mode.INOPERATIVE]
    assert_allclose([e.t for e in ev], [1.5 / 0.65, 3.5 / 0.65, 5.0 / 0.65], rtol=1e-12)
    alive = [o for o in outs if o.health[0].mode is not Mode.INOPERATIVE]
    dead = [o for o in outs if o.health[0].mode is Mode.INOPERATIVE]
    assert dead and all(np.all(o.commands == 0.0) for o in dead)
    speeds = np.array([np.abs(o.commands[0]).max() for o in alive])
    if policy == "static":
        assert np.all(speeds == 0.0)
    else:  # at v_max whatever the mass: eq. (13) does not slow a baseline
        assert np.isclose(speeds, 0.4).mean() > 0.9


@pytest.mark.parametrize("policy", ["static", "lawnmower"])
def test_baselines_in_the_simulation(make_scenario: Callable[..., Any], policy: str) -> None:
    scn = make_scenario({"time": {"t_end": 2.0, "dt": 0.01},
                         "guidance": {"policy": policy, "lawnmower_spacing": 0.25},
                         "sensors": {"s0": {"position": [0.3, 0.4],
                                            "vehicle": {"v_max": 0.5}}}})
    rec = TrajectoryRecorder()
    simulate(scn, [rec])
    path = np.array([p[0] for p in rec.position])
    if policy == "static":
        assert np.all(path == [0.3, 0.4])
    else:  # lanes at 0.125, 0.375, ...: down to 0.375 first, then along x to the far wall
        lm = Lawnmower(scn.domain, (0.3, 0.4), 0.25, 0.5, 0.01)
        want = [np.array([0.3, 0.4])]
        for _ in range(len(path) - 1):
            c = np.array(lm.command(*want[-1]))
            want.append(np.clip(want[-1] + 0.01 * c, 0.0, 1.0))
        assert_allclose(path, np.array(want), atol=1e-12)
        assert path[:, 0].max() == 1.0 and np.any(path[:, 1] == 0.625)  # turned up


def test_a_restored_lawnmower_resumes_its_sweep(make_scenario: Callable[..., Any]) -> None:
    a = _baseline(make_scenario, "lawnmower")
    b = _baseline(make_scenario, "lawnmower")
    pos = np.array([[0.3, 0.5]])
    for k in range(40):  # a few lanes: positions follow the commands
        out = a.update(k, pos, np.array([0.01]), None)
        b.update(k, pos, np.array([0.01]), None)
        pos = np.clip(pos + 0.1 * out.commands, 0.0, 1.0)
    c = _baseline(make_scenario, "lawnmower")
    c.restore(json.loads(json.dumps(b.state())))
    for k in range(40, 80):
        oa = a.update(k, pos, np.array([0.01]), None)
        oc = c.update(k, pos, np.array([0.01]), None)
        np.testing.assert_array_equal(oa.commands, oc.commands)
        pos = np.clip(pos + 0.1 * oa.commands, 0.0, 1.0)
    state = c.state()
    state["sensors"]["s0"]["path"]["lane"] = 99
    with pytest.raises(ValueError, match="lawnmower state"):
        c.restore(state)
