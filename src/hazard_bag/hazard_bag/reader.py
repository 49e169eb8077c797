"""Read a bag: a rosbag2 bag directory (metadata.yaml + .mcap) or a bare ``.mcap`` file.

:func:`open_bag` checks the file before anything is read from it and raises one
:class:`~hazard_bag.errors.BagError` naming the file and the problem: missing, not MCAP, not
a ROS 2 bag (profile), an unknown schema or message encoding. A file damaged after its start
(a recorder killed mid-run, a truncated copy, a corrupted chunk) still opens: its messages
are read in file order up to the damage, and :attr:`Bag.damage` says what stopped the read
and :attr:`Bag.recovered` how many messages came through.

Messages come as :class:`BagMessage` (raw CDR bytes, times in ns); :meth:`Bag.decoded`
deserializes them with rclpy (no ``rclpy.init()`` needed).
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from hazard_bag.errors import (
    BagCorruptError,
    BagNotFoundError,
    ForeignBagError,
    UnknownSchemaError,
)
from hazard_bag.profiles import from_yaml
from hazard_bag.writer import PROJECT_KEY

__all__ = ["Bag", "BagMessage", "TopicInfo", "message_class", "open_bag"]

MAGIC = b"\x89MCAP0\r\n"


class BagMessage(NamedTuple):
    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass
class TopicInfo:
    name: str
    type: str
    count: int
    profiles: list[dict[str, Any]]
    type_hash: str


@dataclass
class Bag:
    """An opened bag; its messages are read from :attr:`file` when iterated."""

    file: Path
    directory: Path | None
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    custom: dict[str, str] = field(default_factory=dict)
    """The project's metadata (scenario YAML, policy...), empty for a foreign bag."""
    damage: str | None = None
    """Why the file could not be read to its end, or None if it is intact."""
    recovered: int | None = None
    """Messages read from a damaged file (None if intact)."""

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def is_ours(self) -> bool:
        return bool(self.custom)

    def require_ours(self) -> None:
        """Raise ForeignBagError unless the bag was recorded by this project."""
        if not self.is_ours:
            raise ForeignBagError(self.file, f"not a hazard-guidance bag (no '{PROJECT_KEY}' "
                                  "metadata); `hazard bag info` and `play` read any ROS 2 "
                                  "bag, export and report need a bag of the hazard graph")

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in file (= recorded) order, optionally only of ``topics``."""
        wanted = None if topics is None else set(topics)
        for m in _records(self.file, _Scan()):
            if wanted is None or m.topic in wanted:
                yield m

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(message, deserialized ROS message) pairs; UnknownSchemaError for a type this
        installation cannot import."""
        from rclpy.serialization import deserialize_message

        classes: dict[str, Any] = {}
        for m in self.messages(topics):
            cls = classes.get(m.topic)
            if cls is None:
                cls = classes[m.topic] = message_class(self.file, m.topic,
                                                       self.topics[m.topic].type)
            try:
                msg = deserialize_message(m.data, cls)
            except Exception as exc:  # rclpy raises several types for bad CDR
                raise BagCorruptError(self.file, f"topic {m.topic}: message at "
                                      f"{m.log_time_ns} ns does not deserialize as "
                                      f"{self.topics[m.topic].type}: {exc}") from None
            yield m, msg


def message_class(path: Path, topic: str, type_name: str) -> Any:
    """The Python message class of ``pkg/msg/Type``; UnknownSchemaError if not importable."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise UnknownSchemaError(path, topic, type_name, "is not a ROS 2 message type name")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        raise UnknownSchemaError(path, topic, type_name, "is not installed here (its Python "
                                 f"package '{parts[0]}' has no message '{parts[2]}')") from None


@dataclass
class _Scan:
    profile: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    damage: str | None = None


def _records(path: Path, scan: _Scan) -> Iterator[BagMessage]:
    """Messages in file order, streamed; fills ``scan`` with the other records as they come
    and stops at the first damaged record, saying why in ``scan.damage``."""
    with open(path, "rb") as fh:
        reader = StreamReader(fh, validate_crcs=True, record_size_limit=1 << 30)
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    ch = scan.channels.get(rec.channel_id)
                    if ch is None:
                        raise McapError(f"message on unknown channel {rec.channel_id}")
                    yield BagMessage(ch.topic, rec.log_time, rec.publish_time, rec.sequence,
                                     bytes(rec.data))
                elif isinstance(rec, Channel):
                    scan.channels[rec.id] = rec
                elif isinstance(rec, Schema):
                    scan.schemas[rec.id] = rec
                elif isinstance(rec, Metadata):
                    scan.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Header):
                    scan.profile = rec.profile
        except Exception as exc:  # any failure to parse is damage: McapError,
            # struct.error, EOF, zstd/lz4 errors, CRC mismatches (their types vary by codec)
            scan.damage = _describe(exc)


def _scan(path: Path) -> _Scan:
    scan = _Scan()
    for m in _records(path, scan):
        scan.counts[m.topic] = scan.counts.get(m.topic, 0) + 1
        if scan.start_ns is None or m.log_time_ns < scan.start_ns:
            scan.start_ns = m.log_time_ns
        if scan.end_ns is None or m.log_time_ns > scan.end_ns:
            scan.end_ns = m.log_time_ns
    return scan


def _describe(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if "EndOfFile" in type(exc).__name__ or isinstance(exc, EOFError):
        text = "the file ends before its summary (truncated, or the recorder was killed)"
    return text


def _locate(path: Path) -> tuple[Path, Path | None, dict[str, Any] | None]:
    if path.is_dir():
        meta_file = path / "metadata.yaml"
        meta: dict[str, Any] | None = None
        if meta_file.is_file():
            try:
                loaded = yaml.safe_load(meta_file.read_text())
            except yaml.YAMLError as exc:
                raise BagCorruptError(meta_file, "invalid YAML: " + " ".join(str(exc).split())
                                      ) from None
            if not isinstance(loaded, dict) or "rosbag2_bagfile_information" not in loaded:
                raise ForeignBagError(meta_file, "has no 'rosbag2_bagfile_information'; not a "
                                      "rosbag2 bag directory")
            meta = loaded["rosbag2_bagfile_information"]
            files = [path / f for f in (meta or {}).get("relative_file_paths", [])]
            mcaps = [f for f in files if f.suffix == ".mcap"]
            if files and not mcaps:
                raise ForeignBagError(meta_file, "storage "
                                      f"'{(meta or {}).get('storage_identifier')}' is not MCAP")
        else:
            mcaps = sorted(path.glob("*.mcap"))
        if not mcaps:
            raise BagNotFoundError(path)
        if len(mcaps) > 1:
            raise ForeignBagError(path, f"split into {len(mcaps)} files; open one .mcap of it")
        if not mcaps[0].is_file():
            raise BagNotFoundError(mcaps[0])
        return mcaps[0], path, meta
    if path.is_file():
        return path, None, None
    raise BagNotFoundError(path)


def open_bag(path: str | Path) -> Bag:
    """Open and check a bag; see the module docstring for what is raised."""
    file, directory, _meta = _locate(Path(path))
    with open(file, "rb") as fh:
        head = fh.read(len(MAGIC))
    if head != MAGIC:
        raise BagCorruptError(file, "not an MCAP file (its first bytes are not the MCAP magic)")
    scan = _scan(file)
    if scan.profile != "ros2":
        if not scan.profile and not scan.channels and scan.damage:
            raise BagCorruptError(file, f"damaged before any record: {scan.damage}")
        raise ForeignBagError(file, f"MCAP profile '{scan.profile}' is not a ROS 2 bag "
                              "(profile 'ros2', as rosbag2 writes)")
    topics: dict[str, TopicInfo] = {}
    for ch in scan.channels.values():
        schema = scan.schemas.get(ch.schema_id)
        if schema is None:
            raise UnknownSchemaError(file, ch.topic, f"id {ch.schema_id}", "is missing")
        if schema.encoding != "ros2msg" or ch.message_encoding != "cdr":
            raise UnknownSchemaError(file, ch.topic, schema.name,
                                     f"has encoding '{schema.encoding}'/'{ch.message_encoding}'"
                                     "; allowed ros2msg schemas with cdr messages")
        topics[ch.topic] = TopicInfo(ch.topic, schema.name, 0,
                                     from_yaml(ch.metadata.get("offered_qos_profiles", "")),
                                     ch.metadata.get("topic_type_hash", ""))
    for name, count in scan.counts.items():
        topics[name].count = count
    total = sum(scan.counts.values())
    return Bag(file=file, directory=directory, topics=topics, message_count=total,
               start_ns=scan.start_ns or 0, end_ns=scan.end_ns or 0,
               custom=scan.metadata.get(PROJECT_KEY, {}), damage=scan.damage,
               recovered=total if scan.damage else None)
