"""The paper's numerical study (Section VI), reproduced in-process.

    python -m hazard_core.study paper                 # event-time table vs the paper, L2 errors
    python -m hazard_core.study paper --json          # the same as one JSON document
    python -m hazard_core.study paper --robustness    # spread of event times under perturbation
    python -m hazard_core.study paper --plot out.svg  # also the mass and L2 error figures

The scenario may be ``paper`` or a YAML path. Both policies (binary, ternary) run unless
``--policy`` picks one. The JSON schema (also used by ``hazard run --json``)::

    {"scenario": str,
     "runs": {"binary": {"events": [{"t": float, "mode": str, "m": float}, ...],
                         "mass": {"t": [...], "m": [...]},
                         "l2_error": {"t": [...], "e": [...]}},
              "ternary": {...}}}

``events``, ``mass`` are those of the first sensor (the paper's single sensor); with several
sensors each run also carries ``"sensors": {name: {"events": ..., "mass": ...}}``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hazard_core.errors import HazardCoreError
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


def robustness(scenario: Scenario, policies: Sequence[str] = ("binary", "ternary"),
               rel: float = 0.01,
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Spread of each event time when each chosen value moves by +-rel, and with dt halved.

    The chosen values are the scenario's ``parameters`` and each sensor's start and v_max.
    Returns {"base": {...}, "perturbations": [{"key", "delta", "times": {event: t}}],
    "spread": {event: max - min over all runs}}.
    """
    def times(scn: Scenario) -> dict[str, float | None]:
        out: dict[str, float | None] = {}
        for policy in policies:
            evs = run_policy(scn, policy)["events"]
            for (p, mode) in PAPER_EVENTS:
                if p == policy:
                    out[f"{p}/{mode}"] = event_time(evs, mode)
        return out

    data = scenario.to_dict()
    cases: list[tuple[str, float, dict[str, Any]]] = []
    for name, value in data.get("parameters", {}).items():
        for sgn in (-1.0, 1.0):
            v = value * (1 + sgn * rel) if value != 0 else sgn * rel
            cases.append((f"parameters.{name}", sgn * rel, {f"parameters.{name}": v}))
    for s in scenario.sensors:
        for axis, idx in (("x", 0), ("y", 1)):
            for sgn in (-1.0, 1.0):
                pos = list(s.position)
                pos[idx] = pos[idx] * (1 + sgn * rel)
                cases.append((f"sensors.{s.name}.position.{axis}", sgn * rel,
                              {f"sensors.{s.name}.position": pos}))
        for sgn in (-1.0, 1.0):
            cases.append((f"sensors.{s.name}.vehicle.v_max", sgn * rel,
                          {f"sensors.{s.name}.vehicle.v_max": s.vehicle.v_max * (1 + sgn * rel)}))
    cases.append(("time.dt", -0.5, {"time.dt": scenario.time.dt / 2}))
    base = times(scenario)
    rows: list[dict[str, Any]] = []
    for i, (key, delta, ov) in enumerate(cases):
        if progress:
            progress(f"[{i + 1}/{len(cases)}] {key} {delta:+g}")
        rows.append({"key": key, "delta": delta, "times": times(scenario.with_overrides(ov))})
    spread: dict[str, float | None] = {}
    for ev in base:
        vals = [base[ev]] + [r["times"][ev] for r in rows]
        finite = [v for v in vals if v is not None]
        spread[ev] = (max(finite) - min(finite)) if len(finite) == len(vals) else None
    return {"base": base, "perturbations": rows, "spread": spread}


def robustness_table(rob: Mapping[str, Any]) -> str:
    evs = list(rob["base"])
    head = f"{'perturbation':34} " + " ".join(f"{e:>20}" for e in evs)
    lines = [head, "-" * len(head)]

    def cell(t: float | None, base: float | None) -> str:
        if t is None:
            return "never"
        return f"{t:.3f}" if base is None else f"{t:.3f} ({t - base:+.3f})"

    lines.append(f"{'base':34} " + " ".join(f"{cell(rob['base'][e], None):>20}" for e in evs))
    for r in rob["perturbations"]:
        label = f"{r['key']} {r['delta']:+.0%}"
        lines.append(f"{label:34} " + " ".join(
            f"{cell(r['times'][e], rob['base'][e]):>20}" for e in evs))
    lines.append(f"{'spread (max - min)':34} " + " ".join(
        f"{'-' if rob['spread'][e] is None else format(rob['spread'][e], '.3f'):>20}"
        for e in evs))
    return "\n".join(lines)


def write_plot(path: str, scenario: Scenario, runs: Mapping[str, Mapping[str, Any]]) -> None:
    """Write the mass / L2-error figure of ``runs`` (an SVG file)."""
    g = scenario.sensors[0].guidance
    Path(path).write_text(study_svg(runs, g.m_thresh, g.m_max, g.eps, scenario.time.t_end,
                                    scenario.name))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hazard_core.study", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default="paper", help="'paper' or a scenario YAML")
    ap.add_argument("--policy", choices=("binary", "ternary", "both"), default="both")
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--robustness", action="store_true",
                    help="event-time spread under +-1%% perturbations and dt/2")
    ap.add_argument("--plot", metavar="FILE.svg", help="also write mass and L2 error plots")
    args = ap.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
    except HazardCoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    policies = ("binary", "ternary") if args.policy == "both" else (args.policy,)
    tty = sys.stderr.isatty()
    if args.robustness:
        rob = robustness(scenario, policies,
                         progress=(lambda s: print(s, file=sys.stderr)) if tty else None)
        print(json.dumps(rob) if args.json else robustness_table(rob))
        return 0
    runs = {}
    for policy in policies:
        def show(k: int, n: int, policy: str = policy) -> None:
            if k % 50 == 0 or k == n:
                print(f"\r{policy}: t = {k * scenario.time.dt:6.2f} s", end="", file=sys.stderr)
        runs[policy] = run_policy(scenario, policy, progress=show if tty else None)
        if tty:
            print(file=sys.stderr)
    if args.plot:
        write_plot(args.plot, scenario, runs)
    if args.json:
        print(json.dumps({"scenario": scenario.name, "runs": runs}))
    else:
        print(f"scenario: {scenario.name}")
        print(event_table(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
