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

import os
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType, Writer

from hazard_bag.definitions import full_definition, type_hash
from hazard_bag.errors import BagError
from hazard_bag.profiles import to_yaml

__all__ = ["COMPRESSIONS", "PROJECT_KEY", "BagWriter"]

COMPRESSIONS = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD,
                "lz4": CompressionType.LZ4}
PROJECT_KEY = "hazard_guidance"
"""Name of the MCAP Metadata record (and prefix of metadata.yaml custom_data keys) that marks
a bag of this project and carries its scenario."""
LIBRARY = "hazard_bag 0.1.0 (mcap python)"
ROS_DISTRO = "jazzy"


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
        ``custom_data``: string key/values stored in metadata.yaml and the MCAP file.
        Raises BagError if ``path`` exists or the compression is unknown.
        """
        if compression not in COMPRESSIONS:
            raise BagError(f"compression '{compression}': allowed {', '.join(COMPRESSIONS)}")
        self.directory = Path(path)
        if self.directory.exists():
            raise BagError(f"{self.directory}: already exists; choose a new bag directory")
        self.directory.mkdir(parents=True)
        self.file = self.directory / f"{self.directory.name}_0.mcap"
        self.compression = compression
        self.custom_data = dict(custom_data or {})
        self._stream: BinaryIO = open(self.file, "wb")  # noqa: SIM115 (closed in finish)
        self._mcap = Writer(self._stream, chunk_size=chunk_size,
                            compression=COMPRESSIONS[compression])
        self._mcap.start(profile="ros2", library=LIBRARY)
        if self.custom_data:  # first, so that even a truncated file says what it is
            self._mcap.add_metadata(PROJECT_KEY, self.custom_data)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._span = _Span()
        self._finished = False

    # -- writing ---------------------------------------------------------------------------

    def add_topic(self, name: str, type_name: str, profiles: list[dict[str, Any]],
                  hash_string: str | None = None) -> None:
        """Register topic ``name`` of ROS type ``type_name`` (``pkg/msg/Type``) with the QoS
        profiles its publishers offered. Registering a topic twice is a no-op."""
        if name in self._topics:
            return
        if type_name not in self._schemas:
            data = full_definition(type_name).encode()
            self._schemas[type_name] = self._mcap.register_schema(type_name, "ros2msg", data)
        digest = type_hash(type_name) if hash_string is None else hash_string
        metadata = {"offered_qos_profiles": to_yaml(profiles), "topic_type_hash": digest}
        cid = self._mcap.register_channel(name, "cdr", self._schemas[type_name], metadata)
        self._topics[name] = _Topic(name, type_name, list(profiles), digest, cid)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialized message of a registered topic."""
        t = self._topics[topic]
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
        """Write the summary section and metadata.yaml and close the file (idempotent)."""
        if self._finished:
            return
        self._finished = True
        meta = self.metadata()
        self._mcap.add_metadata("rosbag2", {
            "serialized_metadata": yaml.safe_dump(meta, sort_keys=False),
            "ROS_DISTRO": ROS_DISTRO})
        self._mcap.finish()  # type: ignore[no-untyped-call]
        self._stream.close()
        text = yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False)
        tmp = self.directory / "metadata.yaml.tmp"
        tmp.write_text(text)
        tmp.replace(self.directory / "metadata.yaml")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.finish()
