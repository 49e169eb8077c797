"""Write a bag the way rosbag2's MCAP storage (Jazzy) does, without rosbag2.

    with BagWriter("bags/run", compression="zstd") as bag:
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock", [profile_dict(qos.CLOCK)])
        bag.write("/clock", cdr_bytes, log_time_ns, publish_time_ns)

gives ``bags/run/run_0.mcap`` (profile ``ros2``, ``ros2msg`` schemas with the full definition
text, ``cdr`` channels with ``offered_qos_profiles`` and ``topic_type_hash``, chunks with
indexes, a Statistics record and the summary section, a ``rosbag2`` Metadata record) and
``bags/run/metadata.yaml`` (rosbag2_bagfile_information, version 9), so ``ros2 bag info`` and
``ros2 bag play`` on a native install and Foxglove open it. :meth:`BagWriter.finish` is
idempotent and runs on ``__exit__``; messages are flushed to disk chunk by chunk, so a killed
recorder leaves a file whose messages up to the last full chunk can be recovered.

Times are integer nanoseconds (wall clock, as rosbag2 records them).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType, Writer

from hazard_bag.definitions import full_definition, type_hash
from hazard_bag.errors import BagError, BagWriteError
from hazard_bag.profiles import to_yaml

__all__ = ["CHECKED_KEYS", "CHECKSUM_KEY", "COMPRESSIONS", "MAX_CHUNK_SIZE", "PROJECT_KEY",
           "RECORDING_KEY", "BagWriter", "metadata_checksum"]

COMPRESSIONS = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD,
                "lz4": CompressionType.LZ4}
PROJECT_KEY = "hazard_guidance"
"""Name of the MCAP Metadata record (and prefix of metadata.yaml custom_data keys) that marks
a bag of this project and carries its scenario."""
CHECKED_KEYS = (f"{PROJECT_KEY}.format", f"{PROJECT_KEY}.scenario", f"{PROJECT_KEY}.policy")
"""The project metadata entries covered by :data:`CHECKSUM_KEY`."""
CHECKSUM_KEY = f"{PROJECT_KEY}.sha256"
"""SHA-256 of the :data:`CHECKED_KEYS` entries (:func:`metadata_checksum`), stored with them
when a scenario is stored, so a reader can tell a damaged copy."""
RECORDING_KEY = f"{PROJECT_KEY}.recording"
"""Name of the MCAP Metadata record written at :meth:`BagWriter.finish` with what the
recorder saw: ``hazard_guidance.recording.first_stamp_ns`` (its first sim-time stamp, ns; also
in metadata.yaml custom_data), ``.first_stamps`` (JSON: topic -> first stamp, ns) and
``.run_start_ns`` (0: a run starts at sim time 0)."""
MAX_CHUNK_SIZE = 64 << 20
"""Largest ``chunk_size`` (bytes): readers refuse chunks beyond 256 MiB."""
LIBRARY = "hazard_bag 0.1.0 (mcap python)"
ROS_DISTRO = "jazzy"


def metadata_checksum(custom: dict[str, str]) -> str:
    """SHA-256 (hex) of the :data:`CHECKED_KEYS` entries of ``custom``."""
    items = sorted((k, custom[k]) for k in CHECKED_KEYS if k in custom)
    return hashlib.sha256(json.dumps(items).encode()).hexdigest()


@dataclass
class _Topic:
    name: str
    type: str
    profiles: list[dict[str, Any]]
    type_hash: str
    channel_id: int
    count: int = 0
    sequence: int = 0


@dataclass
class _Span:
    start: int | None = None
    end: int | None = None
    count: int = 0


class BagWriter:
    """A rosbag2-compatible MCAP bag directory, written message by message."""

    def __init__(self, path: str | os.PathLike[str], compression: str = "none",
                 chunk_size: int = 1 << 20, custom_data: dict[str, str] | None = None) -> None:
        """Create bag directory ``path`` (it must not exist, as with ``ros2 bag record -o``).

        ``compression``: ``none`` (rosbag2's default), ``zstd`` or ``lz4``, per chunk.
        ``custom_data``: string key/values stored in metadata.yaml and the MCAP file (with
        :data:`CHECKSUM_KEY` added when it holds a scenario).
        Raises BagError if ``path`` exists, the compression or chunk size is not allowed, and
        BagWriteError (here and in every later call) if the file cannot be written.
        """
        if compression not in COMPRESSIONS:
            raise BagError(f"compression '{compression}': allowed {', '.join(COMPRESSIONS)}")
        if not 1024 <= chunk_size <= MAX_CHUNK_SIZE:
            raise BagError(f"chunk size {chunk_size}: allowed 1024 to {MAX_CHUNK_SIZE} bytes")
        self.directory = Path(path)
        if self.directory.exists():
            raise BagError(f"{self.directory}: already exists; choose a new bag directory")
        self.file = self.directory / f"{self.directory.name}_0.mcap"
        self.compression = compression
        self.custom_data = dict(custom_data or {})
        if f"{PROJECT_KEY}.scenario" in self.custom_data:
            self.custom_data[CHECKSUM_KEY] = metadata_checksum(self.custom_data)
        self._finished = False
        self._failed: BagWriteError | None = None
        with self._guard(self.directory):
            self.directory.mkdir(parents=True)
            self._stream: BinaryIO = open(self.file, "wb")  # noqa: SIM115 (closed in finish)
        with self._guard():
            self._mcap = Writer(self._stream, chunk_size=chunk_size,
                                compression=COMPRESSIONS[compression])
            self._mcap.start(profile="ros2", library=LIBRARY)
            if self.custom_data:  # first, so that even a truncated file says what it is
                self._mcap.add_metadata(PROJECT_KEY, self.custom_data)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._span = _Span()
        self.first_stamp_ns: int | None = None
        """The recorder's first sim-time stamp (ns), stored by :meth:`finish` if set."""
        self.first_stamps: dict[str, int] = {}
        """The first sim-time stamp (ns) recorded per topic, stored by :meth:`finish`."""

    @contextlib.contextmanager
    def _guard(self, path: Path | None = None) -> Iterator[None]:
        """Turn an OSError (a full disk, a lost mount, a file size limit) into one
        BagWriteError naming the file; after it every write fails at once the same way."""
        if self._failed is not None:
            raise self._failed
        try:
            yield
        except OSError as exc:
            self._failed = BagWriteError(path or self.file, exc)
            self._close_quietly()
            raise self._failed from None

    def _close_quietly(self) -> None:
        stream = getattr(self, "_stream", None)
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()

    # -- writing ---------------------------------------------------------------------------

    def add_topic(self, name: str, type_name: str, profiles: list[dict[str, Any]],
                  hash_string: str | None = None) -> None:
        """Register topic ``name`` of ROS type ``type_name`` (``pkg/msg/Type``) with the QoS
        profiles its publishers offered. Registering a topic twice is a no-op."""
        if name in self._topics:
            return
        if type_name not in self._schemas:
            data = full_definition(type_name).encode()
            with self._guard():
                self._schemas[type_name] = self._mcap.register_schema(type_name, "ros2msg",
                                                                      data)
        digest = type_hash(type_name) if hash_string is None else hash_string
        metadata = {"offered_qos_profiles": to_yaml(profiles), "topic_type_hash": digest}
        with self._guard():
            cid = self._mcap.register_channel(name, "cdr", self._schemas[type_name], metadata)
        self._topics[name] = _Topic(name, type_name, list(profiles), digest, cid)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialized message of a registered topic."""
        t = self._topics[topic]
        with self._guard():
            self._mcap.add_message(t.channel_id, log_time=log_time_ns, data=data,
                                   publish_time=log_time_ns if publish_time_ns is None
                                   else publish_time_ns, sequence=t.sequence)
        t.sequence = (t.sequence + 1) & 0xFFFFFFFF
        t.count += 1
        span = self._span
        span.count += 1
        if span.start is None or log_time_ns < span.start:
            span.start = log_time_ns
        if span.end is None or log_time_ns > span.end:
            span.end = log_time_ns

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: t.count for name, t in self._topics.items()}

    # -- closing ---------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping of the bag as written so far."""
        start = self._span.start or 0
        duration = (self._span.end or start) - start
        topics = [{
            "topic_metadata": {
                "name": t.name, "type": t.type, "serialization_format": "cdr",
                "offered_qos_profiles": t.profiles, "type_description_hash": t.type_hash,
            },
            "message_count": t.count,
        } for t in self._topics.values()]
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._span.count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file.name],
            "files": [{"path": self.file.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": self._span.count}],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": ROS_DISTRO,
        }

    def finish(self) -> None:
        """Write the summary section and metadata.yaml and close the file (idempotent).

        After a failed write (BagWriteError) it does nothing: the file holds what reached
        the disk, and readers recover its complete chunks."""
        if self._finished or self._failed is not None:
            return
        self._finished = True
        if self.first_stamp_ns is not None:
            self.custom_data[f"{RECORDING_KEY}.first_stamp_ns"] = str(self.first_stamp_ns)
        meta = self.metadata()
        with self._guard():
            if self.first_stamp_ns is not None:
                self._mcap.add_metadata(RECORDING_KEY, {
                    f"{RECORDING_KEY}.first_stamp_ns": str(self.first_stamp_ns),
                    f"{RECORDING_KEY}.first_stamps": json.dumps(self.first_stamps,
                                                                sort_keys=True),
                    f"{RECORDING_KEY}.run_start_ns": "0"})
            self._mcap.add_metadata("rosbag2", {
                "serialized_metadata": yaml.safe_dump(meta, sort_keys=False),
                "ROS_DISTRO": ROS_DISTRO})
            self._mcap.finish()  # type: ignore[no-untyped-call]
            self._stream.close()
        text = yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False)
        tmp = self.directory / "metadata.yaml.tmp"
        with self._guard(tmp):
            tmp.write_text(text)
            tmp.replace(self.directory / "metadata.yaml")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.finish()
