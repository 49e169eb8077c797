"""Fit the paper scenario's unstated values to the paper's four event times (development tool).

The paper gives neither the source b(x, y) f_d(t), nor the sensor's start, nor v_max. This
searches the eight values (source amplitude, x, y, width, decay; start x, y; v_max) to bring the
four reported times (binary: averse 1.24 s, inoperative 5.52 s; ternary: neutral 0.68 s,
averse 2.04 s) close while the qualitative claims hold, on a chosen scheme (``--scheme``:
scenario overrides such as ``guidance.gradient=smoothed``; issue 13: fit only on a scheme whose
times converge in dt, see tools/convergence.py).

Objective (at the scenario's dt), minimised by Nelder-Mead from ``--x0`` (default: the values in
paper.yaml) and ``--starts - 1`` random starts within ``--spread`` of it, two in parallel:

    sum over the four times of ((t - t_paper) / t_paper)^2      (an event that never comes
                                                                 counts as t = 10 s, + 1)
    + 1 for each qualitative claim broken (binary dies before 10 s; ternary survives;
      ternary neutral before the binary's averse switch)
    + 4 * max(0, m_ternary(10 s) / m_max - 0.9)^2 * 100        (a survival margin: a ternary
                                                                 sensor at 99 % of m_max
                                                                 survives by coincidence)

``--robust`` averages that cost over the set and two fixed +-1 % copies of it (how the values
now in paper.yaml were fitted, on the element gradient). ``--check`` evaluates one set
(``--x0``, or the best of the search) the way issue 13 asks: the four times at dt, dt/2, dt/4,
dt/8 (converged: dt/2 and dt/4 within 5 % of dt/8; claims true at every dt), and the claims and
the 15 % band under each +-1 % change of the eight values. The final line is JSON with the
values at full precision (``repr``).

    python tools/tune_paper.py --scheme guidance.gradient=smoothed --starts 2 --budget 900
    python tools/tune_paper.py --scheme guidance.gradient=smoothed --x0 a,b,... --check
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "hazard_core"))

from hazard_core.errors import ScenarioError
from hazard_core.scenario import Scenario, load_scenario
from hazard_core.study import PAPER_EVENTS, event_time, run_policy

KEYS = ["parameters.source_amplitude", "parameters.source_x", "parameters.source_y",
        "parameters.source_width", "parameters.source_decay", "start_x", "start_y", "v_max"]
TIMED = [(k, t) for k, t in PAPER_EVENTS.items() if t is not None]
LO = np.array([5.0, 0.2, 0.1, 0.04, 0.0, 0.05, 0.05, 0.05])
HI = np.array([80.0, 0.95, 0.9, 0.4, 1.5, 0.95, 0.95, 0.8])


def overrides(v: Sequence[float]) -> dict[str, object]:
    out: dict[str, object] = {k: float(x) for k, x in zip(KEYS[:5], v[:5], strict=True)}
    out["sensors.sensor_0.position"] = [float(v[5]), float(v[6])]
    out["sensors.sensor_0.vehicle.v_max"] = float(v[7])
    return out


def current_values() -> list[float]:
    """The eight values as paper.yaml has them."""
    scn = load_scenario("paper")
    p = scn.to_dict()["parameters"]
    s = scn.sensors[0]
    return [float(p[k.split(".")[1]]) for k in KEYS[:5]] + [float(s.position[0]),
                                                            float(s.position[1]),
                                                            float(s.vehicle.v_max)]


def scenario_of(v: Sequence[float], scheme: dict[str, Any], dt: float | None = None) -> Scenario:
    ov = {**scheme, **overrides(v)}
    if dt is not None:
        ov["time.dt"] = dt
    return load_scenario("paper").with_overrides(ov)


def evaluate(scn: Scenario) -> dict[str, Any]:
    """The four times, the ternary sensor's fate and final mass, and the claims."""
    runs = {p: run_policy(scn, p) for p in ("binary", "ternary")}
    times = {f"{p}/{m}": event_time(runs[p]["events"], m) for (p, m) in PAPER_EVENTS}
    tb, tn = times["binary/averse"], times["ternary/neutral"]
    claims = {"binary_dies": times["binary/inoperative"] is not None,
              "ternary_survives": times["ternary/inoperative"] is None,
              "neutral_before_binary_averse": tn is not None and tb is not None and tn < tb}
    m_max = scn.sensors[0].guidance.m_max
    return {"times": times, "claims": claims, "m_ternary_end": runs["ternary"]["mass"]["m"][-1],
            "m_max": m_max}


def cost_of(ev: dict[str, Any]) -> float:
    total = 0.0
    for (p, m), target in TIMED:
        t = ev["times"][f"{p}/{m}"]
        assert target is not None
        rel = ((10.0 - target) / target) ** 2 + 1.0 if t is None else ((t - target) / target) ** 2
        total += rel
    total += sum(0.0 if ok else 1.0 for ok in ev["claims"].values())
    total += 400.0 * max(0.0, ev["m_ternary_end"] / ev["m_max"] - 0.9) ** 2
    return total


# Fixed +-1 % directions of --robust (the fit of the current paper.yaml used them): a fit
# whose events flip when the values move by 1 % reproduces nothing.
DIRECTIONS = np.random.default_rng(12345).choice([-0.01, 0.01], size=(2, len(KEYS)))


class _DoneError(Exception):
    pass


def search(job: tuple[list[float], dict[str, Any], int, float, bool]
           ) -> tuple[float, list[float]]:
    """Nelder-Mead from x0 for at most ``iters`` evaluations or ``budget`` s; the best seen.
    ``robust``: the cost is averaged over the set and its two :data:`DIRECTIONS` copies."""
    x0, scheme, iters, budget, robust = job
    best: list[Any] = [math.inf, list(x0)]
    deadline = time.monotonic() + budget

    def cost(v: np.ndarray) -> float:
        if time.monotonic() > deadline:
            raise _DoneError
        if np.any(v < LO) or np.any(v > HI):
            return 1e3
        try:
            pts = [v] + ([v * (1 + d) for d in DIRECTIONS] if robust else [])
            c = float(np.mean([cost_of(evaluate(scenario_of(list(p), scheme))) for p in pts]))
        except (ScenarioError, ValueError):
            return 1e3
        if c < best[0]:
            best[0], best[1] = c, [float(x) for x in v]
        return c

    with contextlib.suppress(_DoneError):
        minimize(cost, np.array(x0), method="Nelder-Mead",
                 options={"maxfev": iters, "xatol": 1e-4, "fatol": 1e-5, "adaptive": True,
                          "initial_simplex": _simplex(np.array(x0))})
    return float(best[0]), list(best[1])


def _simplex(x0: np.ndarray) -> np.ndarray:
    """Initial simplex: 5 % steps of each value (Nelder-Mead's default 5 % too, but never a
    zero step)."""
    pts = [x0]
    for i in range(len(x0)):
        p = x0.copy()
        p[i] = p[i] * 1.05 if p[i] != 0 else 0.01
        pts.append(p)
    return np.array(pts)


def check(v: list[float], scheme: dict[str, Any], rel: float = 0.01) -> dict[str, Any]:
    """Issue 13's acceptance of one set: dt refinement and +-rel changes (module docstring)."""
    base = load_scenario("paper").with_overrides(scheme)
    dt0 = base.time.dt
    levels = [dt0, dt0 / 2, dt0 / 4, dt0 / 8]
    by_dt = [evaluate(scenario_of(v, scheme, dt)) for dt in levels]
    conv: dict[str, float | None] = {}
    for (p, m), _ in TIMED:
        key = f"{p}/{m}"
        ref = by_dt[-1]["times"][key]
        devs = [math.inf if (ref is None) != (e["times"][key] is None) else
                (0.0 if ref is None else abs(e["times"][key] - ref) / ref) for e in by_dt[1:3]]
        conv[key] = max(devs)
    converged = all(d is not None and d <= 0.05 for d in conv.values())
    claims_every_dt = all(all(e["claims"].values()) for e in by_dt)
    pert = []
    for i, key in enumerate(KEYS):
        for sgn in (-1.0, 1.0):
            w = list(v)
            w[i] = w[i] * (1 + sgn * rel)
            ev = evaluate(scenario_of(w, scheme))
            within = all(ev["times"][f"{p}/{m}"] is not None
                         and abs(ev["times"][f"{p}/{m}"] - t) / t <= 0.15
                         for (p, m), t in TIMED)
            pert.append({"change": f"{key} {sgn * rel * 100:+g}%", "times": ev["times"],
                         "claims_hold": all(ev["claims"].values()), "within_15pct": within})
    base_ev = by_dt[0]
    residuals = {f"{p}/{m}": (None if base_ev["times"][f"{p}/{m}"] is None else
                              (base_ev["times"][f"{p}/{m}"] - t) / t) for (p, m), t in TIMED}
    return {"values": [repr(x) for x in v], "overrides": overrides(v), "scheme": scheme,
            "dt_levels": levels, "by_dt": by_dt, "dt_worst_rel_dev": conv,
            "converged": converged, "claims_true_at_every_dt": claims_every_dt,
            "residuals": residuals,
            "claims_hold_fraction": sum(p["claims_hold"] for p in pert) / len(pert),
            "within_15pct_fraction": sum(p["within_15pct"] for p in pert) / len(pert),
            "perturbed": pert}


def _scheme(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep:
            raise SystemExit(f"error: --scheme {item}: expected KEY=VALUE")
        out[key] = yaml.safe_load(val)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scheme", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override of the scheme fitted on (repeatable)")
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--iters", type=int, default=400, help="evaluations per start at most")
    ap.add_argument("--budget", type=float, default=900.0, help="seconds per start at most")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--x0", help="comma-separated first start (the order of KEYS); default "
                    "the values in paper.yaml")
    ap.add_argument("--spread", type=float, default=0.1,
                    help="random starts: each value times 1 +- spread (uniform)")
    ap.add_argument("--robust", action="store_true",
                    help="average the cost over the set and two fixed +-1 %% copies of it")
    ap.add_argument("--check", action="store_true",
                    help="evaluate --x0 (no search) or the search's best by issue 13's rule")
    ap.add_argument("--workers", type=int, default=2, choices=(1, 2))
    args = ap.parse_args()
    scheme = _scheme(args.scheme)
    x0 = [float(v) for v in args.x0.split(",")] if args.x0 else current_values()
    if len(x0) != len(KEYS):
        raise SystemExit(f"error: --x0: {len(KEYS)} values ({', '.join(KEYS)})")
    best = x0
    if not (args.check and args.x0):
        rng = np.random.default_rng(args.seed)
        starts = [x0] + [list(np.clip(np.array(x0) * (1 + args.spread * (
            2 * rng.random(len(x0)) - 1)), LO, HI)) for _ in range(args.starts - 1)]
        jobs = [(s, scheme, args.iters, args.budget, args.robust) for s in starts]
        if args.workers == 1:
            results = [search(j) for j in jobs]
        else:
            with ProcessPoolExecutor(max_workers=2) as ex:
                results = list(ex.map(search, jobs))
        results.sort()
        for f, x in results:
            print(f"cost {f:9.5f}  " + ",".join(repr(v) for v in x))
        best = results[0][1]
        print(json.dumps({"cost": results[0][0], "values": [repr(v) for v in best],
                          "overrides": overrides(best)}))
    if args.check:
        res = check(best, scheme)
        for e, lv in zip(res["by_dt"], res["dt_levels"], strict=True):
            print(f"dt {lv:g}: " + ", ".join(
                f"{k} {'never' if t is None else f'{t:.3f}'}" for k, t in e["times"].items())
                + f"; m_t(10) {e['m_ternary_end']:.3f}; claims "
                + ("hold" if all(e["claims"].values()) else "BROKEN"))
        print(f"converged: {res['converged']} (worst dev {res['dt_worst_rel_dev']}); claims at "
              f"every dt: {res['claims_true_at_every_dt']}; residuals {res['residuals']}; "
              f"+-1 %: claims hold {res['claims_hold_fraction']:.0%}, all four within 15 % "
              f"{res['within_15pct_fraction']:.0%}")
        print(json.dumps(res))


if __name__ == "__main__":
    main()
