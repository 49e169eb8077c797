"""The policy study: every guidance configuration on many random plumes, paired against the
oracle (issue 9, items 7 and 9).

    python -m hazard_core.study compare                       # N = 200, table on stdout
    python -m hazard_core.study compare --scenarios 20 --workers 2 --json
    python -m hazard_core.study compare --configs ternary/error,ternary/variance
    python -m hazard_core.study compare --dask tcp://scheduler:8786 --markdown \
        --plot docs/compare_ratios.svg --plot-plane docs/compare_error_dose.svg

**Configurations** (:data:`CONFIGS`): each is a set of scenario overrides applied to every
sensor (``sensors.*.<key>``). The paper's oracle guidance (``information: error``, which needs
the true field) with the Luenberger observer (``binary/error``, ``ternary/error``) and with
the Kalman estimator (``ternary/error-kalman``, the reference of every ``_vs_oracle``
figure); the truth-free measures on the Kalman estimator (``binary/variance``,
``ternary/variance``, ``ternary/gain``, ``ternary/variance-hazard`` with ``averse: hazard``,
``ternary/weighted``); and the baselines ``lawnmower`` and ``static`` on the Kalman estimator.
Every run of the study has reading noise ``sensors.*.noise = 0.01`` and counts a positive dose
(``guidance.dose: positive``, so a reading in the Galerkin undershoot never lowers a dose);
the estimator's process-noise model keeps the scenario defaults (``observer.process_noise``
1 u^2/s, ``process_correlation`` 0.1 m, ``initial_variance`` 1 u^2).

**Scenarios** (:func:`draw_scenario`): the paper scenario (index 0, the paper's source and
start) and N random ones (index i = 1..N) on the paper's domain, PDE, mesh, dt, v_max and
guidance thresholds, with only the source term b(x, y) f(t) of Section VI and the sensors'
starts drawn, from a generator seeded by ``(seed, i)`` (so scenario i is the same whatever N,
the order of the runs or the executor):

====================  =============================  ============================================
quantity              distribution                   why
====================  =============================  ============================================
source_x (m)          U(0.45, 0.95)                  upstream of the flow (-5, +6): the plume
source_y (m)          U(0.05, 0.55)                  crosses the domain towards the top left
source_width (m)      U(0.15, 0.3)                   around the paper's 0.2177
source_amplitude (u)  log-uniform [30, 90]           paper 37.75; chosen so the oracle reaches
                                                     m_thresh in >= half the runs, m_max in some
source_decay (1/s)    U(0.1, 0.4)                    paper 0.3895; slower decay = longer exposure
sensor count          uniform on 1..sensors_max      1 unless ``--sensors-max``
sensor start (m)      U(0.1, 0.9)^2, each sensor     anywhere away from the Dirichlet walls
time.seed             seed * 100003 + i              the reading noise of the run
====================  =============================  ============================================

**Metrics** per run (:func:`run_task`): ``mean_l2``, the time-mean over [0, T] of the
L2(Omega) estimation error ||u - u_hat|| (trapezoid rule on every step); ``final_l2``, that
error at T; ``dose``, m(T)/m_max averaged over the run's sensors (eq. (8)); ``survival``, the
fraction of the run's sensors alive at T; ``first_averse``, the first time (s) any sensor
enters averse (None when none does). Over the runs (:func:`summarize`): the median with a
95 % percentile-bootstrap interval (2000 resamples, seeded by the study seed, the
configuration and the metric) for mean_l2, final_l2, dose and first_averse (over the runs
that reach it, with their count); the mean with its bootstrap interval for survival (a median
of 0/1 values says nothing); and, paired per scenario against the oracle, the median of the
per-scenario ratios x_config / x_oracle (``<metric>_vs_oracle``, scenarios where the
oracle's value is 0 left out and counted). ``exposure`` gives the fraction of sensors whose
mass reached m_thresh and m_max, the figure that says whether the mixed policies were
exercised.

Runs go to a local pool of ``--workers`` spawned processes, each with a single-threaded BLAS
(:data:`BLAS_THREADS`), or to an existing Dask cluster (``--dask``; its nanny sets the same
thread limits), both through the :class:`concurrent.futures.Executor` interface, so another
engine (Ray's, an MPI pool) plugs in the same way; the results depend on neither (a run is a
pure function of its task). ``--workers 0`` runs in this process (profiling). Every input
(options, configuration names, every scenario, the Dask address) is checked before the first
run; a failed run stops the study with exit 1, naming the scenario and configuration.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import BrokenExecutor, Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hazard_core.arraytypes import FloatArray
from hazard_core.errors import HazardCoreError
from hazard_core.guidance import GuidanceOutput
from hazard_core.observer import ObserverOutput
from hazard_core.plant import Measurements
from hazard_core.plot import error_dose_svg, ratios_svg
from hazard_core.scenario import Scenario, load_scenario, scenario_from_dict
from hazard_core.simulation import simulate

KALMAN = {"observer.kind": "kalman"}
LUENBERGER = {"observer.kind": "luenberger"}


def _guided(policy: str, information: str, **extra: str) -> dict[str, Any]:
    out: dict[str, Any] = {"sensors.*.guidance.policy": policy,
                           "sensors.*.guidance.information": information}
    out.update({f"sensors.*.guidance.{k}": v for k, v in extra.items()})
    return out


CONFIGS: dict[str, dict[str, Any]] = {
    "binary/error": {**LUENBERGER, **_guided("binary", "error")},
    "ternary/error": {**LUENBERGER, **_guided("ternary", "error")},
    "ternary/error-kalman": {**KALMAN, **_guided("ternary", "error")},
    "binary/variance": {**KALMAN, **_guided("binary", "variance")},
    "ternary/variance": {**KALMAN, **_guided("ternary", "variance")},
    "ternary/gain": {**KALMAN, **_guided("ternary", "gain")},
    "ternary/variance-hazard": {**KALMAN, **_guided("ternary", "variance", averse="hazard")},
    "ternary/weighted": {**KALMAN, **_guided("ternary", "weighted")},
    "lawnmower": {**KALMAN, **_guided("lawnmower", "error")},
    "static": {**KALMAN, **_guided("static", "error")},
}
"""Configuration name -> scenario overrides (dotted keys; ``sensors.*`` = every sensor)."""

ORACLE = "ternary/error-kalman"
NOISE = 0.01
"""Standard deviation of every reading in the study (u)."""
DOSE = "positive"
BOOTSTRAP = 2000
RATIO_METRICS = ("mean_l2", "final_l2", "dose")
DISTRIBUTIONS: dict[str, tuple[str, float, float]] = {
    "source_x": ("uniform", 0.45, 0.95),
    "source_y": ("uniform", 0.05, 0.55),
    "source_width": ("uniform", 0.15, 0.30),
    "source_amplitude": ("loguniform", 30.0, 90.0),
    "source_decay": ("uniform", 0.1, 0.4),
}
"""The random source parameters of :func:`draw_scenario`: name -> (law, low, high)."""
START = (0.1, 0.9)
"""Each sensor's start is U(START)^2 (m)."""


class CompareError(HazardCoreError, ValueError):
    """A bad input to the study: names the option, the value and what is allowed."""

    def __init__(self, option: str, value: Any, allowed: str) -> None:
        self.option, self.value, self.allowed = option, value, allowed
        super().__init__(f"{option} = {value!r} is invalid: allowed {allowed}")


class RunError(HazardCoreError):
    """A run of the study raised; names the scenario and the configuration."""


# --------------------------------------------------------------------------- scenarios


def _draw(rng: np.random.Generator, law: str, lo: float, hi: float) -> float:
    if law == "loguniform":
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def draw_scenario(base: Scenario, seed: int, index: int, *, sensors_max: int = 1,
                  mesh: int | None = None, t_end: float | None = None) -> dict[str, Any]:
    """The study's scenario ``index`` as a scenario mapping (validate with scenario_from_dict).

    Index 0 is ``base`` itself (the paper scenario); index i >= 1 draws the source parameters
    of :data:`DISTRIBUTIONS`, a sensor count on 1..``sensors_max`` and each sensor's start in
    U(:data:`START`)^2 (m) from ``numpy.random.default_rng([seed, i])``. Every sensor copies
    the base's first sensor (platform, kernel, guidance) apart from its start. ``time.seed``
    is ``seed * 100003 + index`` (the run's reading noise). ``mesh`` (elements per axis) and
    ``t_end`` (s) override the base's, for cheap studies.
    """
    data = base.to_dict()
    data["time"]["seed"] = (seed * 100003 + index) % 2**32
    if mesh is not None:
        data["mesh"]["nx"] = data["mesh"]["ny"] = mesh
    if t_end is not None:
        data["time"]["t_end"] = t_end
    if index == 0:
        return data
    rng = np.random.default_rng([seed, index])
    params = dict(data.get("parameters", {}))
    for name, (law, lo, hi) in DISTRIBUTIONS.items():
        params[name] = _draw(rng, law, lo, hi)
    data["parameters"] = params
    count = int(rng.integers(1, sensors_max + 1))
    first = next(iter(data["sensors"].values()))
    sensors = {}
    for j in range(count):
        spec = json.loads(json.dumps(first))
        spec["position"] = [float(v) for v in rng.uniform(*START, size=2)]
        sensors[f"sensor_{j}"] = spec
    data["sensors"] = sensors
    data["name"] = f"compare-{seed}-{index}"
    data["description"] = (f"policy-study scenario {index} of seed {seed}: the base scenario "
                           "with a drawn source and sensor starts (hazard_core.compare)")
    data["rationale"] = {}
    return data


def study_overrides(config: str, *, noise: float = NOISE, dose: str = DOSE) -> dict[str, Any]:
    """The overrides of a configuration plus the study-wide reading noise and dose."""
    return {**CONFIGS[config], "sensors.*.noise": noise, "sensors.*.guidance.dose": dose}


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class Task:
    """One run: scenario ``index`` (a scenario mapping) under configuration ``config``."""

    index: int
    config: str
    scenario: Mapping[str, Any]
    overrides: Mapping[str, Any]


class _Tally:
    """Recorder of one run: integral of ||e|| dt (trapezoid), last ||e||, peak mass per
    sensor."""

    def __init__(self, n_sensors: int) -> None:
        self.integral = 0.0
        self.t0 = 0.0
        self.last_t: float | None = None
        self.last_e = math.nan
        self.peak = [0.0] * n_sensors

    def record(self, meas: Measurements, obs: ObserverOutput, guid: GuidanceOutput) -> None:
        e = obs.l2_error
        if self.last_t is None:
            self.t0 = meas.t
        else:
            self.integral += 0.5 * (meas.t - self.last_t) * (e + self.last_e)
        self.last_t, self.last_e = meas.t, e
        for i, h in enumerate(guid.health):
            self.peak[i] = max(self.peak[i], h.mass)


def run_task(task: Task) -> dict[str, Any]:
    """Run one task; return its per-run metrics (plain JSON types, see the module docstring).

    Raises RunError naming the scenario and configuration if the run raises.
    """
    try:
        scn = scenario_from_dict(task.scenario).with_overrides(task.overrides)
        tally = _Tally(len(scn.sensors))
        result = simulate(scn, [tally])
    except Exception as exc:
        raise RunError(f"scenario {task.index} ({task.scenario.get('name')}), configuration "
                        f"{task.config}: {type(exc).__name__}: {exc}") from None
    span = (tally.last_t or 0.0) - tally.t0
    alive = result.guidance.operative()
    doses, thresh, dead = [], [], []
    first: float | None = None
    for spec, meter, peak in zip(scn.sensors, result.guidance.meters, tally.peak, strict=True):
        g = spec.guidance
        doses.append(meter.m / g.m_max)
        thresh.append(bool(max(peak, meter.m) >= g.m_thresh))
        dead.append(not meter.alive)
        for ev in result.events[spec.name]:
            if ev.mode.value == "averse":
                first = ev.t if first is None else min(first, ev.t)
                break
    return {
        "index": task.index, "config": task.config,
        "mean_l2": tally.integral / span if span > 0 else tally.last_e,
        "final_l2": tally.last_e,
        "dose": float(np.mean(doses)),
        "survival": float(np.mean(alive)),
        "first_averse": first,
        "sensors": len(doses), "reached_thresh": sum(thresh), "reached_max": sum(dead),
    }


# --------------------------------------------------------------------------- statistics


def bootstrap_ci(values: Sequence[float] | FloatArray, rng: np.random.Generator, *,
                 resamples: int = BOOTSTRAP, stat: Callable[..., Any] = np.median,
                 level: float = 0.95) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``stat`` (median by default) of a 1-D sample.

    ``resamples`` resamples of the sample's size, drawn with replacement from ``rng``;
    returns the (1 - level)/2 and (1 + level)/2 quantiles of the resampled statistic.
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("bootstrap of an empty sample")
    idx = rng.integers(0, x.size, size=(resamples, x.size))
    stats = stat(x[idx], axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(stats, [a, 1.0 - a])
    return float(lo), float(hi)


def median_summary(values: Sequence[float], rng: np.random.Generator,
                   resamples: int = BOOTSTRAP) -> dict[str, Any]:
    """``{"median", "ci95": [lo, hi], "n"}`` of a sample (median None for an empty one)."""
    if not values:
        return {"median": None, "ci95": None, "n": 0}
    lo, hi = bootstrap_ci(values, rng, resamples=resamples)
    return {"median": float(np.median(values)), "ci95": [lo, hi], "n": len(values)}


def paired_ratios(runs: Mapping[int, Mapping[str, Any]],
                  oracle: Mapping[int, Mapping[str, Any]], metric: str) -> tuple[list[float], int]:
    """Per-scenario ratios runs[i][metric] / oracle[i][metric] over the scenarios both have,
    in index order, and how many were left out because the oracle's value is 0."""
    out, skipped = [], 0
    for i in sorted(set(runs) & set(oracle)):
        num, den = runs[i][metric], oracle[i][metric]
        if den == 0:
            skipped += 1
            continue
        out.append(float(num) / float(den))
    return out, skipped


def summarize(results: Mapping[str, Mapping[int, Mapping[str, Any]]], seed: int,
              oracle: str = ORACLE, resamples: int = BOOTSTRAP) -> dict[str, Any]:
    """Config -> the figures of the module docstring, from config -> index -> run metrics."""
    names = list(CONFIGS)
    out: dict[str, Any] = {}
    for config, runs in results.items():
        def rng(metric: int, config: str = config) -> np.random.Generator:
            return np.random.default_rng([seed, names.index(config), metric])

        order = sorted(runs)
        col = {m: [float(runs[i][m]) for i in order] for m in RATIO_METRICS}
        fig: dict[str, Any] = {}
        for j, m in enumerate(RATIO_METRICS):
            fig[m] = median_summary(col[m], rng(j), resamples)
            ratios, skipped = paired_ratios(runs, results[oracle], m)
            fig[f"{m}_vs_oracle"] = {**median_summary(ratios, rng(10 + j), resamples),
                                     "oracle_zero": skipped}
        surv = [float(runs[i]["survival"]) for i in order]
        lo, hi = bootstrap_ci(surv, rng(20), resamples=resamples, stat=np.mean)
        fig["survival"] = {"mean": float(np.mean(surv)), "ci95": [lo, hi], "n": len(surv)}
        averse = [float(runs[i]["first_averse"]) for i in order
                  if runs[i]["first_averse"] is not None]
        fig["first_averse"] = {**median_summary(averse, rng(21), resamples), "of": len(order)}
        sensors = sum(int(runs[i]["sensors"]) for i in order)
        fig["exposure"] = {
            "m_thresh": sum(int(runs[i]["reached_thresh"]) for i in order) / sensors,
            "m_max": sum(int(runs[i]["reached_max"]) for i in order) / sensors,
            "sensors": sensors}
        out[config] = fig
    return out


# --------------------------------------------------------------------------- the study


@dataclass(frozen=True)
class Study:
    """What to run: ``scenarios`` random scenarios plus the paper's, each configuration."""

    scenarios: int = 200
    seed: int = 0
    configs: tuple[str, ...] = tuple(CONFIGS)
    sensors_max: int = 1
    mesh: int | None = None
    t_end: float | None = None
    oracle: str = ORACLE
    resamples: int = BOOTSTRAP

    def tasks(self, base: Scenario) -> list[Task]:
        """Every (scenario, configuration) run, each scenario validated first.

        Raises CompareError or ScenarioError before anything runs.
        """
        unknown = [c for c in self.configs if c not in CONFIGS]
        if unknown:
            raise CompareError("--configs", unknown[0], "names among " + ", ".join(CONFIGS))
        if self.oracle not in CONFIGS:
            raise CompareError("--oracle", self.oracle, "one of " + ", ".join(CONFIGS))
        if self.scenarios < 0:
            raise CompareError("--scenarios", self.scenarios, "an integer >= 0")
        if not 1 <= self.sensors_max <= 4:
            raise CompareError("--sensors-max", self.sensors_max, "an integer in [1, 4]")
        if self.resamples < 1:
            raise CompareError("resamples", self.resamples, "an integer >= 1")
        scenarios = [draw_scenario(base, self.seed, i, sensors_max=self.sensors_max,
                                   mesh=self.mesh, t_end=self.t_end)
                     for i in range(self.scenarios + 1)]
        for data in scenarios:
            scenario_from_dict(data)
        first = scenario_from_dict(scenarios[0])
        for config in self.run_configs:
            first.with_overrides(study_overrides(config))
        return [Task(i, config, data, study_overrides(config))
                for i, data in enumerate(scenarios) for config in self.run_configs]

    @property
    def run_configs(self) -> tuple[str, ...]:
        """The selected configurations, plus the oracle if it was not selected."""
        return self.configs if self.oracle in self.configs else (*self.configs, self.oracle)


def run_study(study: Study, tasks: Sequence[Task], executor: Executor | None = None,
              progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Run ``tasks`` (``study.tasks(base)``; in-process when ``executor`` is None) and
    summarize: the JSON object of ``--json``, whose ``runs`` holds every run's metrics
    (config -> list in scenario order).

    Raises RunError on the first run that fails.
    """
    results: dict[str, dict[int, dict[str, Any]]] = {c: {} for c in study.run_configs}
    if progress:
        progress(0, len(tasks))
    for done, res in enumerate(_results(tasks, executor), start=1):
        results[res["config"]][res["index"]] = res
        if progress:
            progress(done, len(tasks))
    return document(study, tasks, results)


def document(study: Study, tasks: Sequence[Task],
             results: Mapping[str, Mapping[int, Mapping[str, Any]]]) -> dict[str, Any]:
    """The JSON object of a finished study from its runs (config -> index -> run metrics)."""
    figures = summarize(results, study.seed, study.oracle, study.resamples)
    return {
        "n": study.scenarios, "seed": study.seed, "runs_per_config": study.scenarios + 1,
        "oracle": study.oracle, "sensors_max": study.sensors_max,
        "mesh": scenario_from_dict(tasks[0].scenario).mesh.nx,
        "t_end": scenario_from_dict(tasks[0].scenario).time.t_end,
        "noise": NOISE, "dose": DOSE, "bootstrap_resamples": study.resamples,
        "distributions": {k: list(v) for k, v in DISTRIBUTIONS.items()},
        "configs": {c: figures[c] for c in study.configs},
        **({} if study.oracle in study.configs else {"oracle_figures": figures[study.oracle]}),
        "runs": {c: [dict(results[c][i]) for i in sorted(results[c])]
                 for c in study.run_configs},
    }


def _results(tasks: Sequence[Task], executor: Executor | None) -> Iterator[dict[str, Any]]:
    if executor is None:
        for task in tasks:
            yield run_task(task)
        return
    futures: list[Future[dict[str, Any]]] = [executor.submit(run_task, t) for t in tasks]
    try:
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        for fut in futures:
            fut.cancel()


BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Set to 1 in the local workers' environment (unless set already): the runs are small dense
linear algebra (n = 400), where a multi-threaded BLAS only adds contention; on this 2-core
machine under load a Kalman run was 12 times slower with OpenBLAS's default threads."""


@contextmanager
def local_pool(workers: int) -> Iterator[Executor]:
    """A pool of ``workers`` fresh (spawned) processes, each with a single-threaded BLAS."""
    saved = {k: os.environ.get(k) for k in BLAS_THREADS}
    for k in BLAS_THREADS:
        os.environ.setdefault(k, "1")
    try:
        with ProcessPoolExecutor(max_workers=workers,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            yield pool
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextmanager
def dask_executor(address: str, timeout: float = 10.0) -> Iterator[Executor]:
    """A concurrent.futures executor on the Dask cluster at ``address``, closed after.

    Raises CompareError if dask is missing or the scheduler cannot be reached in ``timeout`` s.
    """
    try:
        client_cls: Any = importlib.import_module("distributed").Client
    except ImportError:
        raise CompareError("--dask", address, "only with dask and distributed installed "
                           "(pip install -r requirements.txt)") from None
    try:
        client = client_cls(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise CompareError("--dask", address, f"the address of a reachable Dask scheduler "
                           f"({reason})") from None
    try:
        yield client.get_executor()
    finally:
        client.close()


# --------------------------------------------------------------------------- output


def _fmt(s: Mapping[str, Any] | None, digits: int = 3) -> str:
    if not s or s.get("median") is None:
        return "-"
    lo, hi = s["ci95"]
    return f"{s['median']:.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]"


def table(doc: Mapping[str, Any]) -> str:
    """The study as a text table (medians [95 % intervals])."""
    cols = ("mean_l2", "mean_l2_vs_oracle", "final_l2", "final_l2_vs_oracle", "dose",
            "dose_vs_oracle")
    head = f"{'configuration':24} " + " ".join(f"{c:>24}" for c in cols) + \
        f" {'survival':>20} {'first_averse (n)':>28} {'>=m_thresh':>10} {'m_max':>6}"
    lines = [f"policy study: {doc['n']} random scenarios + the paper's, seed {doc['seed']}, "
             f"mesh {doc['mesh']}, T = {doc['t_end']} s, noise {doc['noise']}, dose "
             f"{doc['dose']}; ratios paired against {doc['oracle']}", head, "-" * len(head)]
    for name, fig in doc["configs"].items():
        s = fig["survival"]
        fa = fig["first_averse"]
        lines.append(
            f"{name:24} " + " ".join(f"{_fmt(fig[c]):>24}" for c in cols)
            + f" {s['mean']:.2f} [{s['ci95'][0]:.2f}, {s['ci95'][1]:.2f}]".rjust(21)
            + f" {_fmt(fa) + ' (' + str(fa['n']) + ')':>28}"
            + f" {fig['exposure']['m_thresh']:10.2f} {fig['exposure']['m_max']:6.2f}")
    return "\n".join(lines)


def markdown(doc: Mapping[str, Any]) -> str:
    """The study as the README's markdown table: medians [95 % intervals]."""
    cell = _fmt
    rows = ["| configuration | mean L2 error | vs oracle | final L2 error | vs oracle | "
            "dose m(T)/m_max | vs oracle | survival | first averse (s), runs |",
            "|---|---|---|---|---|---|---|---|---|"]
    for name, fig in doc["configs"].items():
        s, fa = fig["survival"], fig["first_averse"]
        rows.append(
            f"| `{name}` | {cell(fig['mean_l2'])} | {cell(fig['mean_l2_vs_oracle'])} | "
            f"{cell(fig['final_l2'])} | {cell(fig['final_l2_vs_oracle'])} | "
            f"{cell(fig['dose'])} | {cell(fig['dose_vs_oracle'])} | "
            f"{s['mean']:.2f} [{s['ci95'][0]:.2f}, {s['ci95'][1]:.2f}] | "
            f"{cell(fa)}, {fa['n']}/{fa['of']} |")
    return "\n".join(rows)


class _Bar:
    """A one-line progress bar on stderr: runs done, rate, time left."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        el = time.monotonic() - self.t0
        rate = done / el if el > 0 else 0.0
        left = (total - done) / rate if rate > 0 else math.inf
        width = 30
        fill = round(width * done / total) if total else width
        eta = f"{left / 60:5.1f} min left" if math.isfinite(left) else "      "
        print(f"\rcompare [{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs "
              f"{rate:5.2f}/s {eta}", end="" if done < total else "\n", file=sys.stderr,
              flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hazard_core.study compare``: exit 0, 1 (a run failed) or 2 (bad input)."""
    ap = argparse.ArgumentParser(prog="python -m hazard_core.study compare", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", type=int, default=200, metavar="N",
                    help="random scenarios (the paper scenario is always added)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the draw, noise and bootstrap")
    ap.add_argument("--configs", default=",".join(CONFIGS),
                    help="comma-separated configuration names (default: all)")
    ap.add_argument("--oracle", default=ORACLE, metavar="NAME",
                    help=f"the configuration the _vs_oracle ratios pair against ({ORACLE})")
    ap.add_argument("--sensors-max", type=int, default=1, metavar="K",
                    help="draw 1..K sensors per random scenario (K <= 4)")
    ap.add_argument("--mesh", type=int, default=None, metavar="NX",
                    help="elements per axis (default: the paper's 21)")
    ap.add_argument("--t-end", type=float, default=None, metavar="S",
                    help="simulated time per run, s (default: the paper's 10)")
    ap.add_argument("--workers", type=int, default=1, metavar="W",
                    help="local worker processes (spawned, single-threaded BLAS); 0: run "
                         "in this process (profiling, debugging)")
    ap.add_argument("--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS")
    ap.add_argument("--dask-timeout", type=float, default=10.0, metavar="S",
                    help="seconds to reach the Dask scheduler")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--markdown", action="store_true", help="print the README's table")
    ap.add_argument("--plot", metavar="FILE.svg", help="write the paired-ratio figure")
    ap.add_argument("--plot-plane", metavar="FILE.svg", help="write the error-dose plane")
    args = ap.parse_args(argv)
    configs = tuple(c.strip() for c in args.configs.split(",") if c.strip())
    try:
        if not configs:
            raise CompareError("--configs", args.configs, "names among " + ", ".join(CONFIGS))
        if args.workers < 0 or (args.dask and args.workers != 1):
            raise CompareError("--workers", args.workers,
                               "an integer >= 0 (and 1 with --dask: the cluster has its own)")
        if args.seed < 0:
            raise CompareError("--seed", args.seed, "an integer >= 0")
        study = Study(scenarios=args.scenarios, seed=args.seed, configs=configs,
                      sensors_max=args.sensors_max, mesh=args.mesh, t_end=args.t_end,
                      oracle=args.oracle)
        tasks = study.tasks(load_scenario("paper"))
        bar = _Bar() if sys.stderr.isatty() else None
        if args.dask:
            with dask_executor(args.dask, args.dask_timeout) as ex:
                doc = run_study(study, tasks, ex, bar)
        elif args.workers == 0:
            doc = run_study(study, tasks, None, bar)
        else:
            with local_pool(args.workers) as pool:
                doc = run_study(study, tasks, pool, bar)
    except RunError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except BrokenExecutor as exc:
        print(f"error: the executor lost a worker ({' '.join(str(exc).split())})",
              file=sys.stderr)
        return 1
    except HazardCoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        Path(args.plot).write_text(ratios_svg(doc["configs"], doc["oracle"], _subtitle(doc)))
    if args.plot_plane:
        Path(args.plot_plane).write_text(error_dose_svg(doc["configs"], _subtitle(doc)))
    print(json.dumps(doc) if args.json else markdown(doc) if args.markdown else table(doc))
    return 0


def _subtitle(doc: Mapping[str, Any]) -> str:
    return (f"{doc['runs_per_config']} scenarios (seed {doc['seed']}), mesh {doc['mesh']}, "
            f"T = {doc['t_end']:g} s, noise {doc['noise']}, {doc['dose']} dose")
