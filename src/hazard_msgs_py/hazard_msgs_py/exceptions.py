"""Exception hierarchy of ``hazard_msgs_py``.

Every error raised on purpose by this package derives from :class:`HazardMsgsError`; the
concrete classes also derive from :class:`ValueError`, so callers that only know the standard
library can still catch them. A node that receives a message it cannot decode should catch
:class:`CodecError`, log it and keep going.
"""

from __future__ import annotations

__all__ = ["CodecError", "HazardMsgsError", "InvalidNameError"]


class HazardMsgsError(Exception):
    """Base class of all errors raised by ``hazard_msgs_py``."""


class CodecError(HazardMsgsError, ValueError):
    """A value cannot be encoded into, or a message cannot be decoded from, the contract.

    The message names the offending field, its value and what was expected, without naming a
    topic (the caller knows which topic the message came from).
    """


class InvalidNameError(HazardMsgsError, ValueError):
    """A sensor name (or namespace) does not follow the ROS name-token rule
    ``[A-Za-z][A-Za-z0-9_]*``."""

    def __init__(self, value: object, rule: str, what: str = "sensor name") -> None:
        self.value = value
        self.rule = rule
        super().__init__(f"invalid {what} {value!r}: {rule}")
