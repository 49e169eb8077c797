"""SVG plots of study runs (mass and L2 error against time), with no plotting dependency.

:func:`study_svg` takes the run records of :mod:`hazard_core.study` (or of ``hazard run``)
and draws the paper's Figures 5 and 6: the accumulated mass with m_thresh, the neutral band
and m_max, and the L2(Omega) error norm, one line per policy, event times marked.
:func:`ratios_svg` and :func:`error_dose_svg` draw the policy study of
:mod:`hazard_core.compare`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any
from xml.sax.saxutils import escape

COLORS = {"binary": "#d62728", "ternary": "#1f77b4"}
W, H, ML, MR, MT, MB = 560, 300, 60, 20, 30, 40


def _panel(x0: float, y0: float, title: str, xlabel: str, ylabel: str,
           series: Sequence[tuple[str, Sequence[float], Sequence[float], str]],
           hlines: Sequence[tuple[float, str]], marks: Sequence[tuple[float, float, str]],
           t_end: float) -> list[str]:
    ys = [v for _, _, vals, _ in series for v in vals if math.isfinite(v)]
    ys += [v for v, _ in hlines]
    lo, hi = min([0.0, *ys]), max([1e-12, *ys])
    hi += 0.05 * (hi - lo)
    pw, ph = W - ML - MR, H - MT - MB

    def px(t: float) -> float:
        return x0 + ML + pw * t / t_end

    def py(v: float) -> float:
        return y0 + MT + ph * (1 - (v - lo) / (hi - lo))

    out = [f'<text x="{x0 + W / 2}" y="{y0 + 18}" text-anchor="middle" font-size="14">'
           f'{escape(title)}</text>',
           f'<rect x="{x0 + ML}" y="{y0 + MT}" width="{pw}" height="{ph}" fill="none" '
           'stroke="#444"/>']
    for i in range(6):
        t = t_end * i / 5
        out.append(f'<text x="{px(t)}" y="{y0 + H - MB + 16}" text-anchor="middle" '
                   f'font-size="11">{t:g}</text>')
        v = lo + (hi - lo) * i / 5
        out.append(f'<text x="{x0 + ML - 6}" y="{py(v) + 4}" text-anchor="end" '
                   f'font-size="11">{v:.3g}</text>')
    out.append(f'<text x="{x0 + W / 2}" y="{y0 + H - 6}" text-anchor="middle" '
               f'font-size="12">{escape(xlabel)}</text>')
    out.append(f'<text x="{x0 + 14}" y="{y0 + H / 2}" text-anchor="middle" font-size="12" '
               f'transform="rotate(-90 {x0 + 14} {y0 + H / 2})">{escape(ylabel)}</text>')
    for v, label in hlines:
        out.append(f'<line x1="{px(0)}" x2="{px(t_end)}" y1="{py(v)}" y2="{py(v)}" '
                   'stroke="#999" stroke-dasharray="4 3"/>')
        out.append(f'<text x="{px(t_end) - 4}" y="{py(v) - 3}" text-anchor="end" '
                   f'font-size="10" fill="#666">{escape(label)}</text>')
    for _name, ts, vals, color in series:
        pts = " ".join(f"{px(t):.1f},{py(v):.1f}" for t, v in zip(ts, vals, strict=True)
                       if math.isfinite(v))
        out.append(f'<polyline points="{pts}" fill="none" stroke="{color}" stroke-width="1.8"/>')
    for t, v, color in marks:
        out.append(f'<circle cx="{px(t):.1f}" cy="{py(v):.1f}" r="3.5" fill="{color}"/>')
    for i, (name, _, _, color) in enumerate(series):
        out.append(f'<text x="{x0 + ML + 10}" y="{y0 + MT + 16 + 15 * i}" font-size="12" '
                   f'fill="{color}">{escape(name)}</text>')
    return out


def study_svg(runs: Mapping[str, Mapping[str, Any]], m_thresh: float, m_max: float,
              eps: float, t_end: float, title: str = "") -> str:
    """Two panels (mass, L2 error) for the given runs, as an SVG document."""
    mass_series, err_series, marks = [], [], []
    for policy, run in runs.items():
        color = COLORS.get(policy, "#2ca02c")
        mass_series.append((policy, run["mass"]["t"], run["mass"]["m"], color))
        err_series.append((policy, run["l2_error"]["t"], run["l2_error"]["e"], color))
        marks += [(ev["t"], ev["m"], color) for ev in run["events"]]
    hlines = [(m_thresh, "m_thresh"), (m_max, "m_max"), (m_thresh - eps, "band"),
              (m_thresh + eps, "band")]
    body = _panel(0, 0, f"{title} accumulated mass m(t) (Fig. 5)", "t (s)", "m",
                  mass_series, hlines, marks, t_end)
    body += _panel(0, H, "L2 error norm (Fig. 6)", "t (s)", "||e||", err_series, [], [], t_end)
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{2 * H}" '
            f'font-family="sans-serif"><rect width="100%" height="100%" fill="white"/>'
            + "".join(body) + "</svg>\n")


# --------------------------------------------------------------------------- the policy study

PALETTE = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
           "#17becf", "#7f7f7f", "#bcbd22")


def _log_ticks(lo: float, hi: float) -> list[float]:
    """Ticks 1, 2, 5 x 10^k inside [lo, hi] (both > 0)."""
    out = []
    for k in range(math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 1):
        for m in (1.0, 2.0, 5.0):
            v = m * 10.0 ** k
            if lo <= v <= hi:
                out.append(v)
    return out


def ratios_svg(configs: Mapping[str, Mapping[str, Any]], oracle: str, subtitle: str = "") -> str:
    """The policy study's paired ratios against ``oracle``: one panel per metric (time-mean
    L2 error, final L2 error, final dose), one row per configuration, the median of the
    per-scenario ratios with its 95 % interval on a log axis; 1 (= the oracle) dashed.

    ``configs`` is the ``"configs"`` object of ``hazard_core.compare`` (``<metric>_vs_oracle``
    = ``{"median", "ci95"}``)."""
    metrics = (("mean_l2_vs_oracle", "time-mean L2 error"), ("final_l2_vs_oracle",
               "final L2 error"), ("dose_vs_oracle", "final dose m(T)/m_max"))
    rows = [n for n in configs if n != oracle]
    label_w, pw, gap, row_h, top, bottom = 170, 230, 20, 24, 56, 44
    width = label_w + len(metrics) * (pw + gap)
    height = top + row_h * max(1, len(rows)) + bottom
    out = [f'<text x="{width / 2}" y="18" text-anchor="middle" font-size="14">Paired ratios '
           f'against {escape(oracle)} (median, 95 % bootstrap interval)</text>',
           f'<text x="{width / 2}" y="34" text-anchor="middle" font-size="11" fill="#555">'
           f'{escape(subtitle)}</text>']
    for i, name in enumerate(rows):
        y = top + row_h * (i + 0.5)
        out.append(f'<text x="{label_w - 8}" y="{y + 4}" text-anchor="end" font-size="12">'
                   f'{escape(name)}</text>')
    for j, (key, title) in enumerate(metrics):
        x0 = label_w + j * (pw + gap)
        vals = [v for n in rows for v in (configs[n][key].get("ci95") or []) if v and v > 0]
        lo, hi = min([0.8, *vals]), max([1.25, *vals])
        lo, hi = lo / 1.1, hi * 1.1

        def px(v: float, x0: float = x0, lo: float = lo, hi: float = hi) -> float:
            return x0 + pw * (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))

        y_end = top + row_h * max(1, len(rows))
        out.append(f'<rect x="{x0}" y="{top}" width="{pw}" height="{y_end - top}" '
                   'fill="none" stroke="#444"/>')
        out.append(f'<text x="{x0 + pw / 2}" y="{top - 8}" text-anchor="middle" '
                   f'font-size="12">{escape(title)}</text>')
        for t in _log_ticks(lo, hi):
            out.append(f'<line x1="{px(t):.1f}" x2="{px(t):.1f}" y1="{top}" y2="{y_end}" '
                       'stroke="#eee"/>')
            out.append(f'<text x="{px(t):.1f}" y="{y_end + 14}" text-anchor="middle" '
                       f'font-size="10">{t:g}</text>')
        out.append(f'<line x1="{px(1.0):.1f}" x2="{px(1.0):.1f}" y1="{top}" y2="{y_end}" '
                   'stroke="#999" stroke-dasharray="4 3"/>')
        out.append(f'<text x="{x0 + pw / 2}" y="{y_end + 30}" text-anchor="middle" '
                   'font-size="11">ratio to the oracle (log scale)</text>')
        for i, name in enumerate(rows):
            s = configs[name][key]
            if s.get("median") is None or s["median"] <= 0:
                continue
            y = top + row_h * (i + 0.5)
            color = PALETTE[i % len(PALETTE)]
            a, b = (max(v, lo) for v in s["ci95"])
            out.append(f'<line x1="{px(a):.1f}" x2="{px(b):.1f}" y1="{y}" y2="{y}" '
                       f'stroke="{color}" stroke-width="2"/>')
            out.append(f'<circle cx="{px(s["median"]):.1f}" cy="{y}" r="4" fill="{color}"/>')
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            'font-family="sans-serif"><rect width="100%" height="100%" fill="white"/>'
            + "".join(out) + "</svg>\n")


def error_dose_svg(configs: Mapping[str, Mapping[str, Any]], subtitle: str = "") -> str:
    """The policy study's error-dose plane: for each configuration the median final dose
    m(T)/m_max (x) against the median time-mean L2 error (y), each with its 95 % bootstrap
    interval as an error bar. Lower left is better on both."""
    w, h, ml, mr, mt, mb = 620, 460, 70, 190, 50, 50
    pw, ph = w - ml - mr, h - mt - mb
    pts = [(n, c["dose"], c["mean_l2"]) for n, c in configs.items()
           if c["dose"].get("median") is not None and c["mean_l2"].get("median") is not None]
    xs = [v for _, d, _ in pts for v in d["ci95"]]
    ys = [v for _, _, e in pts for v in e["ci95"]]
    x_lo, x_hi = 0.0, max([1e-3, *xs]) * 1.1
    y_lo, y_hi = min([*ys, 0.0]), max([1e-3, *ys]) * 1.1

    def px(v: float) -> float:
        return ml + pw * (v - x_lo) / (x_hi - x_lo)

    def py(v: float) -> float:
        return mt + ph * (1 - (v - y_lo) / (y_hi - y_lo))

    out = [f'<text x="{w / 2}" y="18" text-anchor="middle" font-size="14">Error against dose '
           '(median, 95 % bootstrap interval)</text>',
           f'<text x="{w / 2}" y="34" text-anchor="middle" font-size="11" fill="#555">'
           f'{escape(subtitle)}</text>',
           f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>']
    for i in range(6):
        xv = x_lo + (x_hi - x_lo) * i / 5
        yv = y_lo + (y_hi - y_lo) * i / 5
        out.append(f'<text x="{px(xv):.1f}" y="{mt + ph + 16}" text-anchor="middle" '
                   f'font-size="11">{xv:.3g}</text>')
        out.append(f'<text x="{ml - 6}" y="{py(yv) + 4:.1f}" text-anchor="end" '
                   f'font-size="11">{yv:.3g}</text>')
    out.append(f'<text x="{ml + pw / 2}" y="{h - 10}" text-anchor="middle" font-size="12">'
               'final dose m(T) / m_max</text>')
    out.append(f'<text x="16" y="{mt + ph / 2}" text-anchor="middle" font-size="12" '
               f'transform="rotate(-90 16 {mt + ph / 2})">time-mean L2 error</text>')
    for i, (name, d, e) in enumerate(pts):
        color = PALETTE[i % len(PALETTE)]
        cx, cy = px(d["median"]), py(e["median"])
        out.append(f'<line x1="{px(d["ci95"][0]):.1f}" x2="{px(d["ci95"][1]):.1f}" '
                   f'y1="{cy:.1f}" y2="{cy:.1f}" stroke="{color}" stroke-width="1.5"/>')
        out.append(f'<line x1="{cx:.1f}" x2="{cx:.1f}" y1="{py(e["ci95"][0]):.1f}" '
                   f'y2="{py(e["ci95"][1]):.1f}" stroke="{color}" stroke-width="1.5"/>')
        out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="4.5" fill="{color}"/>')
        out.append(f'<text x="{ml + pw + 12}" y="{mt + 14 + 17 * i}" font-size="12" '
                   f'fill="{color}">● {escape(name)}</text>')
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
            'font-family="sans-serif"><rect width="100%" height="100%" fill="white"/>'
            + "".join(out) + "</svg>\n")
