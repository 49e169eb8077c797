"""The one exception hierarchy of hazard_core."""

from __future__ import annotations

import reprlib
from typing import Any

MAX_VALUE_CHARS = 200
"""An error message shows at most this many characters of a value (a scenario value may be a
huge or deeply shared structure: a YAML alias bomb, a 10^5-character expression)."""

_REPR = reprlib.Repr()
_REPR.maxlevel = 4
_REPR.maxdict = _REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxfrozenset = 8
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = MAX_VALUE_CHARS


def short_repr(value: Any, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` cut to at most ``limit`` characters, in time and memory bounded by the
    limit whatever the value is (reprlib visits at most 8 items a level, 4 levels deep)."""
    try:
        text = _REPR.repr(value)
    except Exception:  # a repr that fails (a 5000-digit int under the int-to-str limit)
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class HazardCoreError(Exception):
    """Base class of every error hazard_core raises on purpose."""


class ScenarioError(HazardCoreError, ValueError):
    """An invalid scenario: names the key, the value and what is allowed.

    ``key`` is the dotted path of the offending entry (``"guidance.eps"``), ``value`` what was
    given and ``allowed`` a human-readable statement of the allowed values or range. The
    message shows at most :data:`MAX_VALUE_CHARS` characters of the value.
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"scenario key '{key}' = {short_repr(value)} is invalid: "
                         f"allowed {allowed}")


class NonFiniteStateError(HazardCoreError, ArithmeticError):
    """A time integration produced a non-finite (NaN or infinite) state.

    ``step`` is the step whose result was not finite (1 is the first step from t = 0) and
    ``t`` its time (s). The run cannot continue: every later state would be NaN too.
    """

    def __init__(self, what: str, step: int, t: float) -> None:
        self.what = what
        self.step = step
        self.t = t
        super().__init__(
            f"the {what} became non-finite (NaN, inf or beyond 1e154) at step {step} "
            f"(t = {t:g} s): a "
            "coefficient, gain or signal of the scenario is too large for the mesh and dt")
