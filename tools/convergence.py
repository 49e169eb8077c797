"""What makes the paper study's event times converge in dt? (issue 13, item 2; development tool)

Each candidate cause is changed ONE AT A TIME against the paper scenario (21 elements, plain
Galerkin, per-axis sign law, element gradient), and every variant is run at dt = 0.02, 0.01,
0.005, 0.0025, 0.00125 s (the issue's table) for both policies:

- ``paper``: the default scenario (the reference row);
- ``edge_average``: the element gradient's edge rule; a point on an element edge (within
  1e-9 h) takes the mean of the gradients of the elements on either side instead of the
  right/upper element's. The run also counts the steps at which the sensor was on an edge;
- ``footprint``: the error gradient averaged over a Gaussian sensor footprint (a kernel c_I of
  eq. (3), standard deviation sigma = one cell): grad (c * e)(xi) = int e(z) (z - xi) / sigma^2
  c(z - xi) dz, by an 8 x 8 Gauss-Hermite product rule on values of e (e extended constantly
  beyond the walls, as hazard_core.guidance.footprint_gradient does);
- ``smoothed``: ``guidance.gradient: smoothed`` (recovered nodal gradient, continuous);
- ``unit``: ``guidance.direction: unit`` (the unit-gradient law (11));
- ``mesh42``, ``mesh84``: 42 x 42 and 84 x 84 elements;
- ``supg``: ``mesh.stabilization: supg`` (plant and estimator).

Converged, by issue 13's rule (item 3): each of the four event times (binary averse and death,
ternary neutral and averse) at dt/2 and dt/4 (0.005, 0.0025 s) within 5 % of its dt/8
(0.00125 s) value, and every qualitative claim (binary dies before 10 s, ternary survives,
neutral before the binary's averse switch) the same at every dt. The figures
(``--figures``, matplotlib, into docs/): convergence_times.png (each event time against dt per
variant) and convergence_paths.png (the averse sensors' paths per variant and dt: the binary
sensor's from its averse switch to its death, the ternary one's from its averse switch, if any).
``--plot-robustness FILE`` draws docs/robustness_{changes,dt}.png from ``python -m
hazard_core.study paper --robustness --json > FILE`` instead. "path / net" is the ternary
sensor's path length from its averse switch to the end of the run over its net displacement
(the issue's jitter measure; "-" when it never turns averse).

    python tools/convergence.py [--variants paper,unit] [--dts 0.02,0.01] [--workers 2]
                                [--figures] [--json-out FILE] [--cache DIR]
    python tools/convergence.py --plot-robustness rob.json

Prints one table per variant, then a summary, then one JSON line (all numbers).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "hazard_core"))

from hazard_core import galerkin  # noqa: E402
from hazard_core.scenario import Scenario, load_scenario  # noqa: E402
from hazard_core.simulation import simulate  # noqa: E402

DTS = (0.02, 0.01, 0.005, 0.0025, 0.00125)
EVENTS = (("binary", "averse"), ("binary", "inoperative"), ("ternary", "neutral"),
          ("ternary", "averse"), ("ternary", "inoperative"))
CONVERGENCE_EVENTS = EVENTS[:4]
TOL = 0.05

VARIANTS: dict[str, dict[str, Any]] = {
    "paper": {},
    "edge_average": {"patch": "edge"},
    "footprint": {"patch": "gauss"},
    "smoothed": {"overrides": {"guidance.gradient": "smoothed"}},
    "unit": {"overrides": {"guidance.direction": "unit"}},
    "mesh42": {"overrides": {"mesh.nx": 42, "mesh.ny": 42}},
    "mesh84": {"overrides": {"mesh.nx": 84, "mesh.ny": 84}},
    "supg": {"overrides": {"mesh.stabilization": "supg"}},
}

_ORIGINAL_GRADIENT = galerkin.TensorMesh.gradient_at
_GH_Z, _GH_W = np.polynomial.hermite.hermgauss(8)  # nodes/weights for weight exp(-z^2)


def _edge_average_gradient(self: galerkin.TensorMesh, full: Any, x: float,
                           y: float) -> tuple[float, float]:
    """Element gradient, but on an edge (within 1e-9 h) the mean of both sides' gradients."""
    tol = 1e-9
    xs = [x]
    ys = [y]
    fx, fy = x / self.hx, y / self.hy
    if abs(fx - round(fx)) < tol and 0 < round(fx) < self.nx:
        xs = [round(fx) * self.hx - 0.5e-12, round(fx) * self.hx + 0.5e-12]
    if abs(fy - round(fy)) < tol and 0 < round(fy) < self.ny:
        ys = [round(fy) * self.hy - 0.5e-12, round(fy) * self.hy + 0.5e-12]
    gx = gy = 0.0
    for px in xs:
        for py in ys:
            a, b = _ORIGINAL_GRADIENT(self, full, px, py)
            gx += a
            gy += b
    n = len(xs) * len(ys)
    return gx / n, gy / n


def _gauss_footprint_gradient(self: galerkin.TensorMesh, full: Any, x: float,
                              y: float) -> tuple[float, float]:
    """Gradient of the error smoothed by a Gaussian footprint (sigma = max(hx, hy))."""
    sigma = max(self.hx, self.hy)
    off = math.sqrt(2.0) * sigma * _GH_Z
    px = np.clip(x + off, 0.0, self.lx)
    py = np.clip(y + off, 0.0, self.ly)
    f = np.asarray(full).reshape(self.nx + 1, self.ny + 1)
    ex = np.minimum((px / self.hx).astype(int), self.nx - 1)
    ey = np.minimum((py / self.hy).astype(int), self.ny - 1)
    s = px / self.hx - ex
    r = py / self.hy - ey
    # bilinear values on the tensor grid of sample points: e[i, j] at (px[i], py[j])
    e = ((1 - s)[:, None] * (1 - r)[None, :] * f[ex[:, None], ey[None, :]]
         + s[:, None] * (1 - r)[None, :] * f[ex[:, None] + 1, ey[None, :]]
         + (1 - s)[:, None] * r[None, :] * f[ex[:, None], ey[None, :] + 1]
         + s[:, None] * r[None, :] * f[ex[:, None] + 1, ey[None, :] + 1])
    w = np.outer(_GH_W, _GH_W) / math.pi  # weights of the unit Gaussian density
    gx = float(np.sum(w * e * (math.sqrt(2.0) * _GH_Z / sigma)[:, None]))
    gy = float(np.sum(w * e * (math.sqrt(2.0) * _GH_Z / sigma)[None, :]))
    return gx, gy


class PathRecorder:
    """Every step: the first sensor's pose and mode; counts steps on an element edge."""

    def __init__(self, hx: float, hy: float) -> None:
        self.hx, self.hy = hx, hy
        self.t: list[float] = []
        self.xy: list[tuple[float, float]] = []
        self.mode: list[str] = []
        self.on_edge = 0
        self.mass = math.nan

    def record(self, meas: Any, obs: Any, guid: Any) -> None:
        x, y = float(meas.positions[0][0]), float(meas.positions[0][1])
        self.t.append(float(meas.t))
        self.xy.append((x, y))
        self.mode.append(guid.health[0].mode.value)
        self.mass = float(guid.health[0].mass)
        fx, fy = x / self.hx, y / self.hy
        if abs(fx - round(fx)) < 1e-9 or abs(fy - round(fy)) < 1e-9:
            self.on_edge += 1


def variant_scenario(variant: str, dt: float) -> Scenario:
    spec = VARIANTS[variant]
    ov: dict[str, Any] = {"time.dt": dt, **spec.get("overrides", {})}
    return load_scenario("paper").with_overrides(ov)


CACHE: Path | None = None


def run_job(job: tuple[str, float, str]) -> dict[str, Any]:
    """One (variant, dt, policy) run (read from / written to ``--cache`` if given)."""
    if CACHE is not None:
        f = CACHE / f"{job[0]}_{job[1]:g}_{job[2]}.json"
        if f.exists():
            out: dict[str, Any] = json.loads(f.read_text())
            return out
        out = _run_job(job)
        f.write_text(json.dumps(out))
        return out
    return _run_job(job)


def _set_cache(cache: Path | None) -> None:
    global CACHE
    CACHE = cache


def _run_job(job: tuple[str, float, str]) -> dict[str, Any]:
    """One (variant, dt, policy) run: events, final mass, path figures."""
    variant, dt, policy = job
    patch = VARIANTS[variant].get("patch")
    galerkin.TensorMesh.gradient_at = (  # type: ignore[method-assign]
        _edge_average_gradient if patch == "edge"
        else _gauss_footprint_gradient if patch == "gauss" else _ORIGINAL_GRADIENT)
    scn = variant_scenario(variant, dt).with_policy(policy)
    hx, hy = scn.domain.lx / scn.mesh.nx, scn.domain.ly / scn.mesh.ny
    rec = PathRecorder(hx, hy)
    t0 = time.perf_counter()
    res = simulate(scn, [rec])
    wall = time.perf_counter() - t0
    name = scn.sensors[0].name
    events = [{"t": e.t, "mode": e.mode.value, "m": e.m} for e in res.events[name]]
    xy = np.array(rec.xy)
    averse = [i for i, m in enumerate(rec.mode) if m == "averse"]
    ratio = None
    if len(averse) > 1:
        seg = xy[averse[0]:]
        path = float(np.sum(np.hypot(*np.diff(seg, axis=0).T)))
        net = float(np.hypot(*(seg[-1] - seg[0])))
        ratio = path / net if net > 0 else math.inf
    stride = max(1, round(0.0025 / dt))  # paths sampled every 2.5 ms for the figure
    keep = xy[averse[0]::stride] if averse else xy[:0]
    return {"variant": variant, "dt": dt, "policy": policy, "events": events,
            "m_end": rec.mass,
            "path_over_net": ratio, "on_edge_steps": rec.on_edge, "steps": len(rec.t),
            "averse_path": keep.round(5).tolist(), "wall_s": wall}


def first(events: Sequence[Mapping[str, Any]], mode: str) -> float | None:
    for ev in events:
        if ev["mode"] == mode:
            return float(ev["t"])
    return None


def analyse(results: Sequence[Mapping[str, Any]], variants: Sequence[str],
            dts: Sequence[float]) -> dict[str, Any]:
    """Per variant: the event times at each dt, claims, and the convergence verdict."""
    by = {(r["variant"], r["dt"], r["policy"]): r for r in results}
    out: dict[str, Any] = {}
    for v in variants:
        rows = []
        for dt in dts:
            times = {f"{p}/{m}": first(by[(v, dt, p)]["events"], m) for p, m in EVENTS}
            b_dead = times["binary/inoperative"]
            claims = {
                "four_events_occur": all(times[f"{p}/{m}"] is not None
                                         for p, m in CONVERGENCE_EVENTS),
                "binary_dies": b_dead is not None,
                "ternary_survives": times["ternary/inoperative"] is None,
                "neutral_before_binary_averse": (
                    times["ternary/neutral"] is not None and times["binary/averse"] is not None
                    and times["ternary/neutral"] < times["binary/averse"]),
            }
            rows.append({"dt": dt, "times": times, "claims": claims,
                         "m_end": {p: by[(v, dt, p)]["m_end"] for p in ("binary", "ternary")},
                         "path_over_net": by[(v, dt, "ternary")]["path_over_net"],
                         "on_edge_steps": by[(v, dt, "ternary")]["on_edge_steps"]
                         + by[(v, dt, "binary")]["on_edge_steps"],
                         "wall_s": by[(v, dt, "ternary")]["wall_s"]
                         + by[(v, dt, "binary")]["wall_s"]})
        out[v] = {"rows": rows, **verdict(rows)}
    return out


def verdict(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Issue 13's rule on the last three dts (dt/2, dt/4 against dt/8 for dt = 0.01)."""
    ref, mids = rows[-1], rows[-3:-1]
    worst: dict[str, float | None] = {}
    ok = True
    for p, m in CONVERGENCE_EVENTS:
        key = f"{p}/{m}"
        t_ref = ref["times"][key]
        devs = []
        for r in mids:
            t = r["times"][key]
            if t is None or t_ref is None:
                devs.append(math.inf if (t is None) != (t_ref is None) else 0.0)
            else:
                devs.append(abs(t - t_ref) / t_ref)
        worst[key] = max(devs) if devs else None
        ok = ok and all(d <= TOL for d in devs)
    claims_same = all(r["claims"] == rows[0]["claims"] for r in rows)
    claims_all = all(all(r["claims"].values()) for r in rows)
    return {"converged": ok and claims_same, "worst_rel_dev": worst,
            "claims_same_at_every_dt": claims_same, "claims_true_at_every_dt": claims_all}


def _t(t: float | None) -> str:
    return "never" if t is None else f"{t:.3f}"


def table(name: str, a: Mapping[str, Any]) -> str:
    head = (f"{'dt (s)':>8} {'b averse':>9} {'b death':>8} {'t neutral':>9} {'t averse':>9} "
            f"{'t death':>8} {'m_t(10)':>8} {'path/net':>9} {'on edge':>7} claims (4ev, b dies, "
            "t survives, neutral first)")
    lines = [f"== {name}: converged {'yes' if a['converged'] else 'NO'}; worst |t - t(dt/8)| / "
             "t(dt/8) at dt/2, dt/4: " + ", ".join(
                 f"{k} {'-' if v is None else ('inf' if v == math.inf else f'{v:.1%}')}"
                 for k, v in a["worst_rel_dev"].items()), head, "-" * len(head)]
    for r in a["rows"]:
        t = r["times"]
        pn = r["path_over_net"]
        c = r["claims"]
        lines.append(
            f"{r['dt']:>8g} {_t(t['binary/averse']):>9} {_t(t['binary/inoperative']):>8} "
            f"{_t(t['ternary/neutral']):>9} {_t(t['ternary/averse']):>9} "
            f"{_t(t['ternary/inoperative']):>8} {r['m_end']['ternary']:8.3f} "
            f"{'-' if pn is None else f'{pn:9.1f}':>9} {r['on_edge_steps']:>7} "
            + "".join("Y" if c[k] else "n" for k in
                      ("four_events_occur", "binary_dies", "ternary_survives",
                       "neutral_before_binary_averse")))
    return "\n".join(lines)


def figures(results: Sequence[Mapping[str, Any]], summary: Mapping[str, Any],
            dts: Sequence[float], outdir: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary)
    written = []
    # event times against dt
    fig, axes = plt.subplots(1, len(CONVERGENCE_EVENTS) + 1, figsize=(19, 4.2))
    for ax, (p, m) in zip(axes, (*CONVERGENCE_EVENTS, ("ternary", "inoperative")),
                          strict=True):
        key = f"{p}/{m}"
        for v in names:
            ts = [r["times"][key] for r in summary[v]["rows"]]
            ys = [np.nan if t is None else t for t in ts]
            ax.semilogx(list(dts), ys, "o-" if v != "edge_average" else "s--", label=v,
                        ms=4 if v != "edge_average" else 7, mfc="none" if v == "edge_average"
                        else None, zorder=3 if v == "paper" else 2)
        ax.set_title(f"{p} {m if m != 'inoperative' else 'death'}"
                     + (" (missing = never)" if m == "inoperative" else ""))
        ax.set_xlabel("dt (s)")
        ax.set_xticks(list(dts))
        ax.set_xticklabels([f"{d:g}" for d in dts], fontsize=7)
        ax.minorticks_off()
        ax.invert_xaxis()
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("event time (s)")
    axes[-1].legend(fontsize=7)
    fig.tight_layout()
    path = outdir / "convergence_times.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(str(path))
    # the averse sensors' paths per variant and dt (binary: from its averse switch to its
    # death; ternary: from its averse switch, if any), zoomed on the paths, mesh lines grey
    by = {(r["variant"], r["dt"], r["policy"]): r for r in results}
    cols = 4
    rws = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rws, cols, figsize=(4.2 * cols, 4.4 * rws), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, v in zip(axes.flat, names, strict=False):
        nx = VARIANTS[v].get("overrides", {}).get("mesh.nx", 21)
        allpts = []
        for c, dt in zip(colors, dts, strict=False):
            for policy, ls in (("binary", "-"), ("ternary", ":")):
                pts = np.array(by[(v, dt, policy)]["averse_path"])
                if len(pts):
                    allpts.append(pts)
                    ax.plot(pts[:, 0], pts[:, 1], ls, color=c, lw=0.9,
                            label=f"dt {dt:g}" if policy == "binary" else None)
                    ax.plot(pts[0, 0], pts[0, 1], "o", color=c, ms=3)
                    ax.plot(pts[-1, 0], pts[-1, 1], "x", color=c, ms=5)
        if allpts:
            both = np.vstack(allpts)
            lo, hi = both.min(axis=0), both.max(axis=0)
            half = max(float(np.max(hi - lo)) / 2 * 1.15, 1.5 / nx)
            mid = (lo + hi) / 2
            ax.set_xlim(mid[0] - half, mid[0] + half)
            ax.set_ylim(mid[1] - half, mid[1] + half)
        for gl in np.linspace(0, 1, nx + 1):
            ax.axvline(gl, color="0.88", lw=0.5, zorder=0)
            ax.axhline(gl, color="0.88", lw=0.5, zorder=0)
        ax.set_aspect("equal")
        ax.set_title(f"{v}: averse paths (binary -, ternary :)", fontsize=9)
        ax.legend(fontsize=6, loc="best")
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle("o = averse switch, x = end of run (or death); grey = mesh lines", fontsize=9)
    fig.tight_layout()
    path = outdir / "convergence_paths.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(str(path))
    return written


def plot_robustness(doc: Mapping[str, Any], outdir: Path, tag: str = "") -> list[str]:
    """docs/robustness_changes.png (each event time under each +-1 % change) and
    docs/robustness_dt.png (each event time against dt) from ``study --robustness --json``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sys.path.insert(0, str(ROOT / "src" / "hazard_core"))
    from hazard_core.study import PAPER_EVENTS, event_times

    base = event_times(doc["base"]["runs"])
    evs = list(base)
    t_end = 10.0
    rows = [("base", base)] + [(p["change"], event_times(p["runs"])) for p in doc["perturbed"]]
    fig, axes = plt.subplots(1, len(evs), figsize=(4.0 * len(evs), 0.28 * len(rows) + 1.6),
                             sharey=True)
    for ax, ev in zip(axes, evs, strict=True):
        policy, mode = ev.split("/")
        paper = PAPER_EVENTS[(policy, mode)]
        for k, (_, times) in enumerate(rows):
            t = times[ev]
            if t is None:
                ax.plot([t_end + 0.3], [k], "x", color="tab:red")
            else:
                ax.plot([t], [k], "o", color="k" if k == 0 else "tab:blue", ms=4)
        if paper is not None:
            ax.axvline(paper, color="tab:green", ls="--", lw=1, label="paper")
        if base[ev] is not None:
            ax.axvline(base[ev], color="0.5", lw=0.8, label="base")
        ax.set_xlim(0, t_end + 0.6)
        ax.set_title(f"{policy} {'death' if mode == 'inoperative' else mode}\n"
                     "(x = never within 10 s)", fontsize=9)
        ax.set_xlabel("event time (s)")
        ax.grid(alpha=0.3)
    axes[0].set_yticks(range(len(rows)))
    axes[0].set_yticklabels([r[0] for r in rows], fontsize=7)
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    written = []
    path = outdir / f"robustness_changes{tag}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(str(path))
    dts = [r["dt"] for r in doc["dt_refinement"]]
    levels = [event_times(r["runs"]) for r in doc["dt_refinement"]]
    fig, axes = plt.subplots(1, len(evs), figsize=(3.6 * len(evs), 3.4))
    for ax, ev in zip(axes, evs, strict=True):
        policy, mode = ev.split("/")
        paper = PAPER_EVENTS[(policy, mode)]
        ys = [t_end + 0.3 if lv[ev] is None else lv[ev] for lv in levels]
        ax.semilogx(dts, ys, "o-", color="k")
        ax.set_xticks(dts)
        ax.set_xticklabels([f"{d:g}" for d in dts], fontsize=7)
        ax.minorticks_off()
        for d, lv in zip(dts, levels, strict=True):
            if lv[ev] is None:
                ax.plot([d], [t_end + 0.3], "x", color="tab:red", ms=8)
        if paper is not None:
            ax.axhline(paper, color="tab:green", ls="--", lw=1, label="paper")
        ax.invert_xaxis()
        ax.set_ylim(0, t_end + 0.6)
        ax.set_xlabel("dt (s)")
        ax.set_title(f"{policy} {'death' if mode == 'inoperative' else mode}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("event time (s); x = never")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path = outdir / f"robustness_dt{tag}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(str(path))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--dts", default=",".join(f"{d:g}" for d in DTS))
    ap.add_argument("--workers", type=int, default=2, choices=(1, 2))
    ap.add_argument("--figures", action="store_true", help="write docs/convergence_*.png")
    ap.add_argument("--json-out", help="also write all results (with paths) to this file")
    ap.add_argument("--plot-robustness", metavar="FILE.json",
                    help="only draw docs/robustness_{changes,dt}.png from the output of "
                    "`python -m hazard_core.study paper --robustness --json`")
    ap.add_argument("--tag", default="",
                    help="with --plot-robustness: suffix of the file names (robustness_dt<TAG>)")
    ap.add_argument("--cache", metavar="DIR",
                    help="keep each run's result in DIR and reuse it (an interrupted "
                    "experiment resumes)")
    args = ap.parse_args(argv)
    global CACHE
    if args.cache:
        CACHE = Path(args.cache)
        CACHE.mkdir(parents=True, exist_ok=True)
    if args.plot_robustness:
        try:
            doc = json.loads(Path(args.plot_robustness).read_text())
        except (OSError, ValueError) as exc:
            print(f"error: --plot-robustness {args.plot_robustness}: {exc}", file=sys.stderr)
            return 2
        for p in plot_robustness(doc, ROOT / "docs", args.tag):
            print(f"wrote {p}", file=sys.stderr)
        return 0
    variants = [v for v in args.variants.split(",") if v]
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        print(f"error: --variants {bad[0]}: allowed {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    dts = [float(d) for d in args.dts.split(",")]
    if len(dts) < 3:
        print("error: --dts: at least three steps (the rule compares the last two to the "
              "finest)", file=sys.stderr)
        return 2
    jobs = [(v, dt, p) for v in variants for dt in dts for p in ("binary", "ternary")]
    # the fine-mesh variants last, so the other tables arrive (in --cache) early
    jobs.sort(key=lambda j: ("mesh" in j[0], "84" in j[0]))
    if args.workers == 1:
        results = [run_job(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=2, initializer=_set_cache,
                                 initargs=(CACHE,)) as pool:
            results = list(pool.map(run_job, jobs))
    summary = analyse(results, variants, dts)
    for v in variants:
        print(table(v, summary[v]))
        print()
    print("summary: variant, converged, claims true at every dt")
    for v in variants:
        a = summary[v]
        print(f"  {v:14} {'yes' if a['converged'] else 'NO ':4} "
              f"{'yes' if a['claims_true_at_every_dt'] else 'no'}")
    if args.figures:
        for p in figures(results, summary, dts, ROOT / "docs"):
            print(f"wrote {p}", file=sys.stderr)
    if args.json_out:
        Path(args.json_out).write_text(json.dumps({"results": results, "summary": summary}))
    print(json.dumps({"dts": dts, "summary": summary}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
