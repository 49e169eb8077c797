"""The paper's numerical study (Section VI), reproduced in-process.

    python -m hazard_core.study paper                 # event-time table vs the paper, L2 errors
    python -m hazard_core.study paper --json          # the same as one JSON document
    python -m hazard_core.study paper --robustness    # event times under +-1 % and dt/2, /4, /8
    python -m hazard_core.study paper --plot out.svg  # also the mass and L2 error figures
    python -m hazard_core.study big.yaml --max-memory 8G  # refuse beyond 8 GiB (estimated)
    python -m hazard_core.study compare --help        # the policy study (hazard_core.compare)

The scenario may be ``paper`` or a YAML path. Both policies (binary, ternary) run unless
``--policy`` picks one. Exit codes: 0 done; 1 the run failed (a state became non-finite, the
plot could not be written after the results were printed); 2 bad input (scenario, options,
a dt that does not divide the 0.1 s sampling, a mesh beyond ``--max-memory``). The JSON
schema (also used by ``hazard run --json``)::

    {"scenario": str,
     "runs": {"binary": {"events": [{"t": float, "mode": str, "m": float}, ...],
                         "mass": {"t": [...], "m": [...]},
                         "l2_error": {"t": [...], "e": [...]}},
              "ternary": {...}}}

``events``, ``mass`` are those of the first sensor (the paper's single sensor); with several
sensors each run also carries ``"sensors": {name: {"events": ..., "mass": ...}}``.
``--robustness --json`` prints ``{"base": <the record above>, "perturbed": [{"change":
"parameters.source_x +1%", "runs": {...}}, ...], "dt_refinement": [{"dt": 0.01, "runs":
{...}}, {"dt": 0.005, ...}, {"dt": 0.0025, ...}, {"dt": 0.00125, ...}]}``, each ``runs`` as
above; the changes are each ``parameters`` entry and each sensor's start (per axis) and v_max
moved by +-1 %.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hazard_core import footprint
from hazard_core.errors import HazardCoreError, ScenarioError
from hazard_core.plot import study_svg
from hazard_core.scenario import Scenario, load_scenario
from hazard_core.simulation import TrajectoryRecorder, sample_every, simulate

# The paper's reported times (Section VI): None = never within [0, 10] s.
PAPER_EVENTS: dict[tuple[str, str], float | None] = {
    ("binary", "averse"): 1.24,
    ("binary", "inoperative"): 5.52,
    ("ternary", "neutral"): 0.68,
    ("ternary", "averse"): 2.04,
    ("ternary", "inoperative"): None,
}
L2_TIMES = (1.0, 2.0, 5.0, 10.0)
SAMPLE_PERIOD = 0.1


def event_time(events: Sequence[Mapping[str, Any]], mode: str) -> float | None:
    """Time of the first event into ``mode``, or None."""
    for ev in events:
        if ev["mode"] == mode:
            return float(ev["t"])
    return None


def run_policy(scenario: Scenario, policy: str, *, sample_period: float = SAMPLE_PERIOD,
               progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Run one policy; return the JSON-ready run dict of the module docstring."""
    scn = scenario.with_policy(policy)
    every = sample_every(scn.time.dt, sample_period)
    rec = TrajectoryRecorder(every=every)
    result = simulate(scn, [rec], progress=progress)
    return run_record(scn, result.events, rec)


def run_record(scn: Scenario, events: Mapping[str, Sequence[Any]],
               rec: TrajectoryRecorder) -> dict[str, Any]:
    """Assemble a run dict from events (name -> Event list) and a recorder."""
    names = [s.name for s in scn.sensors]

    def evs(name: str) -> list[dict[str, Any]]:
        return [{"t": e.t, "mode": e.mode.value, "m": e.m} for e in events[name]]

    first = names[0]
    run: dict[str, Any] = {
        "events": evs(first),
        "mass": {"t": list(rec.t), "m": [m[0] for m in rec.mass]},
        "l2_error": {"t": list(rec.t), "e": list(rec.l2_error)},
    }
    if len(names) > 1:
        run["sensors"] = {n: {"events": evs(n), "mass": {"t": list(rec.t),
                                                          "m": [m[i] for m in rec.mass]}}
                          for i, n in enumerate(names)}
    return run


def l2_at(run: Mapping[str, Any], t: float) -> float:
    ts, es = run["l2_error"]["t"], run["l2_error"]["e"]
    i = min(range(len(ts)), key=lambda j: abs(ts[j] - t))
    return float(es[i]) if abs(ts[i] - t) < 1e-9 else math.nan


def _fmt(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f}"


def event_table(runs: Mapping[str, Mapping[str, Any]]) -> str:
    """The event-time table next to the paper's, with residuals, and the L2 errors."""
    lines = [f"{'policy':8} {'event':12} {'paper (s)':>10} {'ours (s)':>10} {'residual':>9}",
             "-" * 53]
    for (policy, mode), paper in PAPER_EVENTS.items():
        if policy not in runs:
            continue
        ours = event_time(runs[policy]["events"], mode)
        if paper is not None and ours is not None:
            res = f"{ours - paper:+.2f}"
        else:
            res = "ok" if (paper is None) == (ours is None) else "MISS"
        lines.append(f"{policy:8} {mode:12} {_fmt(paper):>10} {_fmt(ours):>10} {res:>9}")
    lines.append("")
    lines.append(f"{'policy':8} " + " ".join(f"{'L2 e(' + f'{t:g}' + ' s)':>11}" for t in L2_TIMES)
                 + f" {'m(10 s)':>8}")
    for policy, run in runs.items():
        m_end = run["mass"]["m"][-1] if run["mass"]["m"] else math.nan
        lines.append(f"{policy:8} " + " ".join(f"{l2_at(run, t):11.4f}" for t in L2_TIMES)
                     + f" {m_end:8.3f}")
    return "\n".join(lines)


DT_LEVELS = 4
"""dt refinement of ``--robustness``: dt, dt/2, dt/4, dt/8."""
CONVERGENCE_TOL = 0.05
"""An event time counts as converged in dt when its values at dt/2 and dt/4 are within 5 % of
its dt/8 value (issue 13's rule), and it occurs at every dt or at none."""


def event_times(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, float | None]:
    """The paper's events of ``runs`` (a study ``runs`` dict): {"binary/averse": t, ...};
    None = never (only the policies present in ``runs``)."""
    return {f"{p}/{mode}": event_time(runs[p]["events"], mode)
            for (p, mode) in PAPER_EVENTS if p in runs}


def perturbations(scenario: Scenario, rel: float = 0.01) -> list[tuple[str, dict[str, Any]]]:
    """The +-rel changes of ``--robustness``: each ``parameters`` entry and each sensor's start
    (per axis) and v_max, as (label, overrides); labels read ``parameters.source_x +1%``."""
    data = scenario.to_dict()
    cases: list[tuple[str, dict[str, Any]]] = []

    def label(key: str, sgn: float) -> str:
        return f"{key} {sgn * rel * 100:+g}%"

    for name, value in data.get("parameters", {}).items():
        for sgn in (-1.0, 1.0):
            v = value * (1 + sgn * rel) if value != 0 else sgn * rel
            cases.append((label(f"parameters.{name}", sgn), {f"parameters.{name}": v}))
    for s in scenario.sensors:
        for axis, idx in (("x", 0), ("y", 1)):
            for sgn in (-1.0, 1.0):
                pos = list(s.position)
                pos[idx] = pos[idx] * (1 + sgn * rel)
                cases.append((label(f"sensors.{s.name}.position.{axis}", sgn),
                              {f"sensors.{s.name}.position": pos}))
        for sgn in (-1.0, 1.0):
            cases.append((label(f"sensors.{s.name}.vehicle.v_max", sgn),
                          {f"sensors.{s.name}.vehicle.v_max": s.vehicle.v_max * (1 + sgn * rel)}))
    return cases


def robustness(scenario: Scenario, policies: Sequence[str] = ("binary", "ternary"),
               rel: float = 0.01, levels: int = DT_LEVELS,
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The study under each +-rel change (:func:`perturbations`) and under dt refinement.

    Returns ``{"base": <the study's run record: {"scenario", "runs"}>, "perturbed": [{"change":
    "parameters.source_x +1%", "runs": {...}}, ...], "dt_refinement": [{"dt": dt, "runs":
    {...}}, {"dt": dt/2, ...}, ... down to dt / 2**(levels - 1)]}``; every ``runs`` has the
    schema of the module docstring. The first dt_refinement entry is the base run itself.
    Raises ScenarioError (via the scenario) for a change that leaves the allowed ranges.
    """
    def runs_of(scn: Scenario) -> dict[str, Any]:
        return {policy: run_policy(scn, policy) for policy in policies}

    cases = perturbations(scenario, rel)
    total = len(cases) + levels
    if progress:
        progress(f"[1/{total}] base")
    base = runs_of(scenario)
    perturbed: list[dict[str, Any]] = []
    for i, (change, ov) in enumerate(cases):
        if progress:
            progress(f"[{i + 2}/{total}] {change}")
        perturbed.append({"change": change, "runs": runs_of(scenario.with_overrides(ov))})
    refinement: list[dict[str, Any]] = [{"dt": scenario.time.dt, "runs": base}]
    for k in range(1, levels):
        dt = scenario.time.dt / 2 ** k
        if progress:
            progress(f"[{len(cases) + 1 + k}/{total}] time.dt = {dt:g}")
        refinement.append({"dt": dt, "runs": runs_of(scenario.with_overrides({"time.dt": dt}))})
    return {"base": {"scenario": scenario.name, "runs": base}, "perturbed": perturbed,
            "dt_refinement": refinement}


def dt_convergence(rob: Mapping[str, Any],
                   tol: float = CONVERGENCE_TOL) -> dict[str, tuple[bool, float | None]]:
    """Per event: (converged, worst relative deviation) by the rule of :data:`CONVERGENCE_TOL`
    over the last three dt_refinement levels (dt/2 and dt/4 against dt/8 for 4 levels); the
    deviation is None for an event that never occurs, inf for one that occurs at some dts
    only. Fewer than three levels: compared against the finest level as far as there are."""
    levels = [event_times(r["runs"]) for r in rob["dt_refinement"]]
    ref, mids = levels[-1], levels[-3:-1] if len(levels) >= 3 else levels[:-1]
    out: dict[str, tuple[bool, float | None]] = {}
    for ev, t_ref in ref.items():
        if all(lv[ev] is None for lv in levels):
            out[ev] = (True, None)
            continue
        if any(lv[ev] is None for lv in levels) or not t_ref:
            out[ev] = (False, math.inf)
            continue
        dev = max((abs(t - t_ref) / t_ref for lv in mids if (t := lv[ev]) is not None),
                  default=0.0)
        out[ev] = (dev <= tol, dev)
    return out


def robustness_table(rob: Mapping[str, Any]) -> str:
    """The readable form of :func:`robustness`: one row per change and per dt, the spread of
    each event (max - min) over the +-1 % rows and over the dt rows, and the dt verdict."""
    base = event_times(rob["base"]["runs"])
    evs = list(base)
    head = f"{'run':40} " + " ".join(f"{e:>20}" for e in evs)
    lines = [head, "-" * len(head)]

    def cell(t: float | None, ref: float | None) -> str:
        if t is None:
            return "never"
        return f"{t:.3f}" if ref is None else f"{t:.3f} ({t - ref:+.3f})"

    def spread(rows: Sequence[Mapping[str, float | None]], e: str) -> str:
        vals = [r[e] for r in rows]
        finite = [v for v in vals if v is not None]
        if not finite:
            return "never"
        sp = f"{max(finite) - min(finite):.3f}"
        return sp if len(finite) == len(vals) else f"{sp} ({len(vals) - len(finite)} never)"

    lines.append(f"{'base':40} " + " ".join(f"{cell(base[e], None):>20}" for e in evs))
    pert = [event_times(r["runs"]) for r in rob["perturbed"]]
    for r, times in zip(rob["perturbed"], pert, strict=True):
        lines.append(f"{r['change']:40} " + " ".join(
            f"{cell(times[e], base[e]):>20}" for e in evs))
    lines.append(f"{'spread over base and +-changes':40} " + " ".join(
        f"{spread([base, *pert], e):>20}" for e in evs))
    lines.append("")
    dts = [event_times(r["runs"]) for r in rob["dt_refinement"]]
    for r, times in zip(rob["dt_refinement"], dts, strict=True):
        lines.append(f"{'time.dt = ' + format(r['dt'], 'g'):40} " + " ".join(
            f"{cell(times[e], base[e]):>20}" for e in evs))
    lines.append(f"{'spread over dt':40} " + " ".join(f"{spread(dts, e):>20}" for e in evs))
    conv = dt_convergence(rob)

    def verdict(ok: bool, dev: float | None) -> str:
        if dev is None:
            return "yes (never)"
        return ("yes " if ok else "NO ") + ("(not at every dt)" if dev == math.inf
                                             else f"({dev:.1%})")

    lines.append(f"{'converged in dt (finest three)':40} " + " ".join(
        f"{verdict(*conv[e]):>20}" for e in evs))
    return "\n".join(lines)


def write_plot(path: str, scenario: Scenario, runs: Mapping[str, Mapping[str, Any]]) -> None:
    """Write the mass / L2-error figure of ``runs`` (an SVG file)."""
    g = scenario.sensors[0].guidance
    Path(path).write_text(study_svg(runs, g.m_thresh, g.m_max, g.eps, scenario.time.t_end,
                                    scenario.name))


def check_sampling(scenario: Scenario, sample_period: float = SAMPLE_PERIOD) -> None:
    """The study (and ``hazard run``'s monitor) sample the mass and L2 error every
    ``sample_period`` s: raise ScenarioError for a dt that does not divide it."""
    try:
        sample_every(scenario.time.dt, sample_period)
    except ValueError:
        raise ScenarioError("time.dt", scenario.time.dt,
                            f"a step that divides the study's sampling period {sample_period:g} "
                            "s (the mass and L2 error are sampled every "
                            f"{sample_period:g} s), e.g. 0.01, 0.02, 0.05 or 0.1") from None


def plot_problem(path: str) -> str | None:
    """Why ``--plot path`` could not be written (one line), or None; checked before a run so
    that no computed result is lost to an unwritable path."""
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        return f"--plot {path}: is a directory"
    if not parent.is_dir():
        return f"--plot {path}: the directory {parent} does not exist"
    if not os.access(parent, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        return f"--plot {path}: not writable"
    return None


def memory_budget(text: str | None) -> int | None:
    """``--max-memory`` (``8G``, ``512M``, bytes) -> bytes, None for the default (half of
    this machine's RAM). Raises ValueError with a one-line message."""
    if text is None:
        return None
    try:
        return footprint.parse_size(text)
    except ValueError as exc:
        raise ValueError(f"--max-memory {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    args_in = sys.argv[1:] if argv is None else list(argv)
    if args_in[:1] == ["compare"]:
        from hazard_core.compare import main as compare_main
        return compare_main(args_in[1:])
    ap = argparse.ArgumentParser(prog="python -m hazard_core.study", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default="paper", help="'paper' or a scenario YAML")
    ap.add_argument("--policy", choices=("binary", "ternary", "both"), default="both")
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--robustness", action="store_true",
                    help="the study under +-1%% changes of each chosen value and at dt, dt/2, "
                    "dt/4, dt/8 (with --json: base, perturbed, dt_refinement)")
    ap.add_argument("--plot", metavar="FILE.svg", help="also write mass and L2 error plots")
    ap.add_argument("--max-memory", metavar="SIZE",
                    help="refuse a scenario whose estimated memory exceeds SIZE (8G, 512M, "
                    "bytes; default half of this machine's RAM)")
    args = ap.parse_args(argv)
    try:
        budget = memory_budget(args.max_memory)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.plot and (problem := plot_problem(args.plot)):
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
        check_sampling(scenario)
        footprint.check(scenario, footprint.estimate(scenario).simulation, budget,
                        "the simulation")
    except HazardCoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    policies = ("binary", "ternary") if args.policy == "both" else (args.policy,)
    tty = sys.stderr.isatty()
    try:
        if args.robustness:
            try:
                rob = robustness(scenario, policies, progress=(
                    lambda s: print(s, file=sys.stderr)) if tty else None)
            except ScenarioError as exc:  # a +-1 % change leaves an allowed range
                print(f"error: --robustness: {exc}", file=sys.stderr)
                return 2
            print(json.dumps(rob) if args.json else robustness_table(rob))
            return 0
        runs = {}
        for policy in policies:
            def show(k: int, n: int, policy: str = policy) -> None:
                if k % 50 == 0 or k == n:
                    print(f"\r{policy}: t = {k * scenario.time.dt:6.2f} s", end="",
                          file=sys.stderr)
            runs[policy] = run_policy(scenario, policy, progress=show if tty else None)
            if tty:
                print(file=sys.stderr)
    except HazardCoreError as exc:  # e.g. a state that became non-finite
        if tty:
            print(file=sys.stderr)
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({"scenario": scenario.name, "runs": runs}))
    else:
        print(f"scenario: {scenario.name}")
        print(event_table(runs))
    if args.plot:  # after the results are out: a failing write loses nothing
        try:
            write_plot(args.plot, scenario, runs)
        except OSError as exc:
            print(f"error: --plot {args.plot}: {' '.join(str(exc).split())}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
