"""Exception hierarchy of ``hazard_bag``: one base class, specific subclasses that build their
own message naming the file and the problem (as ``mcap.exceptions`` does)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["BagCorruptError", "BagError", "BagNotFoundError", "BagWriteError", "ForeignBagError",
           "Terminated", "UnknownSchemaError"]


class BagError(Exception):
    """Base class of every error ``hazard_bag`` raises on purpose."""


class BagNotFoundError(BagError, FileNotFoundError):
    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        super().__init__(f"{path}: no such bag (expected a bag directory with metadata.yaml "
                         "and an .mcap file, or an .mcap file)")


class BagCorruptError(BagError):
    """The file is not an MCAP file, or is damaged before any message could be read."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class UnknownSchemaError(BagError):
    """A channel's schema is not a ROS 2 message this installation knows."""

    def __init__(self, path: Path | str, topic: str, schema: str, problem: str) -> None:
        self.path = Path(path)
        super().__init__(f"{path}: topic {topic}: schema '{schema}' {problem}")


class ForeignBagError(BagError):
    """A valid MCAP file, but not a ROS 2 bag or not a bag of this project."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        super().__init__(f"{path}: {problem}")


class BagWriteError(BagError):
    """A bag (or a file written from one) cannot be written: a full disk, a lost mount, a
    file size limit, no permission."""

    def __init__(self, path: Path | str, exc: OSError) -> None:
        self.path = Path(path)
        self.errno = exc.errno
        reason = exc.strerror or str(exc) or type(exc).__name__
        super().__init__(f"{path}: cannot write: {reason}"
                         + (f" (errno {exc.errno})" if exc.errno else ""))


class Terminated(Exception):  # noqa: N818 (a signal, not an error)
    """Raised by a SIGTERM handler of a bag command, wherever the command is; exit 143."""
