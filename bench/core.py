"""Benchmark of the numerical core: one simulation step, the sparse solve, a large scenario.

Run from the repository root (no install needed; ``src/hazard_core``, ``src/hazard_msgs_py`` and
``src/hazard_bringup`` are put on ``sys.path`` when not importable; nothing imports ROS)::

    python bench/core.py            # table + one JSON line (the last line of the output)
    python bench/core.py --profile  # also a cProfile of the paper step, per-step microseconds

A *step* is one iteration of the loop in :func:`hazard_core.simulation.simulate`: the plant's
measurements, ``Observer.update`` with the true field (as dofs, as ``simulate`` passes it),
``Guidance.update`` and ``Plant.step``.

* paper: ``load_scenario("paper")`` (ternary, 21 x 21 elements, 400 dofs, one Dirac sensor).
  Two throw-away loops of ``--warmup`` steps warm the interpreter and the allocator; then a
  fresh loop runs steps k = 0..N+1 and steps 2..N+1 are timed one by one with
  ``time.perf_counter_ns`` in 10 chunks (k = 0 is the observer's reset, k = 1 BDF2's
  backward-Euler start). N = 1000 is the paper's horizon. ``paper_step_best_us`` is the
  smallest chunk median, the figure least touched by other jobs on a loaded machine.
* large: the paper PDE on 100 x 100 elements (9801 dofs) with 8 interior Dirac sensors
  ``sensor_0..sensor_7`` on a 4 x 2 grid. It runs in a fresh subprocess so that its peak RSS
  (``ru_maxrss``) is its own: ``--large-warmup`` untimed steps, then ``--large-steps`` timed.
* variance guidance: ``Guidance.update`` alone with ``guidance.information: variance`` on the
  paper scenario, fed by the Kalman filter's covariance view: ``variance_guidance_step_us``.
* compare: the policy study (:mod:`hazard_core.compare`) in-process with one worker,
  ``--compare-scenarios`` random scenarios plus the paper's, every configuration, the paper's
  mesh and 10 s: ``compare_scenarios_per_s`` (a scenario = all its configurations' runs).
* kalman: ``Observer.update`` of the paper scenario with ``observer.kind: kalman`` (400 states,
  the default reduced covariance), in the paper loop: ``--kalman-warmup`` steps untimed (the
  start's transient), then ``--kalman-steps`` timed; the dense reference filter is timed over
  a tenth as many steps (``kalman_dense_step_us``).
* solve: one ``splu(...).solve(b)`` of the main implicit matrix (BDF2: 1.5 M + dt A) of the
  same scenario, timed one by one the same way; ``step_to_solve_ratio`` = paper step / solve.
  Also the core's own solve of it (``Factorization.solve``: two BLAS triangular sweeps) and
  LAPACK ``dgbtrs``; ``step_in_core_solves`` = paper step / core solve (the floor is ~2).
* baseline (same run): a second paper loop, interleaved chunk by chunk with the first, whose
  single solves go through ``dgbtrs`` (``Factorization.split_sweeps = False``, the path before
  issue 12; the same bits, checked): ``paper_step_dgbtrs_us`` and ``paper_step_vs_dgbtrs``.
* sensors16: ``bench/load.py``'s 16 sensors on 60 x 60 elements (binary policy) stepped
  in-process by the same loop: ``sensors16_inprocess_step_ms``.

Figures are medians (plus p90) of per-step times; the garbage collector stays enabled, as in
a real run. The last output line is a JSON object with every figure and goal flag.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import json
import math
import os
import platform
import pstats
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

# not installed: the source tree (pure Python; hazard_bringup.cli only for with_sensors)
if importlib.util.find_spec("hazard_core") is None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "hazard_core"))
if importlib.util.find_spec("hazard_msgs_py") is None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "hazard_msgs_py"))
if importlib.util.find_spec("hazard_bringup") is None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "hazard_bringup"))

import numpy as np
import scipy
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hazard_bringup.cli import with_sensors  # no ROS import: the scenario of bench/load.py
from hazard_core.galerkin import Discretization
from hazard_core.guidance import Guidance
from hazard_core.observer import Observer
from hazard_core.plant import Plant, sensor_stencil
from hazard_core.scenario import Scenario, load_scenario
from hazard_core.stepper import Factorization, Injection
from report import rounded, table  # bench/report.py (the script's folder is on sys.path)

GOALS = {  # figure -> (goal, unit); every goal is an upper bound
    "paper_step_us": (100.0, "us"),
    "large_step_ms": (5.0, "ms"),
    "large_peak_rss_mb": (400.0, "MB"),
    "kalman_step_us": (1000.0, "us"),
}
PHASES = ("measurements", "observer", "guidance", "plant")
LARGE_N = 100
LARGE_SENSORS = 8


# --------------------------------------------------------------------------- the loop


class Loop:
    """The body of ``simulate``'s loop, one call per step, with per-phase timestamps."""

    def __init__(self, scenario: Scenario) -> None:
        disc = Discretization(scenario)
        self.disc = disc
        self.plant = Plant(scenario, disc)
        self.observer = Observer(scenario, disc)
        self.guidance = Guidance(scenario, disc.mesh)
        self.k = 0

    def step(self) -> tuple[int, int, int, int, int]:
        """One iteration at step k (then k += 1); returns five perf_counter_ns stamps."""
        clock = time.perf_counter_ns
        plant, k = self.plant, self.k
        t0 = clock()
        meas = plant.measurements()
        truth = plant.u  # as simulate: the dofs, not the full field
        t1 = clock()
        obs = self.observer.update(k, meas.positions, meas.values, truth)
        t2 = clock()
        assert obs.error is not None
        guid = self.guidance.update(k, meas.positions, meas.values, obs.error)
        t3 = clock()
        plant.step(guid.commands)
        t4 = clock()
        self.k = k + 1
        return t0, t1, t2, t3, t4

    def run(self, steps: int) -> dict[str, np.ndarray]:
        """``steps`` timed steps: ns per step (``total``) and per phase."""
        stamps = np.array([self.step() for _ in range(steps)], dtype=np.int64)
        d = np.diff(stamps, axis=1)
        out = {name: d[:, i] for i, name in enumerate(PHASES)}
        out["total"] = stamps[:, -1] - stamps[:, 0]
        return out

    def factorizations(self) -> list[Factorization]:
        """Every factorization the step solves with (plant and observer, BDF2's start)."""
        out: dict[int, Factorization] = {}
        for integ in (self.plant.integrator, self.observer.integrator):
            for fac in (integ.factorization, integ._start):
                if fac is not None:
                    out[id(fac)] = fac
        return list(out.values())

    def column_solves(self) -> int:
        """Columns of S^-1 solved for by the main factorization (the plant and the observer
        share it, ``stepper.shared_factorization``; only the observer's injection asks)."""
        facs = {id(f): f for f in (self.observer.integrator.factorization,
                                   self.plant.integrator.factorization)}
        return sum(f.column_solves for f in facs.values())

    def alive(self) -> int:
        return sum(self.plant.alive())


def time_solve(plant: Plant, reps: int, seed: int = 0) -> np.ndarray:
    """ns per SuperLU ``solve(b)`` of the main implicit (BDF2) matrix, ``reps`` times (after
    10 untimed). The baseline is always SuperLU (scipy's sparse LU), whatever solver the core
    picks for that matrix, so the ratio shows what the core adds over one sparse solve."""
    integ = plant.integrator
    lu = spla.splu(sp.csc_matrix(1.5 * integ.M + integ.dt * integ.A),
                   permc_spec="MMD_AT_PLUS_A")
    b = np.random.default_rng(seed).standard_normal(plant.integrator.n)
    clock = time.perf_counter_ns
    for _ in range(10):
        lu.solve(b)
    out = np.empty(reps, dtype=np.int64)
    for i in range(reps):
        t0 = clock()
        lu.solve(b)
        out[i] = clock() - t0
    return out


def stats(ns: np.ndarray, scale: float) -> dict[str, float]:
    """Median / p90 / min / mean of ``ns`` divided by ``scale`` (1e3: us, 1e6: ms)."""
    v = ns.astype(np.float64) / scale
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90)),
            "min": float(v.min()), "mean": float(v.mean())}


# --------------------------------------------------------------------------- scenarios


def large_scenario(base: Scenario | None = None) -> Scenario:
    """The paper PDE on LARGE_N x LARGE_N elements with 8 interior sensors on a 4 x 2 grid."""
    base = base or load_scenario("paper")
    template = base.to_dict()["sensors"]["sensor_0"]
    dom = base.domain
    sensors: dict[str, Any] = {}
    for i in range(LARGE_SENSORS):
        spec = json.loads(json.dumps(template))
        spec["position"] = [dom.lx * (0.2 + 0.2 * (i % 4)), dom.ly * (0.3 + 0.4 * (i // 4))]
        sensors[f"sensor_{i}"] = spec
    return base.with_overrides({"name": "bench_large", "mesh.nx": LARGE_N,
                                "mesh.ny": LARGE_N, "sensors": sensors})


def time_core_solve(plant: Plant, reps: int, split: bool, seed: int = 0) -> np.ndarray:
    """ns per ``Factorization.solve(b)`` of the main implicit matrix as the core does it
    (``split``: the two BLAS sweeps) or by LAPACK ``dgbtrs`` (``split=False``, the path before
    issue 12), ``reps`` times after 10 untimed."""
    fac = plant.integrator.factorization
    keep = fac.split_sweeps
    fac.split_sweeps = split and keep
    b = np.random.default_rng(seed).standard_normal(fac.n)
    clock = time.perf_counter_ns
    try:
        for _ in range(10):
            fac.solve(b)
        out = np.empty(reps, dtype=np.int64)
        for i in range(reps):
            t0 = clock()
            fac.solve(b)
            out[i] = clock() - t0
    finally:
        fac.split_sweeps = keep
    return out


def bench_paper(steps: int, warmup: int, solve_reps: int, rounds: int = 10) -> dict[str, Any]:
    """Paper steps, timed one by one, in ``rounds`` chunks. Between the chunks, in the same
    process and on the same states: the same steps with the banded solves by LAPACK
    ``dgbtrs`` (``Factorization.split_sweeps = False``: the baseline, the same bits), and
    bursts of single solves (SuperLU, the core's, dgbtrs). All see the same machine, so the
    ratios stay fair under a varying load; ``best`` is the smallest chunk median (the
    figure least touched by other jobs)."""
    sc = load_scenario("paper")
    Loop(sc).run(warmup)
    Loop(sc).run(warmup)
    loop, base = Loop(sc), Loop(sc)
    for lp in (loop, base):
        lp.step()  # k = 0: the observer's reset, not a regular step
        lp.step()  # k = 1: BDF2's backward-Euler start (its factorization exists from here)
    for fac in base.factorizations():
        fac.split_sweeps = False
    solver = Plant(sc)
    chunks: list[dict[str, np.ndarray]] = []
    base_chunks: list[dict[str, np.ndarray]] = []
    solves: dict[str, list[np.ndarray]] = {"superlu": [], "core": [], "dgbtrs": []}
    per = max(1, solve_reps // rounds)
    for r in range(rounds):
        n_r = steps * (r + 1) // rounds - steps * r // rounds
        chunks.append(loop.run(n_r))
        base_chunks.append(base.run(n_r))
        solves["superlu"].append(time_solve(solver, per, seed=r))
        solves["core"].append(time_core_solve(solver, per, True, seed=r))
        solves["dgbtrs"].append(time_core_solve(solver, per, False, seed=r))
    t = {key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]}
    tb = np.concatenate([c["total"] for c in base_chunks])
    if not np.array_equal(loop.plant.u, base.plant.u) or not np.array_equal(
            loop.observer.u_hat, base.observer.u_hat):
        raise SystemExit("bench: the split-sweep and dgbtrs steps gave different bits")
    return {"n_dofs": loop.disc.n, "sensors": len(sc.sensors), "steps": steps,
            "step_us": stats(t["total"], 1e3),
            "step_best_us": min(float(np.median(c["total"])) for c in chunks) / 1e3,
            "phase_us": {p: stats(t[p], 1e3)["median"] for p in PHASES},
            "dgbtrs_step_us": stats(tb, 1e3),
            "split": all(f.split_sweeps for f in loop.factorizations()),
            "solve_us": stats(np.concatenate(solves["superlu"]), 1e3),
            "core_solve_us": stats(np.concatenate(solves["core"]), 1e3),
            "dgbtrs_solve_us": stats(np.concatenate(solves["dgbtrs"]), 1e3),
            "column_solves": loop.column_solves(), "alive_end": loop.alive()}


def sensors16_scenario() -> Scenario:
    """``bench/load.py``'s sensors16 (issue 12's "16 sensors, 60 x 60"): the paper scenario on
    60 x 60 elements (3481 states), ``--policy binary``, ``--sensors 16`` (the paper's sensor
    and 15 copies on a circle, ``hazard_bringup.cli.with_sensors``)."""
    base = load_scenario("paper").with_overrides({"mesh.nx": 60, "mesh.ny": 60})
    return with_sensors(base.with_policy("binary"), 16)


def bench_sensors16(steps: int, warmup: int) -> dict[str, Any]:
    """The sensors16 scenario in-process (this module's Loop, as ``simulate``): ``warmup``
    untimed steps, then ``steps`` timed one by one (ms)."""
    sc = sensors16_scenario()
    loop = Loop(sc)
    loop.run(warmup + 1)
    t = loop.run(steps)
    return {"n_dofs": loop.disc.n, "sensors": len(sc.sensors), "steps": steps,
            "step_ms": stats(t["total"], 1e6),
            "phase_ms": {p: stats(t[p], 1e6)["median"] for p in PHASES},
            "banded": loop.plant.integrator.factorization.banded}


def bench_large(steps: int, warmup: int, solve_reps: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    sc = large_scenario()
    loop = Loop(sc)
    build_s = time.perf_counter() - t0
    loop.run(warmup + 1)
    cols_before = loop.column_solves()
    rounds = 4
    chunks, solves = [], []
    for r in range(rounds):
        chunks.append(loop.run(steps * (r + 1) // rounds - steps * r // rounds))
        solves.append(time_solve(loop.plant, max(1, solve_reps // rounds), seed=r))
    t = {key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]}
    solve = np.concatenate(solves)
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return {"n_dofs": loop.disc.n, "sensors": len(sc.sensors), "steps": steps,
            "build_s": build_s, "step_ms": stats(t["total"], 1e6),
            "phase_ms": {p: stats(t[p], 1e6)["median"] for p in PHASES},
            "solve_ms": stats(solve, 1e6), "column_solves": loop.column_solves(),
            "column_solves_timed": loop.column_solves() - cols_before,
            "alive_end": loop.alive(), "peak_rss_mb": rss_kb / 1024.0}


def run_large_child(args: argparse.Namespace) -> dict[str, Any]:
    """bench_large in a fresh interpreter; its own peak RSS."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--large-child",
           "--large-steps", str(args.large_steps), "--large-warmup", str(args.large_warmup)]
    env = dict(os.environ)
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.large_timeout,
                              env=env, check=False)
    except subprocess.TimeoutExpired:
        raise SystemExit(f"bench: the large-scenario subprocess did not finish within "
                         f"--large-timeout {args.large_timeout:g} s (a loaded machine? "
                         "give it more)") from None
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"large-scenario subprocess failed (exit {proc.returncode})")
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


# --------------------------------------------------------------------------- profile


def profile_paper(steps: int, warmup: int, top: int) -> list[dict[str, Any]]:
    """cProfile of ``steps`` paper steps (after warm-up); top functions by own time."""
    sc = load_scenario("paper")
    Loop(sc).run(warmup)
    loop = Loop(sc)
    loop.step()
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(steps):
        loop.step()
    prof.disable()
    st = pstats.Stats(prof)
    raw: dict[Any, Any] = st.stats  # type: ignore[attr-defined]
    rows = []
    for (file, line, func), (_cc, nc, tt, ct, _callers) in raw.items():
        where = f"{Path(file).name}:{line}" if line else file
        rows.append({"function": f"{func} ({where})", "calls_per_step": nc / steps,
                     "own_us": 1e6 * tt / steps, "cum_us": 1e6 * ct / steps})
    rows.sort(key=lambda r: -r["own_us"])
    total = sum(r["own_us"] for r in rows)
    print(f"\ncProfile of {steps} paper steps: {total:.1f} us/step under the profiler "
          f"(profiler overhead inflates small calls)")
    print(f"{'own us':>8} {'cum us':>8} {'calls':>6}  function")
    for r in rows[:top]:
        print(f"{r['own_us']:8.1f} {r['cum_us']:8.1f} {r['calls_per_step']:6.1f}  "
              f"{r['function']}")
    by_cum = sorted(rows, key=lambda r: -r["cum_us"])
    print(f"\ntop {top} by cumulative time (us/step):")
    for r in by_cum[:top]:
        print(f"{r['cum_us']:8.1f} {r['calls_per_step']:6.1f}  {r['function']}")
    return rows[:top]


def time_call(f: Callable[[], object], reps: int = 1000, rounds: int = 3) -> float:
    """us of ``f()``: the smallest of ``rounds`` medians of ``reps`` calls (each after 20
    untimed), so a burst of load from other processes does not decide the figure."""
    clock = time.perf_counter_ns
    best = math.inf
    for _ in range(rounds):
        for _ in range(20):
            f()
        out = np.empty(reps, dtype=np.int64)
        for i in range(reps):
            t0 = clock()
            f()
            out[i] = clock() - t0
        best = min(best, float(np.median(out)) / 1e3)
    return best


def components_paper(warmup: int) -> dict[str, float | None]:
    """us (best of 3 medians) of the calls a paper step is made of, one at a time and without
    the profiler's overhead, on the state reached after ``warmup`` steps. A call whose API has
    changed is reported as None rather than failing the benchmark."""
    sc = load_scenario("paper")
    loop = Loop(sc)
    for _ in range(max(warmup, 2)):
        loop.step()
    plant, obs, disc = loop.plant, loop.observer, loop.disc
    meas = plant.measurements()
    truth = plant.field()
    u = plant.u.copy()
    x, y = (float(v) for v in meas.positions[0])
    spec = sc.sensors[0]
    inj = obs.injection(meas.positions, meas.values)
    integ = obs.integrator
    fac = plant.integrator.factorization
    lu = spla.splu(sp.csc_matrix(1.5 * integ.M + integ.dt * integ.A), permc_spec="MMD_AT_PLUS_A")
    veh = plant.vehicles[0]

    def dgbtrs() -> None:
        keep, fac.split_sweeps = fac.split_sweeps, False
        fac.solve(u)
        fac.split_sweeps = keep
    cmd = np.array([0.1, -0.1])

    def vehicle_step() -> None:
        pos, vel = veh.position, veh.velocity
        veh.step(cmd, plant.dt)
        veh.position, veh.velocity = pos, vel

    def advance(injection: Injection | None) -> Callable[[], None]:
        def f() -> None:  # one observer step, then its state put back
            state = (integ.u, integ._u_prev, integ._g, integ._inj, integ.steps)
            integ.advance(disc.load(0.5, source=False), injection)
            integ.u, integ._u_prev, integ._g, integ._inj, integ.steps = state
        return f

    calls: dict[str, Callable[[], object]] = {
        f"Factorization.solve (n={disc.n}, the core's)": lambda: fac.solve(u),
        "  the same by dgbtrs": dgbtrs,
        f"SuperLU.solve (n={disc.n})": lambda: lu.solve(u),
        "Integrator.advance, 1-sensor Woodbury": advance(inj),
        "Integrator.advance, no injection": advance(None),
        "Factorization.columns (cached)": lambda: integ.factorization.columns(inj.stencils[0].dofs),
        "Factorization.block (cached)": lambda: integ.factorization.block(inj.stencils[0].dofs),
        "Discretization.load(t)": lambda: disc.load(0.5),
        "Discretization.load(t, source=False)": lambda: disc.load(0.5, source=False),
        "pde.source_f.scalar(t) (a constant)": lambda: disc.source_f.scalar(t=0.5),
        "Discretization.l2_norm (x3 per step)": lambda: disc.l2_norm(u),
        "M @ u (scipy csr)": lambda: disc.M @ u,
        "mesh.to_full (x3 per step)": lambda: disc.mesh.to_full(u),
        "sensor_stencil (x2 per step)": lambda: sensor_stencil(disc, spec, x, y),
        "Observer.injection": lambda: obs.injection(meas.positions, meas.values),
        "Plant.measurements": plant.measurements,
        "Vehicle.step": vehicle_step,
        "mesh.gradient_at": lambda: disc.mesh.gradient_at(truth, x, y),
    }
    out: dict[str, float | None] = {}
    for name, f in calls.items():
        try:
            out[name] = time_call(f)
        except Exception:  # the API changed under the benchmark
            out[name] = None
    return out


def bench_kalman(steps: int, warmup: int) -> dict[str, Any]:
    """Kalman ``Observer.update`` per step (us) in the paper loop, reduced and dense."""
    sc = load_scenario("paper").with_overrides({"observer.kind": "kalman"})
    out: dict[str, Any] = {}
    for representation, n_steps in (("reduced", steps), ("dense", max(10, steps // 10))):
        disc = Discretization(sc)
        plant, guidance = Plant(sc, disc), Guidance(sc, disc.mesh)
        observer = Observer(sc, disc, representation=representation)
        times = []
        for k in range(warmup + n_steps + 1):
            meas = plant.measurements()
            t0 = time.perf_counter_ns()
            obs = observer.update(k, meas.positions, meas.values, plant.field())
            times.append(time.perf_counter_ns() - t0)
            assert obs.error is not None
            plant.step(guidance.update(k, meas.positions, meas.values, obs.error).commands)
        out[representation] = stats(np.array(times[warmup + 1:]), 1e3)
        out["n_dofs"] = disc.n
    return out


def bench_variance_guidance(steps: int, warmup: int = 20) -> dict[str, Any]:
    """us per ``Guidance.update`` with ``guidance.information: variance`` on the paper
    scenario, fed by the Kalman estimator's covariance view (``observer.kind: kalman``, its
    default reduced representation; reading noise 0.01): the footprint-averaged gradient of
    sigma^2 (16 variance evaluations) plus the mass and mode machine. Only the guidance call is
    timed, one by one, after ``warmup`` steps; the loop around it is the in-process one."""
    sc = load_scenario("paper").with_overrides({
        "guidance.information": "variance", "observer.kind": "kalman",
        "sensors.sensor_0.noise": 0.01})
    disc = Discretization(sc)
    plant, observer, guidance = Plant(sc, disc), Observer(sc, disc), Guidance(sc, disc.mesh)
    clock = time.perf_counter_ns
    out = np.empty(steps, dtype=np.int64)
    view = ""
    for k in range(warmup + steps):
        meas = plant.measurements()
        obs = observer.update(k, meas.positions, meas.values, plant.field())
        view = type(obs.covariance).__name__
        t0 = clock()
        guid = guidance.update(k, meas.positions, meas.values, obs.error,
                               covariance=obs.covariance)
        if k >= warmup:
            out[k - warmup] = clock() - t0
        plant.step(guid.commands)
    return {"step_us": stats(out, 1e3), "view": view}


# --------------------------------------------------------------------------- report


def bench_compare(scenarios: int) -> dict[str, Any]:
    """The policy study (hazard_core.compare) in this process, one worker: ``scenarios``
    random scenarios plus the paper's, every configuration on each, on the paper's mesh and
    10 s. ``scenarios_per_s`` counts a scenario as all of its configurations' runs."""
    from hazard_core.compare import Study, run_study

    study = Study(scenarios=scenarios, resamples=200)
    tasks = study.tasks(load_scenario("paper"))
    t0 = time.perf_counter()
    run_study(study, tasks)
    wall = time.perf_counter() - t0
    n = scenarios + 1
    return {"scenarios": n, "configs": len(study.run_configs), "wall_s": wall,
            "scenarios_per_s": n / wall, "run_s": wall / len(tasks)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="timed paper steps")
    ap.add_argument("--warmup", type=int, default=100, help="paper warm-up steps")
    ap.add_argument("--large-steps", type=int, default=200, help="timed large steps")
    ap.add_argument("--large-warmup", type=int, default=10, help="large warm-up steps")
    ap.add_argument("--large-timeout", type=float, default=600.0,
                    help="s to wait for the large scenario's subprocess (default 600)")
    ap.add_argument("--solve-reps", type=int, default=2000, help="timed solves (paper)")
    ap.add_argument("--compare-scenarios", type=int, default=1,
                    help="random scenarios of the timed policy study (plus the paper's)")
    ap.add_argument("--sensors16-steps", type=int, default=200,
                    help="timed steps of the 16-sensor 60 x 60 scenario")
    ap.add_argument("--sensors16-warmup", type=int, default=20,
                    help="its untimed warm-up steps")
    ap.add_argument("--kalman-steps", type=int, default=300, help="timed Kalman steps")
    ap.add_argument("--kalman-warmup", type=int, default=100, help="Kalman warm-up steps")
    ap.add_argument("--profile", action="store_true", help="also cProfile the paper step")
    ap.add_argument("--top", type=int, default=10, help="functions in the profile")
    ap.add_argument("--large-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.steps < 10 or args.solve_reps < 10:
        ap.error(f"--steps {args.steps}, --solve-reps {args.solve_reps}: allowed >= 10 (the "
                 "paper step is timed in 10 chunks)")
    if args.sensors16_steps < 1 or args.sensors16_warmup < 0 or args.large_timeout <= 0:
        ap.error("--sensors16-steps >= 1, --sensors16-warmup >= 0 and --large-timeout > 0")

    if args.large_child:
        print(json.dumps(bench_large(args.large_steps, args.large_warmup, 200)))
        return 0

    t_start = time.perf_counter()
    load_before = os.getloadavg()[0]
    large = run_large_child(args)  # first, while the machine is otherwise idle
    paper = bench_paper(args.steps, args.warmup, args.solve_reps)
    s16 = bench_sensors16(args.sensors16_steps, args.sensors16_warmup)
    kalman = bench_kalman(args.kalman_steps, args.kalman_warmup)
    study = bench_compare(args.compare_scenarios)
    variance_guidance = bench_variance_guidance(200)

    fig: dict[str, Any] = {
        "paper_step_us": paper["step_us"]["median"],
        "paper_step_p90_us": paper["step_us"]["p90"],
        "paper_step_best_us": paper["step_best_us"],
        "paper_step_dgbtrs_us": paper["dgbtrs_step_us"]["median"],
        "paper_step_vs_dgbtrs": paper["step_us"]["median"] / paper["dgbtrs_step_us"]["median"],
        "paper_split_sweeps": paper["split"],
        "paper_core_solve_us": paper["core_solve_us"]["median"],
        "paper_dgbtrs_solve_us": paper["dgbtrs_solve_us"]["median"],
        "step_in_core_solves": paper["step_us"]["median"] / paper["core_solve_us"]["median"],
        "paper_solve_us": paper["solve_us"]["median"],
        "step_to_solve_ratio": paper["step_us"]["median"] / paper["solve_us"]["median"],
        "paper_phase_us": paper["phase_us"],
        "sensors16_inprocess_step_ms": s16["step_ms"]["median"],
        "sensors16_inprocess_step_p90_ms": s16["step_ms"]["p90"],
        "sensors16_inprocess_phase_ms": s16["phase_ms"],
        "sensors16_n_dofs": s16["n_dofs"],
        "paper_n_dofs": paper["n_dofs"],
        "column_solves": paper["column_solves"],
        "large_step_ms": large["step_ms"]["median"],
        "large_step_p90_ms": large["step_ms"]["p90"],
        "large_solve_ms": large["solve_ms"]["median"],
        "large_step_to_solve_ratio": large["step_ms"]["median"] / large["solve_ms"]["median"],
        "large_phase_ms": large["phase_ms"],
        "large_peak_rss_mb": large["peak_rss_mb"],
        "large_n_dofs": large["n_dofs"],
        "large_sensors": large["sensors"],
        "large_alive_end": large["alive_end"],
        "large_column_solves": large["column_solves"],
        "large_column_solves_timed": large["column_solves_timed"],
        "large_build_s": large["build_s"],
        "kalman_step_us": kalman["reduced"]["median"],
        "kalman_step_p90_us": kalman["reduced"]["p90"],
        "kalman_dense_step_us": kalman["dense"]["median"],
        "kalman_n_dofs": kalman["n_dofs"],
        "compare_scenarios_per_s": study["scenarios_per_s"],
        "compare_run_s": study["run_s"],
        "variance_guidance_step_us": variance_guidance["step_us"]["median"],
    }
    for key, (goal, _unit) in GOALS.items():
        fig[key.rsplit("_", 1)[0] + "_ok"] = bool(fig[key] <= goal)
    fig["goals"] = {k: g for k, (g, _u) in GOALS.items()}
    fig["env"] = {"python": platform.python_version(), "numpy": np.__version__,
                  "scipy": scipy.__version__, "cpus": os.cpu_count(),
                  "paper_steps": args.steps, "large_steps": args.large_steps,
                  "loadavg_1min_before": load_before,
                  "loadavg_1min_after": os.getloadavg()[0]}

    def ok(key: str) -> str:
        return "yes" if fig[key.rsplit("_", 1)[0] + "_ok"] else "NO"

    rows = [
        ("paper step, median", f"{fig['paper_step_us']:.1f} us", "<= 100 us", ok("paper_step_us")),
        ("paper step, p90", f"{fig['paper_step_p90_us']:.1f} us", "", ""),
        ("paper step, best chunk median", f"{fig['paper_step_best_us']:.1f} us", "", ""),
        *((f"  {p}", f"{v:.1f} us", "", "") for p, v in paper["phase_us"].items()),
        ("baseline: the same step with dgbtrs solves", f"{fig['paper_step_dgbtrs_us']:.1f} us",
         "", ""),
        ("  step / baseline", f"{fig['paper_step_vs_dgbtrs']:.3f}", "", ""),
        (f"core solve (n={paper['n_dofs']}, {'split sweeps' if paper['split'] else 'dgbtrs'})"
         ", median", f"{fig['paper_core_solve_us']:.2f} us", "", ""),
        ("  dgbtrs solve, median", f"{fig['paper_dgbtrs_solve_us']:.2f} us", "", ""),
        ("  paper step / core solve (floor ~2)", f"{fig['step_in_core_solves']:.1f}", "", ""),
        ("SuperLU solve, median", f"{fig['paper_solve_us']:.2f} us", "", ""),
        ("  paper step / SuperLU solve", f"{fig['step_to_solve_ratio']:.1f}", "", ""),
        (f"16 sensors, 60 x 60 ({s16['n_dofs']} dofs), in-process step",
         f"{fig['sensors16_inprocess_step_ms']:.2f} ms", "", ""),
        *((f"  {p}", f"{v:.3f} ms", "", "") for p, v in s16["phase_ms"].items()),
        ("paper column solves", str(fig["column_solves"]), "", ""),
        ("large step, median", f"{fig['large_step_ms']:.2f} ms", "<= 5 ms", ok("large_step_ms")),
        ("large step, p90", f"{fig['large_step_p90_ms']:.2f} ms", "", ""),
        *((f"  {p}", f"{v:.3f} ms", "", "") for p, v in large["phase_ms"].items()),
        (f"large solve (n={large['n_dofs']}), median", f"{fig['large_solve_ms']:.3f} ms",
         "", ""),
        ("large step / solve", f"{fig['large_step_to_solve_ratio']:.1f}", "", ""),
        ("large peak RSS", f"{fig['large_peak_rss_mb']:.0f} MB", "<= 400 MB",
         ok("large_peak_rss_mb")),
        ("large column solves (timed)", f"{large['column_solves']} "
         f"({large['column_solves_timed']})", "", ""),
        ("large sensors alive at end", f"{large['alive_end']}/{large['sensors']}", "", ""),
        (f"kalman observer step (n={kalman['n_dofs']}), median",
         f"{fig['kalman_step_us']:.0f} us", "<= 1000 us", ok("kalman_step_us")),
        ("kalman observer step, p90", f"{fig['kalman_step_p90_us']:.0f} us", "", ""),
        ("  dense reference filter", f"{fig['kalman_dense_step_us']:.0f} us", "", ""),
        (f"policy study, {study['configs']} configs x {study['scenarios']} scenarios",
         f"{fig['compare_scenarios_per_s']:.3f} scenarios/s", "", ""),
        ("  one run (10 s simulated)", f"{fig['compare_run_s']:.2f} s", "", ""),
        (f"guidance step, information variance ({variance_guidance['view']}), median",
         f"{fig['variance_guidance_step_us']:.0f} us", "", ""),
    ]
    print(f"hazard_core step benchmark (python {fig['env']['python']}, numpy "
          f"{fig['env']['numpy']}, scipy {fig['env']['scipy']}, {os.cpu_count()} cpus)")
    print(f"paper: {paper['n_dofs']} dofs, {paper['sensors']} sensor, {args.steps} steps; "
          f"large: {large['n_dofs']} dofs, {large['sensors']} sensors, {args.large_steps} "
          f"steps (subprocess, built in {large['build_s']:.2f} s)\n")
    print(table(rows))
    if load_before > 0.5:
        print(f"\nwarning: 1-min load average was {load_before:.2f} before the run; other "
              "processes share the cores, so the times are inflated")
    if args.profile:
        prof = profile_paper(args.steps, args.warmup, args.top)
        fig["profile_top"] = rounded(prof, 2)
        comp = components_paper(args.warmup)
        print("\nparts of a paper step, timed alone (us, best of 3 medians, no profiler):")
        for name, v in comp.items():
            print(f"{'n/a' if v is None else f'{v:8.2f}':>8}  {name}")
        fig["paper_components_us"] = comp
    fig["wall_s"] = time.perf_counter() - t_start
    print(f"\ntotal {fig['wall_s']:.1f} s")
    print(json.dumps(rounded(fig)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
