"""Message definitions and type hashes of ROS 2 types, as rosbag2 (Jazzy) stores them in MCAP.

A schema's data is the type's ``.msg`` text verbatim, followed, for each dependency found
depth-first (each once, sorted per message), by a line of 80 ``=``, a line ``MSG: pkg/Type``
and that type's ``.msg`` text: the layout of rosbag2_cpp's ``LocalMessageDefinitionSource``,
which is what ``ros2 bag`` and Foxglove parse. The type hash (``RIHS01_...``) comes from the
type description JSON that rosidl installs beside the ``.msg`` file.

Pure Python (no rclpy); files are looked up under ``AMENT_PREFIX_PATH`` and the interpreter's
prefix (where the PyPI ROS wheels install ``share/<pkg>/msg``).
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

__all__ = ["DefinitionNotFoundError", "full_definition", "split_type", "type_hash"]

DELIMITER = "=" * 80 + "\n"
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"})
_TYPE = re.compile(r"([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)")


class DefinitionNotFoundError(LookupError):
    def __init__(self, type_name: str, looked_in: list[Path]) -> None:
        where = ", ".join(str(p) for p in looked_in) or "no prefixes (AMENT_PREFIX_PATH unset)"
        super().__init__(f"no .msg definition of '{type_name}' under {where}")


def split_type(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``; ValueError otherwise."""
    m = _TYPE.fullmatch(type_name)
    if m is None:
        raise ValueError(f"'{type_name}' is not a ROS 2 message type name (pkg/msg/Type)")
    return m.group(1), m.group(3)


def _prefixes() -> list[Path]:
    out = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for p in (sys.prefix, sys.base_prefix):
        if Path(p) not in out:
            out.append(Path(p))
    return out


@functools.cache
def _msg_file(package: str, name: str, ext: str) -> Path:
    looked = []
    for prefix in _prefixes():
        cand = prefix / "share" / package / "msg" / f"{name}.{ext}"
        if cand.is_file():
            return cand
        looked.append(prefix)
    raise DefinitionNotFoundError(f"{package}/msg/{name}", looked)


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


@functools.cache
def full_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` (``pkg/msg/Type``), dependencies appended.

    Raises DefinitionNotFoundError if a ``.msg`` file is missing, ValueError for a bad name.
    """
    seen: set[str] = set()

    def text_of(dep: str) -> str:
        pkg, name = split_type(dep)
        text = _msg_file(pkg, name, "msg").read_text()
        for d in _dependencies(text, pkg):
            if d not in seen:
                seen.add(d)
                text += "\n" + DELIMITER + f"MSG: {d}\n" + text_of(d)
        return text

    return text_of(type_name)


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash of ``type_name`` (``''`` if rosidl left no JSON)."""
    pkg, name = split_type(type_name)
    try:
        data = json.loads(_msg_file(pkg, name, "json").read_text())
    except (DefinitionNotFoundError, ValueError):
        return ""
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == f"{pkg}/msg/{name}":
            return str(entry.get("hash_string", ""))
    return ""
