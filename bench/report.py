"""Shared report helpers of the bench scripts: the goal table and the JSON line."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def rounded(obj: Any, digits: int = 4) -> Any:
    """Floats rounded to ``digits`` decimals, recursively (for the JSON line)."""
    if isinstance(obj, float):
        return round(obj, digits)
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, list):
        return [rounded(v, digits) for v in obj]
    return obj


def table(rows: Sequence[tuple[str, str, str, str]]) -> str:
    """A readable table of (figure, measured, goal, ok) rows."""
    head = ("figure", "measured", "goal", "ok")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    line = "  ".join("-" * w for w in widths)

    def fmt(r: tuple[str, ...]) -> str:
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(r, widths, strict=True)))

    return "\n".join([fmt(head), line, *(fmt(r) for r in rows)])
