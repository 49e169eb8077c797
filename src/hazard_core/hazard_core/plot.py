"""SVG plots of study runs (mass and L2 error against time), with no plotting dependency.

:func:`study_svg` takes the run records of :mod:`hazard_core.study` (or of ``hazard run``)
and draws the paper's Figures 5 and 6: the accumulated mass with m_thresh, the neutral band
and m_max, and the L2(Omega) error norm, one line per policy, event times marked.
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
