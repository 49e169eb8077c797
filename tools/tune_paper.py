"""Fit the paper scenario's unstated values to the paper's four event times (development tool).

The paper gives neither the source b(x, y) f_d(t), nor the sensor's start, nor v_max. This
searches them (Nelder-Mead from several starts, in parallel) to bring the four reported times
(binary: averse 1.24 s, inoperative 5.52 s; ternary: neutral 0.68 s, averse 2.04 s) as close as
possible while the qualitative claims hold (binary dies before 10 s, ternary survives, neutral
before the binary's averse switch). Prints the best parameter set as scenario overrides.

    python tools/tune_paper.py [--starts 6] [--iters 150]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "hazard_core"))

from hazard_core.scenario import ScenarioError, load_scenario
from hazard_core.study import PAPER_EVENTS, event_time, run_policy

KEYS = ["parameters.source_amplitude", "parameters.source_x", "parameters.source_y",
        "parameters.source_width", "parameters.source_decay", "start_x", "start_y", "v_max"]


def overrides(v: np.ndarray) -> dict[str, object]:
    out: dict[str, object] = {k: float(x) for k, x in zip(KEYS[:5], v[:5], strict=True)}
    out["sensors.sensor_0.position"] = [float(v[5]), float(v[6])]
    out["sensors.sensor_0.vehicle.v_max"] = float(v[7])
    return out


# Fixed +-1 % directions for the robust cost: a fit whose events flip when the chosen
# values move by 1 % (or are rounded) reproduces nothing, so --robust averages the residuals
# over the fit and these two perturbed copies of it.
DIRECTIONS = np.random.default_rng(12345).choice([-0.01, 0.01], size=(2, len(KEYS)))
ROBUST = False


def cost(v: np.ndarray) -> float:
    if not ROBUST:
        return single_cost(v)
    return float(np.mean([single_cost(v)] + [single_cost(v * (1 + d)) for d in DIRECTIONS]))


def single_cost(v: np.ndarray) -> float:
    try:
        scn = load_scenario("paper").with_overrides(overrides(v))
    except (ScenarioError, ValueError):
        return 1e3
    total = 0.0
    for (policy, mode), target in PAPER_EVENTS.items():
        events = run_policy(scn, policy)["events"]
        t = event_time(events, mode)
        if target is None:
            total += 0.0 if t is None else 25.0 + (10.0 - t) ** 2
        else:
            total += (10.0 - target) ** 2 + 25.0 if t is None else (t - target) ** 2
    return total


def search(x0: list[float], iters: int, robust: bool = False) -> tuple[float, list[float]]:
    global ROBUST
    ROBUST = robust
    res = minimize(cost, np.array(x0), method="Nelder-Mead",
                   options={"maxfev": iters, "xatol": 1e-3, "fatol": 1e-4, "adaptive": True})
    return float(res.fun), [float(x) for x in res.x]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=6)
    ap.add_argument("--iters", type=int, default=150)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--x0", help="comma-separated first start (same order as the output)")
    ap.add_argument("--robust", action="store_true",
                    help="average the cost over the fit and two +-1 %% perturbations of it")
    ap.add_argument("--spread", type=float, default=1.0,
                    help="random starts around --x0: relative spread (default: the full box)")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    lo = np.array([5.0, 0.2, 0.1, 0.04, 0.0, 0.1, 0.1, 0.05])
    hi = np.array([60.0, 0.9, 0.8, 0.2, 1.5, 0.9, 0.9, 0.8])
    starts = [list(lo + (hi - lo) * rng.random(len(lo))) for _ in range(args.starts)]
    if args.x0:
        x0 = np.array([float(v) for v in args.x0.split(",")])
        starts[0] = list(x0)
        if args.spread < 1.0:
            for i in range(1, len(starts)):
                starts[i] = list(x0 * (1 + args.spread * (2 * rng.random(len(x0)) - 1)))
    with ProcessPoolExecutor(max_workers=2) as ex:
        results = list(ex.map(search, starts, [args.iters] * len(starts),
                               [args.robust] * len(starts)))
    results.sort()
    for f, x in results:
        print(f"cost {f:9.4f}  " + " ".join(f"{v:.4f}" for v in x))
    best = results[0][1]
    print(json.dumps({"cost": results[0][0], "overrides": overrides(np.array(best))}))
    if not math.isfinite(results[0][0]):
        sys.exit(1)


if __name__ == "__main__":
    main()
