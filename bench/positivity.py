"""Positivity of the fields under each ``mesh.stabilization`` (issue 9, item 6).

Run from the repository root (``src/hazard_core`` is put on ``sys.path`` when ``hazard_core``
is not importable)::

    python bench/positivity.py                    # the paper scenario, t = 1 s; about 2 s
    python bench/positivity.py --scenario F.yaml --at 0.5

For each option (``none``, the paper's plain Galerkin, and ``supg``) it runs the scenario
in-process (:func:`hazard_core.simulation.simulate`: plant, observer and guidance) and reports,
for the true field u on every node of the grid (Dirichlet nodes included): min u and max u at
t = ``--at`` with the fraction of nodes below zero there (and min u over the unknowns alone: the
Dirichlet nodes hold 0), and min u / max u over the whole run
with the times they occur; the same over the run for the estimate u_hat; and each sensor's
final dose and events. The last output line is a JSON object with every figure.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if importlib.util.find_spec("hazard_core") is None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "hazard_core"))

import numpy as np

from hazard_core.galerkin import TensorMesh
from hazard_core.guidance import GuidanceOutput
from hazard_core.observer import ObserverOutput
from hazard_core.plant import Measurements
from hazard_core.scenario import STABILIZATIONS, Scenario, load_scenario
from hazard_core.simulation import simulate
from report import rounded  # bench/report.py (the script's folder is on sys.path)


@dataclass
class Extrema:
    """Running min / max of the true field and the estimate, and a snapshot at step k_at."""

    k_at: int
    mesh: TensorMesh
    truth_min: tuple[float, float] = (math.inf, math.nan)  # (value, t)
    truth_max: tuple[float, float] = (-math.inf, math.nan)
    estimate_min: tuple[float, float] = (math.inf, math.nan)
    estimate_max: tuple[float, float] = (-math.inf, math.nan)
    at: dict[str, float] = field(default_factory=dict)

    def record(self, meas: Measurements, obs: ObserverOutput, guid: GuidanceOutput) -> None:
        assert obs.error is not None
        u = obs.estimate + obs.error  # u_hat + (u - u_hat): the truth to round-off
        lo, hi = float(u.min()), float(u.max())
        if lo < self.truth_min[0]:
            self.truth_min = (lo, obs.t)
        if hi > self.truth_max[0]:
            self.truth_max = (hi, obs.t)
        elo, ehi = float(obs.estimate.min()), float(obs.estimate.max())
        if elo < self.estimate_min[0]:
            self.estimate_min = (elo, obs.t)
        if ehi > self.estimate_max[0]:
            self.estimate_max = (ehi, obs.t)
        if meas.k == self.k_at:
            free = self.mesh.from_full(u)  # the unknowns: Dirichlet nodes hold 0 exactly
            self.at = {"t": obs.t, "min": lo, "max": hi, "interior_min": float(free.min()),
                       "negative_fraction": float(np.mean(u < 0.0))}


def measure(scenario: Scenario, stabilization: str, at: float) -> dict[str, Any]:
    scn = scenario.with_overrides({"mesh.stabilization": stabilization})
    k_at = round(at / scn.time.dt)
    if not 0 <= k_at <= scn.time.steps:
        raise SystemExit(f"--at {at}: allowed a time in [0, {scn.time.t_end}] s")
    rec = Extrema(k_at, TensorMesh(scn.domain.lx, scn.domain.ly, scn.mesh.nx, scn.mesh.ny,
                                   frozenset(s for s, b in scn.boundary.items()
                                             if b.kind == "dirichlet")))
    res = simulate(scn, [rec])
    doses = {spec.name: meter.m for spec, meter in zip(scn.sensors, res.plant.meters,
                                                         strict=True)}
    return {
        "at": rec.at,
        "run": {"min": rec.truth_min[0], "t_min": rec.truth_min[1],
                "max": rec.truth_max[0], "t_max": rec.truth_max[1]},
        "estimate_run": {"min": rec.estimate_min[0], "t_min": rec.estimate_min[1],
                         "max": rec.estimate_max[0], "t_max": rec.estimate_max[1]},
        "final_dose": doses,
        "events": {name: [f"{e.mode.value}@{e.t:.2f}" for e in evs]
                   for name, evs in res.events.items()},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper", help="'paper' or a scenario YAML file")
    ap.add_argument("--at", type=float, default=1.0, help="snapshot time (s), default 1")
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario)
    out: dict[str, Any] = {"scenario": scenario.name, "t_end": scenario.time.t_end}
    for st in STABILIZATIONS:
        r = measure(scenario, st, args.at)
        out[st] = r
        a, run, est = r["at"], r["run"], r["estimate_run"]
        print(f"{st:5s} t = {a['t']:.2f} s: min u {a['min']:+.4f} (unknowns "
              f"{a['interior_min']:+.4f})  max u {a['max']:.4f}  "
              f"{100 * a['negative_fraction']:.1f} % of nodes < 0 | over the run: "
              f"min u {run['min']:+.4f} (t {run['t_min']:.2f})  max u {run['max']:.4f} "
              f"(t {run['t_max']:.2f}) | estimate: min {est['min']:+.4f}  max {est['max']:.4f}")
        print(f"      events {r['events']}  final dose {rounded(r['final_dose'])}")
    print(json.dumps(rounded(out, 5)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
