"""The one exception hierarchy of hazard_core."""

from __future__ import annotations

from typing import Any


class HazardCoreError(Exception):
    """Base class of every error hazard_core raises on purpose."""


class ScenarioError(HazardCoreError, ValueError):
    """An invalid scenario: names the key, the value and what is allowed.

    ``key`` is the dotted path of the offending entry (``"guidance.eps"``), ``value`` what was
    given and ``allowed`` a human-readable statement of the allowed values or range.
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"scenario key '{key}' = {value!r} is invalid: allowed {allowed}")
