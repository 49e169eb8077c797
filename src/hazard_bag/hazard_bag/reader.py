"""Read a bag: a rosbag2 bag directory (metadata.yaml + .mcap) or a bare ``.mcap`` file.

:func:`open_bag` checks the file before anything is read from it and raises one
:class:`~hazard_bag.errors.BagError` naming the file and the problem: missing, not MCAP, a
malformed ``metadata.yaml`` (not UTF-8, not a mapping, too large or deep, a missing key or a
wrong type), not a ROS 2 bag (profile), an unknown schema or message encoding. A file damaged
after its start (a recorder killed mid-run, a truncated copy, a corrupted chunk) still
opens: the records are read by :mod:`hazard_bag.mcapscan`, which bounds every allocation by
the size a record declares and skips a bad chunk to the next good one, so the messages of
every intact chunk are recovered; :attr:`Bag.damage` says what was lost and
:attr:`Bag.recovered` how many messages came through.

The project's metadata (scenario, policy) is stored three times: the MCAP Metadata record
``hazard_guidance`` at the start of the file, ``custom_data`` in metadata.yaml and the
``rosbag2`` record at the end. A bag written since format 1.1 carries a SHA-256 of it
(``hazard_guidance.sha256``); the first copy that matches it is used, so a flipped byte in
one copy is recovered from another, and a bag whose every copy mismatches opens with
:attr:`Bag.metadata_problem` set, which export and report turn into one error line.

A bag of the hazard graph whose first recorded stamp is later than the run's start (sim time
0) was recorded by a recorder that joined late: :attr:`Bag.first_stamp_ns` and
:attr:`Bag.late_s` say what it missed.

Messages come as :class:`BagMessage` (raw CDR bytes, times in ns); :meth:`Bag.decoded`
deserializes them with rclpy (no ``rclpy.init()`` needed).
"""

from __future__ import annotations

import importlib
import json
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, NamedTuple

import yaml

from hazard_bag.errors import (
    BagCorruptError,
    BagNotFoundError,
    ForeignBagError,
    UnknownSchemaError,
)
from hazard_bag.mcapscan import MAGIC, RawChannel, Scan, scan_records
from hazard_bag.profiles import from_yaml
from hazard_bag.writer import (
    CHECKED_KEYS,
    CHECKSUM_KEY,
    PROJECT_KEY,
    RECORDING_KEY,
    metadata_checksum,
)

__all__ = ["CLOCK", "MAX_METADATA_BYTES", "MAX_YAML_DEPTH", "Bag", "BagMessage", "TopicInfo",
           "clock_stamp", "late_text", "load_yaml_bounded", "message_class", "open_bag"]

MAX_METADATA_BYTES = 16 << 20
"""Largest metadata.yaml (or stored YAML text) that is parsed, bytes."""
MAX_YAML_DEPTH = 64
MAX_YAML_ALIASES = 100
MAX_REPORTED_PROBLEMS = 3
CLOCK = "/clock"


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
    """What could not be read (the first problems, one line), or None if intact."""
    recovered: int | None = None
    """Messages read from a damaged file (None if intact)."""
    problems: list[str] = field(default_factory=list)
    """Every problem found in the file, one line each (offsets in bytes)."""
    bad_chunks: int = 0
    """Chunks skipped (CRC, decompression or framing failed)."""
    metadata_problem: str | None = None
    """Why the project's metadata cannot be trusted (every stored copy damaged), or None."""
    first_stamp_ns: int | None = None
    """Earliest sim-time stamp the recorder recorded (ns; first /clock), None if unknown."""
    first_stamps: dict[str, int] = field(default_factory=dict)
    """First sim-time stamp (ns) per topic, as the recorder stored it (empty if not)."""
    _channels: dict[int, str] = field(default_factory=dict, repr=False)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def is_ours(self) -> bool:
        return bool(self.custom)

    @property
    def late_s(self) -> float:
        """Sim time (s) the recorder missed at the start of a run of the hazard graph (which
        starts at t = 0); 0.0 if it was there from the start or this is unknown."""
        if not self.is_ours or self.first_stamp_ns is None or self.first_stamp_ns <= 0:
            return 0.0
        return self.first_stamp_ns / 1e9

    @property
    def intact(self) -> bool:
        """Nothing damaged, nothing missed at the start."""
        return not self.damage and not self.metadata_problem and self.late_s == 0.0

    def require_ours(self) -> None:
        """Raise ForeignBagError unless the bag was recorded by this project, and
        BagCorruptError if its stored metadata is damaged beyond recovery."""
        if not self.is_ours:
            raise ForeignBagError(self.file, f"not a hazard-guidance bag (no '{PROJECT_KEY}' "
                                  "metadata); `hazard bag info` and `play` read any ROS 2 "
                                  "bag, export and report need a bag of the hazard graph")
        if self.metadata_problem:
            raise BagCorruptError(self.file, self.metadata_problem)

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in file (= recorded) order, optionally only of ``topics``."""
        wanted = None if topics is None else set(topics)
        channels = self._channels
        size = self.file.stat().st_size
        with open(self.file, "rb") as fh:
            for m in scan_records(fh, size, Scan()):
                topic = channels.get(m.channel_id)
                if topic is not None and (wanted is None or topic in wanted):
                    yield BagMessage(topic, m.log_time, m.publish_time, m.sequence, m.data)

    def decoded(self, topics: Iterable[str] | None = None,
                bad: dict[str, int] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(message, deserialized ROS message) pairs; UnknownSchemaError for a type this
        installation cannot import. A message that does not deserialize raises
        BagCorruptError, or, with ``bad`` given, is counted there (per topic) and skipped."""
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
                if bad is not None:
                    bad[m.topic] = bad.get(m.topic, 0) + 1
                    continue
                raise BagCorruptError(self.file, f"topic {m.topic}: message at "
                                      f"{m.log_time_ns} ns does not deserialize as "
                                      f"{self.topics[m.topic].type}: "
                                      + _short(str(exc))) from None
            yield m, msg


def late_text(bag: Bag) -> str:
    """One sentence on a recorder that joined late (``bag.late_s`` > 0)."""
    text = (f"the recorder joined late: its first stamp is t = {bag.late_s:.3f} s (sim time), "
            f"the run starts at t = 0 s; the first {bag.late_s:.3f} s are missing")
    early = sorted(t for t, ns in bag.first_stamps.items() if ns < bag.late_s * 1e9 - 0.5)
    if early:
        back = min(bag.first_stamps[t] for t in early) / 1e9
        text += (f" (transient-local history reaches back to t = {back:.3f} s on "
                 f"{len(early)} topic(s): {', '.join(early[:4])}"
                 + (", ..." if len(early) > 4 else "") + ")")
    return text


def message_class(path: Path, topic: str, type_name: str) -> Any:
    """The Python message class of ``pkg/msg/Type``; UnknownSchemaError if not importable."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(p.isidentifier() for p in parts):
        raise UnknownSchemaError(path, topic, _short(type_name, 80),
                                 "is not a ROS 2 message type name")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        raise UnknownSchemaError(path, topic, type_name, "is not installed here (its Python "
                                 f"package '{parts[0]}' has no message '{parts[2]}')") from None


def _short(text: str, limit: int = 200) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit] + "..."


# ---------------------------------------------------------------------------------------------
# Bounded YAML
# ---------------------------------------------------------------------------------------------


def load_yaml_bounded(data: bytes | str, where: Path | str, what: str) -> Any:
    """``yaml.safe_load`` of ``data`` after checking its size (:data:`MAX_METADATA_BYTES`),
    UTF-8, nesting depth (:data:`MAX_YAML_DEPTH`) and alias count on the event stream (which
    PyYAML parses without recursion); BagCorruptError naming ``where`` and ``what``."""
    if isinstance(data, bytes):
        if len(data) > MAX_METADATA_BYTES:
            raise BagCorruptError(where, f"{what} is {len(data)} bytes, beyond the limit of "
                                  f"{MAX_METADATA_BYTES}")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise BagCorruptError(where, f"{what} is not UTF-8 text (byte {exc.start})"
                                  ) from None
    else:
        text = data
        if len(text) > MAX_METADATA_BYTES:
            raise BagCorruptError(where, f"{what} is {len(text)} characters, beyond the limit "
                                  f"of {MAX_METADATA_BYTES}")
    try:
        depth = aliases = 0
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise BagCorruptError(where, f"{what} nests deeper than "
                                          f"{MAX_YAML_DEPTH} levels")
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
            elif isinstance(event, yaml.AliasEvent):
                aliases += 1
                if aliases > MAX_YAML_ALIASES:
                    raise BagCorruptError(where, f"{what} has more than {MAX_YAML_ALIASES} "
                                          "aliases")
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagCorruptError(where, f"{what} is not valid YAML: {_short(str(exc))}") from None
    except (RecursionError, ValueError, OverflowError) as exc:
        raise BagCorruptError(where, f"{what} does not load: {_short(str(exc))}") from None


# ---------------------------------------------------------------------------------------------
# metadata.yaml
# ---------------------------------------------------------------------------------------------


def _check_metadata(meta_file: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping, checked for what this reader uses:
    ``relative_file_paths`` (a list of file names in the directory), ``storage_identifier``
    (a string), ``custom_data`` (a string mapping or null)."""
    try:
        data = meta_file.read_bytes() if meta_file.stat().st_size <= MAX_METADATA_BYTES \
            else None
    except OSError as exc:
        raise BagCorruptError(meta_file, f"cannot be read: {exc.strerror or exc}") from None
    if data is None:
        raise BagCorruptError(meta_file, f"is larger than the limit of {MAX_METADATA_BYTES} "
                              "bytes")
    loaded = load_yaml_bounded(data, meta_file, "the file")
    if not isinstance(loaded, dict) or "rosbag2_bagfile_information" not in loaded:
        shape = type(loaded).__name__ if not isinstance(loaded, dict) else "a mapping without it"
        raise ForeignBagError(meta_file, "has no 'rosbag2_bagfile_information' mapping (it is "
                              f"{'null' if loaded is None else shape}); not a rosbag2 bag "
                              "directory")
    meta = loaded["rosbag2_bagfile_information"]
    key = "rosbag2_bagfile_information"
    if not isinstance(meta, dict):
        raise BagCorruptError(meta_file, f"'{key}' is {_kind(meta)}; allowed a mapping")
    if "relative_file_paths" not in meta:
        raise BagCorruptError(meta_file, f"'{key}.relative_file_paths' is missing; allowed a "
                              "list of file names")
    files = meta["relative_file_paths"]
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise BagCorruptError(meta_file, f"'{key}.relative_file_paths' is {_kind(files)}; "
                              "allowed a list of file names")
    for f in files:
        parts = PurePosixPath(f).parts
        if not f or PurePosixPath(f).is_absolute() or ".." in parts or "\x00" in f:
            raise BagCorruptError(meta_file, f"'{key}.relative_file_paths' entry "
                                  f"'{_short(f, 80)}': allowed a file name inside the bag "
                                  "directory")
    storage = meta.get("storage_identifier", "mcap")
    if not isinstance(storage, str):
        raise BagCorruptError(meta_file, f"'{key}.storage_identifier' is {_kind(storage)}; "
                              "allowed a string (mcap)")
    custom = meta.get("custom_data")
    if custom is not None and not (isinstance(custom, dict) and all(
            isinstance(k, str) and isinstance(v, str) for k, v in custom.items())):
        raise BagCorruptError(meta_file, f"'{key}.custom_data' is {_kind(custom)}; allowed a "
                              "mapping of strings to strings, or null")
    return meta


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "a mapping with other values"
    if isinstance(value, list):
        return "a list with other items"
    return f"{type(value).__name__} {_short(repr(value), 60)}"


def _locate(path: Path) -> tuple[Path, Path | None, dict[str, Any] | None]:
    if path.is_dir():
        meta_file = path / "metadata.yaml"
        meta: dict[str, Any] | None = None
        if meta_file.exists():
            meta = _check_metadata(meta_file)
            files = [path / f for f in meta["relative_file_paths"]]
            mcaps = [f for f in files if f.suffix == ".mcap"]
            if files and not mcaps:
                raise ForeignBagError(meta_file, "storage "
                                      f"'{_short(meta.get('storage_identifier', ''), 40)}' "
                                      "is not MCAP")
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


# ---------------------------------------------------------------------------------------------
# The project's metadata
# ---------------------------------------------------------------------------------------------


def _ours(custom: dict[str, str] | None) -> dict[str, str]:
    return {k: v for k, v in (custom or {}).items() if k.startswith(PROJECT_KEY + ".")}


def _choose_custom(file: Path, scan: Scan, meta: dict[str, Any] | None
                   ) -> tuple[dict[str, str], str | None, list[str]]:
    """(project metadata, problem, notes): the first stored copy that matches its checksum."""
    copies: list[tuple[str, dict[str, str]]] = []
    if PROJECT_KEY in scan.metadata:
        copies.append(("the MCAP record", dict(scan.metadata[PROJECT_KEY])))
    if meta is not None and _ours(meta.get("custom_data")):
        copies.append(("metadata.yaml", _ours(meta.get("custom_data"))))
    rosbag2 = scan.metadata.get("rosbag2", {}).get("serialized_metadata")
    if rosbag2:
        try:
            info = load_yaml_bounded(rosbag2, file, "the rosbag2 record")
            if isinstance(info, dict) and "rosbag2_bagfile_information" in info:
                info = info["rosbag2_bagfile_information"]
            custom = info.get("custom_data") if isinstance(info, dict) else None
            if isinstance(custom, dict) and _ours({str(k): str(v) for k, v in custom.items()}):
                copies.append(("the rosbag2 record",
                               _ours({str(k): str(v) for k, v in custom.items()})))
        except BagCorruptError:
            pass
    if not copies:
        return {}, None, []
    sums = {c.get(CHECKSUM_KEY) for _, c in copies} - {None}
    if not sums:  # written before the checksum: the copies vote
        def key(c: dict[str, str]) -> tuple[str | None, ...]:
            return tuple(c.get(k) for k in CHECKED_KEYS)

        votes: dict[tuple[str | None, ...], list[str]] = {}
        for name, c in copies:
            votes.setdefault(key(c), []).append(name)
        if len(votes) == 1:
            return copies[0][1], None, []
        best = max(votes.values(), key=len)
        if 2 * len(best) > len(copies):
            chosen = next(c for n, c in copies if n == best[0])
            bad = [n for n, _ in copies if n not in best]
            return chosen, None, [f"the project metadata in {', '.join(bad)} differs from the "
                                  f"other copies (damaged); the copy in {best[0]} is used"]
        return copies[0][1], ("the stored copies of the scenario and policy (project "
                              f"metadata) differ ({', '.join(n for n, _ in copies)}), and "
                              "none carries a checksum to tell the damaged one"), []
    notes = []
    for name, c in copies:
        if metadata_checksum(c) in sums:
            bad = [n for n, other in copies if metadata_checksum(other) not in sums]
            if bad:
                notes.append(f"the project metadata in {', '.join(bad)} is damaged "
                             f"(checksum mismatch); the copy in {name} is used")
            return c, None, notes
    return copies[0][1], ("the stored scenario and policy (project metadata) are damaged in "
                          f"every copy ({', '.join(n for n, _ in copies)}: checksum mismatch)"
                          ), []


def clock_stamp(data: bytes) -> int | None:
    """The stamp (ns) of a CDR rosgraph_msgs/Clock, or None if it is not one."""
    if len(data) < 12 or data[:2] not in (b"\x00\x01", b"\x00\x00"):
        return None
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec if nsec < 1_000_000_000 else None


def _first_stamp(meta: dict[str, Any] | None, scan: Scan, first_clock: bytes | None
                 ) -> int | None:
    """The recorder's first stamp: its ``hazard_guidance.recording`` record, else
    metadata.yaml, else the first recorded /clock."""
    key = f"{RECORDING_KEY}.first_stamp_ns"
    stored = scan.metadata.get(RECORDING_KEY, {}).get(key)
    if stored is None and meta is not None:
        stored = (meta.get("custom_data") or {}).get(key)
    if stored is not None:
        try:
            return int(stored)
        except ValueError:
            pass
    return clock_stamp(first_clock) if first_clock is not None else None


def _stored_stamps(scan: Scan) -> dict[str, int]:
    raw = scan.metadata.get(RECORDING_KEY, {}).get(f"{RECORDING_KEY}.first_stamps")
    if not raw or len(raw) > MAX_METADATA_BYTES:
        return {}
    try:
        data = json.loads(raw)
    except ValueError:
        return {}
    if not isinstance(data, dict):
        return {}
    return {str(k): v for k, v in data.items() if isinstance(v, int)}


# ---------------------------------------------------------------------------------------------
# open_bag
# ---------------------------------------------------------------------------------------------


def open_bag(path: str | Path) -> Bag:
    """Open and check a bag; see the module docstring for what is raised."""
    file, directory, meta = _locate(Path(path))
    try:
        with open(file, "rb") as fh:
            head = fh.read(len(MAGIC))
            size = os.fstat(fh.fileno()).st_size
            if head != MAGIC:
                raise BagCorruptError(file, "not an MCAP file (its first bytes are not the "
                                      "MCAP magic)")
            scan = Scan()
            counts: dict[int, int] = {}
            first: dict[int, int] = {}
            last: dict[int, int] = {}
            first_data: dict[int, bytes] = {}
            for m in scan_records(fh, size, scan):
                c = m.channel_id
                counts[c] = counts.get(c, 0) + 1
                if c not in first or m.log_time < first[c]:
                    first[c] = m.log_time
                if c not in last or m.log_time > last[c]:
                    last[c] = m.log_time
                first_data.setdefault(c, m.data)
    except OSError as exc:
        raise BagCorruptError(file, f"cannot be read: {exc.strerror or exc}") from None
    if scan.profile != "ros2":
        if scan.profile is None and not scan.channels and scan.problems:
            raise BagCorruptError(file, f"damaged before any record: {scan.problems[0]}")
        raise ForeignBagError(file, f"MCAP profile '{_short(scan.profile or '', 40)}' is not "
                              "a ROS 2 bag (profile 'ros2', as rosbag2 writes)")
    channels: dict[int, RawChannel] = dict(scan.channels)
    for cid, ch in scan.summary_channels.items():
        channels.setdefault(cid, ch)
    schemas = dict(scan.schemas)
    for sid, sc in scan.summary_schemas.items():
        schemas.setdefault(sid, sc)
    problems = list(scan.problems)
    topics: dict[str, TopicInfo] = {}
    by_id: dict[int, str] = {}
    for ch in channels.values():
        if ch.topic in topics:
            problems.append(f"topic {ch.topic} has a second channel (id {ch.id}); its "
                            "messages are left out")
            continue
        schema = schemas.get(ch.schema_id)
        if schema is None:
            if counts.get(ch.id):
                problems.append(f"topic {ch.topic}: its schema (id {ch.schema_id}) was lost; "
                                f"its {counts[ch.id]} messages are left out")
            continue
        if schema.encoding != "ros2msg" or ch.message_encoding != "cdr":
            raise UnknownSchemaError(file, ch.topic, _short(schema.name, 80),
                                     f"has encoding '{_short(schema.encoding, 40)}'/"
                                     f"'{_short(ch.message_encoding, 40)}'; allowed ros2msg "
                                     "schemas with cdr messages")
        try:
            profiles = from_yaml(ch.metadata.get("offered_qos_profiles", ""))
        except (yaml.YAMLError, RecursionError, ValueError):
            profiles = []
            problems.append(f"topic {ch.topic}: its offered_qos_profiles do not parse")
        topics[ch.topic] = TopicInfo(ch.topic, schema.name, counts.get(ch.id, 0), profiles,
                                     ch.metadata.get("topic_type_hash", ""))
        by_id[ch.id] = ch.topic
    lost = sum(n for c, n in counts.items() if c not in by_id and c in channels)
    orphans = sum(n for c, n in counts.items() if c not in channels)
    if orphans:
        problems.append(f"{orphans} messages on channels that were never defined (their "
                        "definition was lost) are left out")
    known = [c for c in counts if c in by_id]
    total = sum(counts[c] for c in known)
    custom, meta_problem, notes = _choose_custom(file, scan, meta)
    problems += notes
    if scan.statistics_count is not None and not scan.problems \
            and scan.statistics_count != total + lost + orphans:
        problems.append(f"the summary counts {scan.statistics_count} messages, "
                        f"{total + lost + orphans} were read")
    clock_id = next((c for c in known if by_id[c] == CLOCK), None)
    bag = Bag(file=file, directory=directory, topics=topics, message_count=total,
              start_ns=min((first[c] for c in known), default=0),
              end_ns=max((last[c] for c in known), default=0),
              custom=custom, problems=problems, bad_chunks=scan.bad_chunks,
              metadata_problem=meta_problem, _channels=by_id)
    if problems:
        shown = "; ".join(problems[:MAX_REPORTED_PROBLEMS])
        more = len(problems) - MAX_REPORTED_PROBLEMS
        bag.damage = shown + (f" (and {more} more)" if more > 0 else "")
        bag.recovered = total
    if custom:
        bag.first_stamp_ns = _first_stamp(
            meta, scan, first_data.get(clock_id) if clock_id is not None else None)
        bag.first_stamps = _stored_stamps(scan)
    return bag
