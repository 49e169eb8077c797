"""``hazard report``: the paper's Figs. 5 and 6, trajectories and modes, and report.md, from bags.

    write_report([open_bag("bags/paper_binary"), open_bag("bags/paper_ternary")])

writes into ``out`` (default: the directory that holds the first bag):

- ``fig5_mass.png``: accumulated mass m(t) of each bag's first sensor (eqs. (8)-(9)), one line
  per bag labelled by policy, with m_thresh, the neutral band m_thresh +- eps (Table II) and
  m_max, and the located events (mode switches, m_max reached) marked and labelled with their
  time; for the ``paper`` scenario the paper's event times are drawn as hollow markers.
- ``fig6_l2_error.png``: the L2(Omega) error norm ||e(t)|| = ||u - u_hat||, on a linear axis
  (as the paper's Fig. 6) and on a log axis beside it: the norm falls by 1.5 decades over the
  run, so on the linear axis everything after a few seconds lies on the floor, and the log
  axis shows the late decay and where the policies part.
- ``trajectories.png``: rows = bags, columns = snapshot times: the error field /observer/error
  at that time with the sensor paths up to it, coloured by mode, the current position marked.
- ``modes.png``: each bag's and sensor's mode over time as coloured bars.
- ``report.md``: the bags, the event-time table next to the paper's (Section VI), the L2 errors
  at 1, 2, 5, 10 s, the figures, and a line per damaged bag, per bag whose recorder joined
  late (its first stamp after t = 0; such a bag is not "intact"), and per topic with messages
  that did not decode (counted and left out).

Mode colours (:data:`MODE_COLORS`) and policy colours (:data:`POLICY_COLORS`, those of
``hazard_core.plot``) are the same in every figure. Each bag is read once (its diagnostics,
odometry, L2 norms and only the snapshot stamps of the error field). Figures are drawn on
matplotlib's Agg canvas without pyplot, so nothing needs a display. A bag not recorded from
the hazard graph raises ForeignBagError.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import patheffects
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from hazard_bag.export import field_values_yx
from hazard_bag.reader import Bag, late_text
from hazard_bag.series import RunSeries, SensorSeries, bag_scenario, load_run
from hazard_core.study import L2_TIMES, PAPER_EVENTS, event_time
from hazard_msgs_py.names import Modes, Topics

__all__ = ["FIGURES", "MODE_COLORS", "POLICY_COLORS", "Report", "write_report"]

FIGURES = ("fig5_mass.png", "fig6_l2_error.png", "trajectories.png", "modes.png")
REPORT_MD = "report.md"
DPI = 120
SNAPSHOT_FRACTIONS = (0.1, 1 / 3, 2 / 3, 1.0)
"""Snapshot times of trajectories.png, as fractions of the longest bag's recorded span."""

MODE_COLORS = {Modes.SENSITIVE: "#2ca02c", Modes.NEUTRAL: "#ffb000",
               Modes.AVERSE: "#c000c0", Modes.INOPERATIVE: "#303030"}
MODE_MARKERS = {Modes.SENSITIVE: "o", Modes.NEUTRAL: "s", Modes.AVERSE: "^",
                Modes.INOPERATIVE: "X"}
POLICY_COLORS = {"binary": "#d62728", "ternary": "#1f77b4"}
_SPARE_COLORS = ("#8c564b", "#17becf", "#7f7f7f", "#bcbd22", "#e377c2", "#9467bd", "#ff7f0e")
EVENT_NAMES = {("binary", Modes.AVERSE): "sensitive -> averse",
               ("binary", Modes.INOPERATIVE): "m_max reached (inoperative)",
               ("ternary", Modes.NEUTRAL): "sensitive -> neutral",
               ("ternary", Modes.AVERSE): "neutral -> averse",
               ("ternary", Modes.INOPERATIVE): "m_max reached (inoperative)"}


@dataclass
class Report:
    """What :func:`write_report` wrote; ``str()`` lists the files, one per line."""

    directory: Path
    markdown: Path
    figures: list[Path]
    seconds: float = 0.0
    """Wall time of reading the bags and writing everything, s."""

    @property
    def files(self) -> list[Path]:
        return [*self.figures, self.markdown]

    def __str__(self) -> str:
        return "\n".join(str(p) for p in self.files)


@dataclass
class _Run:
    """One bag's series and how it is drawn."""

    bag: Bag
    series: RunSeries
    label: str
    color: str
    dt: float
    end: float
    """Last recorded stamp (s, sim time)."""
    first: SensorSeries = field(init=False)

    def __post_init__(self) -> None:
        self.first = next(iter(self.series.sensors.values()), SensorSeries("none"))


def bag_location(bag: Bag) -> Path:
    """The bag's directory, or its file when it is a bare .mcap."""
    return bag.directory if bag.directory is not None else bag.file


def write_report(bags: Sequence[Bag], out: str | Path | None = None) -> Report:
    """Write the figures and report.md of ``bags`` (module docstring) into ``out``.

    Raises:
        ValueError: ``bags`` is empty.
        ForeignBagError: a bag was not recorded from the hazard graph.
    """
    if not bags:
        raise ValueError("write_report needs at least one bag")
    start = time.perf_counter()
    times = _snapshot_times(bags)
    runs = _runs(bags, times)
    directory = Path(out) if out is not None else bag_location(bags[0]).parent
    directory.mkdir(parents=True, exist_ok=True)
    figures = [directory / name for name in FIGURES]
    _save(_fig_mass(runs), figures[0])
    _save(_fig_l2(runs), figures[1])
    _save(_fig_trajectories(runs, times), figures[2])
    _save(_fig_modes(runs), figures[3])
    report = Report(directory, directory / REPORT_MD, figures)
    report.seconds = time.perf_counter() - start
    report.markdown.write_text(_markdown(runs, report.seconds))
    return report


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------


def _bag_span(bag: Bag) -> tuple[float, float]:
    """(dt, last stamp) in s, from the stored scenario and the error field's message count
    (lockstep: one field per step, stamps k dt), before anything is decoded."""
    scn = bag_scenario(bag) if bag.is_ours else None
    dt = scn.time.dt if scn else 0.01
    t_end = scn.time.t_end if scn else math.inf
    topic = bag.topics.get(Topics.OBSERVER_ERROR)
    if topic is None or topic.count == 0:
        return dt, 0.0 if math.isinf(t_end) else t_end
    return dt, min(t_end, (topic.count - 1) * dt)


def _snapshot_times(bags: Sequence[Bag]) -> list[float]:
    for bag in bags:
        bag.require_ours()  # before anything is read: a foreign bag fails fast
    spans = [_bag_span(b) for b in bags]
    dt = spans[0][0]
    end = max(s[1] for s in spans)
    times = sorted({round(f * end / dt) * dt for f in SNAPSHOT_FRACTIONS})
    return times or [0.0]


def _runs(bags: Sequence[Bag], times: Sequence[float]) -> list[_Run]:
    runs: list[_Run] = []
    used: set[str] = set()
    for bag in bags:
        series = load_run(bag, fields=[Topics.OBSERVER_ERROR], field_times=times)
        scn = series.scenario
        dt = scn.time.dt if scn else _step(series)
        stamps = [a[-1] for a in (series.l2_t, *(s.t for s in series.sensors.values()))
                  if len(a)]
        color = POLICY_COLORS.get(series.policy, "")
        if not color or color in used:
            color = next((c for c in _SPARE_COLORS if c not in used),
                         _SPARE_COLORS[len(runs) % len(_SPARE_COLORS)])
        used.add(color)
        runs.append(_Run(bag, series, series.policy, color, dt,
                         float(max(stamps)) if stamps else 0.0))
    labels = [r.label for r in runs]
    for r in runs:
        if labels.count(r.label) > 1:  # the same policy twice: say which bag
            r.label = f"{r.series.policy} ({bag_location(r.bag).name})"
    labels = [r.label for r in runs]
    for i, r in enumerate(runs):
        if labels.count(r.label) > 1:  # the same bag twice
            r.label = f"{r.label} #{labels[: i + 1].count(r.label)}"
    return runs


def _step(series: RunSeries) -> float:
    t = series.l2_t
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.01


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=DPI, format="png")


def _guidance_lines(runs: Sequence[_Run]) -> list[tuple[float, float, float | None]]:
    """Distinct (m_thresh, m_max, eps) of the first sensors (eps None: not stored)."""
    out: list[tuple[float, float, float | None]] = []
    for r in runs:
        scn = r.series.scenario
        if scn is not None and scn.sensors:
            g = scn.sensors[0].guidance
            item: tuple[float, float, float | None] = (g.m_thresh, g.m_max, g.eps)
        elif math.isfinite(r.first.m_thresh):
            item = (r.first.m_thresh, r.first.m_max, None)
        else:
            continue
        if item not in out:
            out.append(item)
    return out


def _fig_mass(runs: Sequence[_Run]) -> Figure:
    fig = _figure(8.0, 4.8)
    ax = fig.add_subplot()
    t_max = max([r.end for r in runs] + [1e-9])
    refs = _guidance_lines(runs)
    for k, (m_thresh, m_max, eps) in enumerate(refs):
        tag = "" if len(refs) == 1 else f" ({k + 1})"
        if eps is not None:
            ax.axhspan(m_thresh - eps, m_thresh + eps, color="#ffb000", alpha=0.13, lw=0,
                       label=f"neutral band (Table II) m_thresh ± eps = [{m_thresh - eps:g}, "
                             f"{m_thresh + eps:g}]{tag}")
        ax.axhline(m_thresh, color="#555555", ls="--", lw=1.1,
                   label=f"m_thresh = {m_thresh:g}{tag}")
        ax.axhline(m_max, color="#000000", ls="-.", lw=1.1, label=f"m_max = {m_max:g}{tag}")
    modes_seen: set[str] = set()
    paper_drawn = False
    for r in runs:
        s = r.first
        if not len(s.t):
            continue
        ax.plot(s.t, s.mass, color=r.color, lw=1.9, label=r.label, zorder=3)
        for ev in s.events:
            mode = str(ev["mode"])
            modes_seen.add(mode)
            ax.plot(ev["t"], ev["m"], ls="none", marker=MODE_MARKERS.get(mode, "o"), ms=8,
                    mfc=MODE_COLORS.get(mode, "#000000"), mec=r.color, mew=1.5, zorder=5)
            ax.annotate(f"{ev['t']:.2f} s", (ev["t"], ev["m"]), xytext=(6, -12),
                        textcoords="offset points", fontsize=8, color=r.color)
        if _is_paper(r):
            for ev in s.events:
                paper = PAPER_EVENTS.get((r.series.policy, str(ev["mode"])))
                if paper is not None:
                    ax.plot(paper, ev["m"], ls="none", marker=MODE_MARKERS[str(ev["mode"])],
                            ms=8, mfc="none", mec=r.color, mew=1.3, zorder=4)
                    paper_drawn = True
    ax.set_xlim(0.0, t_max)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("accumulated mass m(t) (u·s)")
    name = runs[0].first.name if len(runs[0].series.sensors) > 1 else "the sensor"
    ax.set_title(f"Accumulated mass m(t) of {name} (Fig. 5 analog)")
    ax.grid(True, alpha=0.3)
    handles, _labels = ax.get_legend_handles_labels()
    handles += [Line2D([], [], ls="none", marker=MODE_MARKERS[m], ms=8, mfc=MODE_COLORS[m],
                       mec="#000000", label=f"event: into {m}")
                for m in Modes.ALL if m in modes_seen]
    if paper_drawn:
        handles.append(Line2D([], [], ls="none", marker="o", ms=8, mfc="none", mec="#000000",
                              label="the paper's event time"))
    ax.legend(handles=handles, fontsize=8, loc="lower right", framealpha=0.9)
    return fig


def _is_paper(r: _Run) -> bool:
    return r.series.scenario is not None and r.series.scenario.name == "paper"


def _fig_l2(runs: Sequence[_Run]) -> Figure:
    compare = len(runs) > 1
    fig = _figure(15.0 if compare else 11.0, 4.4)
    axes = list(fig.subplots(1, 3 if compare else 2))
    t_max = max([r.end for r in runs] + [1e-9])
    for ax, log in zip(axes[:2], (False, True), strict=True):
        for r in runs:
            t, e = r.series.l2_t, r.series.l2_error
            if log:
                keep = e > 0
                t, e = t[keep], e[keep]
            if not len(t):
                continue
            ax.plot(t, e, color=r.color, lw=1.7, label=r.label)
            for ev in r.first.events:
                if t[0] <= ev["t"] <= t[-1]:
                    mode = str(ev["mode"])
                    ax.plot(ev["t"], np.interp(ev["t"], t, e), ls="none",
                            marker=MODE_MARKERS.get(mode, "o"), ms=7,
                            mfc=MODE_COLORS.get(mode, "#000000"), mec=r.color, mew=1.3)
        ax.set_xlim(0.0, t_max)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("||e(t)|| = ||u - û|| in L2(Ω) (u·m)")
        ax.grid(True, which="both" if log else "major", alpha=0.3)
        if log:
            ax.set_yscale("log")
            ax.set_title("log axis: the late decay")
        else:
            ax.set_ylim(bottom=0.0)
            ax.set_title("linear axis, as the paper's Fig. 6")
    if compare:
        _l2_relative(axes[2], runs, t_max)
    handles, _ = axes[0].get_legend_handles_labels()
    modes = {str(ev["mode"]) for r in runs for ev in r.first.events}
    handles += [Line2D([], [], ls="none", marker=MODE_MARKERS[m], ms=7, mfc=MODE_COLORS[m],
                       mec="#000000", label=f"event: into {m}") for m in Modes.ALL if m in modes]
    axes[0].legend(handles=handles, fontsize=8, loc="upper right")
    fig.suptitle("L2(Ω) norm of the estimation error (Fig. 6 analog)")
    return fig


def _l2_relative(ax: Axes, runs: Sequence[_Run], t_max: float) -> None:
    """Each bag's ||e|| relative to the first bag's, on their common stamps, in %."""
    ref = runs[0]
    ref_k = np.rint(ref.series.l2_t / ref.dt).astype(np.int64)
    for r in runs[1:]:
        k = np.rint(r.series.l2_t / r.dt).astype(np.int64)
        common, i, j = np.intersect1d(k, ref_k, return_indices=True)
        base = ref.series.l2_error[j]
        ok = base > 0
        if not ok.any():
            continue
        rel = 100.0 * (r.series.l2_error[i][ok] - base[ok]) / base[ok]
        ax.plot(common[ok] * ref.dt, rel, color=r.color, lw=1.5, label=r.label)
    ax.axhline(0.0, color=ref.color, lw=1.2, label=f"{ref.label} (reference)")
    ax.set_xlim(0.0, t_max)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"||e|| relative to {ref.label} (%)")
    ax.set_title(f"difference from {ref.label}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def _extent(r: _Run) -> tuple[float, float]:
    scn = r.series.scenario
    if scn is not None:
        return scn.domain.lx, scn.domain.ly
    f = r.series.fields.get(Topics.OBSERVER_ERROR)
    if f is not None:
        return float(f.x_nodes[-1]), float(f.y_nodes[-1])
    return 1.0, 1.0


def _fig_trajectories(runs: Sequence[_Run], times: Sequence[float]) -> Figure:
    ncol = len(times)
    fig = _figure(3.1 * ncol + 0.4, 3.0 * len(runs) + 1.2)
    axes = np.asarray(fig.subplots(len(runs), ncol, squeeze=False))
    snaps: list[list[tuple[Any, Any] | None]] = []
    for r in runs:
        f = r.series.fields.get(Topics.OBSERVER_ERROR)
        row: list[tuple[Any, Any] | None] = []
        for t in times:
            k = _nearest(f.t, t, r.dt) if f is not None else None
            row.append(None if f is None or k is None else (f, k))
        snaps.append(row)
    for c, t in enumerate(times):
        vals = [np.nanmax(np.abs(s[0].values[s[1]])) for s in (row[c] for row in snaps) if s]
        vmax = float(max(vals)) if vals and max(vals) > 0 else 1.0
        mesh = None
        for i, r in enumerate(runs):
            ax: Axes = axes[i, c]
            lx, ly = _extent(r)
            snap = snaps[i][c]
            if snap is not None:
                f, k = snap
                mesh = ax.pcolormesh(f.x_nodes, f.y_nodes, field_values_yx(f)[k],
                                     shading="gouraud", cmap="RdBu_r", vmin=-vmax, vmax=vmax)
            else:
                ax.text(0.5 * lx, 0.5 * ly, f"no error field\nrecorded at {t:.2f} s"
                        + (f"\n(the bag ends at {r.end:.2f} s)" if t > r.end else ""),
                        ha="center", va="center", fontsize=9, color="#777777")
            if t <= r.end + 0.5 * r.dt:  # no "position at t" past the end of the bag
                for s in r.series.sensors.values():
                    _draw_path(ax, s, t)
            ax.set_xlim(0.0, lx)
            ax.set_ylim(0.0, ly)
            ax.set_aspect("equal")
            ax.set_title(f"{r.label}, t = {t:.2f} s", fontsize=9)
            if i == len(runs) - 1:
                ax.set_xlabel("x (m)")
            if c == 0:
                ax.set_ylabel("y (m)")
            ax.tick_params(labelsize=8)
        if mesh is not None:
            cb = fig.colorbar(mesh, ax=list(axes[:, c]), location="bottom", shrink=0.85,
                              aspect=25, pad=0.02)
            cb.set_label("e = u - û (u)", fontsize=8)
            cb.ax.tick_params(labelsize=7)
    handles: list[Artist] = [Patch(color=MODE_COLORS[m], label=m) for m in Modes.ALL]
    handles.append(Line2D([], [], ls="none", marker="o", ms=7, mfc="#ffffff", mec="#000000",
                          label="position at t"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    fig.suptitle("Sensor paths (coloured by mode; x: start) over the error field "
                 "/observer/error", fontsize=11)
    return fig


def _nearest(t: np.ndarray, want: float, dt: float) -> int | None:
    if not len(t):
        return None
    k = int(np.argmin(np.abs(t - want)))
    return k if abs(t[k] - want) <= 0.5 * dt + 1e-12 else None


def _draw_path(ax: Axes, s: SensorSeries, t: float) -> None:
    n = int(np.searchsorted(s.pose_t, t + 1e-9, side="right"))
    if n == 0:
        return
    x, y = s.x[:n], s.y[:n]
    modes = s.mode_at(s.pose_t[:n])
    # One polyline per run of equal mode (few paths: cheap to draw with a stroke), each
    # reaching to the first point of the next run so the path has no gaps.
    cut = [0, *(i for i in range(1, n) if modes[i] != modes[i - 1]), n]
    runs = [(np.column_stack([x[a:b + 1], y[a:b + 1]]), modes[a])
            for a, b in itertools.pairwise(cut) if b - a >= 1 and n > 1]
    if runs:
        lc = LineCollection([xy for xy, _ in runs], linewidths=2.2,
                            colors=[MODE_COLORS.get(m, "#000000") for _, m in runs])
        lc.set_path_effects([patheffects.withStroke(linewidth=4.0, foreground="white")])
        ax.add_collection(lc)
    ax.plot(x[0], y[0], ls="none", marker="x", ms=6, mec="#000000", zorder=6)
    ax.plot(x[-1], y[-1], ls="none", marker="o", ms=8, mfc=MODE_COLORS.get(modes[-1], "#000"),
            mec="#ffffff", mew=1.5, zorder=7)


def _fig_modes(runs: Sequence[_Run]) -> Figure:
    rows = [(r, s) for r in runs for s in r.series.sensors.values()]
    fig = _figure(9.0, 1.3 + 0.55 * max(1, len(rows)))
    ax = fig.add_subplot()
    t_max = max([r.end for r in runs] + [1e-9])
    labels = []
    for i, (r, s) in enumerate(rows):
        y = len(rows) - 1 - i
        multi = len(r.series.sensors) > 1
        labels.append((y, f"{r.label}: {s.name}" if multi else r.label))
        for mode, spans in _mode_spans(s, r.dt).items():
            ax.broken_barh(spans, (y - 0.35, 0.7), facecolors=MODE_COLORS.get(mode, "#000"))
        for ev in s.events:
            ax.plot([ev["t"]] * 2, [y - 0.42, y + 0.42], color="#000000", lw=1.0)
            ax.annotate(f"{ev['t']:.2f}", (ev["t"], y + 0.38), xytext=(2, 0),
                        textcoords="offset points", fontsize=7, va="bottom")
    ax.set_yticks([y for y, _ in labels], [text for _, text in labels], fontsize=9)
    ax.set_ylim(-0.6, len(rows) - 0.2)
    ax.set_xlim(0.0, t_max)
    ax.set_xlabel("t (s)")
    ax.grid(True, axis="x", alpha=0.3)
    fig.legend(handles=[Patch(color=MODE_COLORS[m], label=m) for m in Modes.ALL],
               loc="outside upper center", ncol=4, fontsize=8)
    ax.set_title("Sensor modes over time (events: located switch times, s)", fontsize=10)
    return fig


def _mode_spans(s: SensorSeries, dt: float) -> dict[str, list[tuple[float, float]]]:
    """mode -> [(start, width)] of the runs of equal recorded mode; a run ends at the next
    run's first stamp (the last one a step after its last stamp)."""
    spans: dict[str, list[tuple[float, float]]] = {}
    n = len(s.mode)
    i = 0
    while i < n:
        j = i
        while j + 1 < n and s.mode[j + 1] == s.mode[i]:
            j += 1
        start = float(s.t[i])
        stop = float(s.t[j + 1]) if j + 1 < n else float(s.t[j]) + dt
        spans.setdefault(s.mode[i], []).append((start, stop - start))
        i = j + 1
    return spans


# ---------------------------------------------------------------------------------------------
# report.md
# ---------------------------------------------------------------------------------------------


def _cell(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f}"


def _event_rows(r: _Run) -> list[list[str]]:
    policy = r.series.policy
    s = r.first
    rows = []
    listed = set()
    scn = r.series.scenario
    complete = scn is None or r.end >= scn.time.t_end - 0.5 * r.dt
    for (p, mode), paper in PAPER_EVENTS.items():
        if p != policy:
            continue
        listed.add(mode)
        ours = event_time(s.events, mode)
        if ours is not None:
            ours_s = _cell(ours)
            res = f"{ours - paper:+.2f}" if paper is not None else "MISS"
        elif paper is not None and (paper >= r.end or not complete):
            # the bag ends before the paper's time, or before its own scenario does
            ours_s = f"not reached by {r.end:.2f} s (end of the bag)"
            res = "n/a" if paper >= r.end else f"> {r.end - paper:+.2f}"
        elif paper is None:
            m_end = float(s.mass[-1]) if len(s.mass) else math.nan
            ours_s = f"never (m({r.end:g} s) = {m_end:.2f})"
            res = "ok" if complete else f"ok (to {r.end:.2f} s)"
        else:
            ours_s, res = "never", "MISS"
        rows.append([r.label, EVENT_NAMES.get((policy, mode), f"-> {mode}"), _cell(paper),
                     ours_s, res])
    for ev in s.events:  # events the paper does not list for this policy
        mode = str(ev["mode"])
        if mode not in listed:
            listed.add(mode)
            rows.append([r.label, f"-> {mode}", "-", _cell(float(ev["t"])), "-"])
    return rows


def _l2_cell(r: _Run, t: float) -> str:
    k = _nearest(r.series.l2_t, t, r.dt)
    return "-" if k is None else f"{r.series.l2_error[k]:.4f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(row) + " |" for row in rows)]


def _markdown(runs: Sequence[_Run], seconds: float) -> str:
    scenarios = sorted({r.series.scenario.name if r.series.scenario else "(not stored)"
                        for r in runs})
    lines = ["# Hazard-guidance run report", "",
             f"Scenario: {', '.join(f'`{s}`' for s in scenarios)}. Times are sim time (s); "
             "events and mass are those of each bag's first sensor.", "", "## Bags", ""]
    bag_rows = []
    for r in runs:
        b = r.bag
        states = []
        if b.damage:
            states.append(f"damaged, {b.recovered} messages recovered")
        if b.late_s > 0:
            states.append(f"late: recording starts at t = {b.late_s:.2f} s")
        state = "; ".join(states) or "intact"
        bag_rows.append([r.label, f"`{bag_location(b)}`", r.series.policy, f"{r.end:.2f}",
                         f"{b.duration_s:.2f}", str(b.message_count), state])
    lines += _table(["label", "bag", "policy", "sim duration (s)", "recording (wall, s)",
                     "messages", "file"], bag_rows)
    damaged = [r for r in runs if r.bag.damage]
    if damaged:
        lines.append("")
        lines += [f"- **Damaged:** `{r.bag.file}` was damaged ({r.bag.damage}); "
                  f"{r.bag.recovered} messages were recovered, the series end at "
                  f"t = {r.end:.2f} s." for r in damaged]
    late = [r for r in runs if r.bag.late_s > 0]
    if late:
        lines.append("")
        lines += [f"- **Late start:** `{bag_location(r.bag)}`: {late_text(r.bag)}."
                  for r in late]
    bad = [(r, topic, n) for r in runs for topic, n in sorted(r.series.bad.items())]
    if bad:
        lines.append("")
        lines += [f"- `{bag_location(r.bag)}`: {n} messages on {topic} did not decode and "
                  "are left out." for r, topic, n in bad]
    lines += ["", "## Event times against the paper (Section VI)", ""]
    lines += _table(["policy", "event", "paper (s)", "ours (s)", "residual"],
                    [row for r in runs for row in _event_rows(r)])
    others = [r for r in runs if not _is_paper(r)]
    if others:
        lines += ["", "The paper's times are those of its Section VI set-up (scenario "
                  "`paper`); " + ", ".join(f"{r.label}" for r in others)
                  + " ran another scenario, so the residuals compare different set-ups."]
    lines += ["", "## L2(Ω) error norm ||e(t)||", ""]
    lines += _table(["policy", *(f"t = {t:g} s" for t in L2_TIMES)],
                    [[r.label, *(_l2_cell(r, t) for t in L2_TIMES)] for r in runs])
    captions = {
        "fig5_mass.png": "Fig. 5 analog: accumulated mass m(t), thresholds and events",
        "fig6_l2_error.png": "Fig. 6 analog: L2 error norm (linear as in the paper, and log)",
        "trajectories.png": "Sensor paths over error-field snapshots, coloured by mode",
        "modes.png": "Mode timeline per bag and sensor",
    }
    lines += ["", "## Figures", ""]
    for name in FIGURES:
        lines += [f"- [{captions[name]}]({name})", "", f"  ![{captions[name]}]({name})", ""]
    lines.append(f"Read and drawn by `hazard report` in {seconds:.1f} s.")
    return "\n".join(lines) + "\n"
