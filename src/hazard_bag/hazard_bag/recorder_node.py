"""The recorder node: every topic of the graph (or a given list) into a rosbag2-style MCAP bag.

    ros2 run hazard_bag recorder --ros-args -p output:=bags/run [-p topics:="[/clock, ...]"]
        [-p compression:=zstd] [-p scenario:=paper]

Subscribes as serialized messages (no deserialization), with the QoS adapted to what the
publishers offer (all RELIABLE -> RELIABLE, all TRANSIENT_LOCAL -> TRANSIENT_LOCAL, as rosbag2
does), so a late start still gets the writers' history. Log time = receive time, publish time
= the writer's source timestamp (ns, wall clock). Listed topics of the hazard contract
(``hazard_msgs_py``) are subscribed at once with the contract's type and QoS, so the recorder
is in place before the run starts; other topics are found by polling the graph, so the
recorder can start before or after their nodes. With ``topics`` empty it records every topic
except ``/rosout`` and ``/parameter_events``.

SIGINT (Ctrl-C) or SIGTERM: the recorder takes what is still queued until the graph has been
quiet for ``drain`` s, then finalizes the bag (summary, metadata.yaml) and exits 0.

The bag says when the recorder joined: its first sim-time stamp (the first ``/clock`` it
recorded; without ``/clock``, the earliest header stamp of the topics' first messages) and the
first stamp of each topic (a TRANSIENT_LOCAL topic's history can reach back before the
recorder joined) are stored at finish (``hazard_guidance.recording``), and readers compare
them with the run's start, t = 0. A bag that cannot be written (a full disk, a file size
limit) ends the recorder with one line naming the file and exit 1; what reached the disk stays
readable up to its last chunk.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Sequence
from types import FrameType
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok, try_shutdown

from hazard_bag.errors import BagError, BagWriteError
from hazard_bag.profiles import profile_dict
from hazard_bag.reader import CLOCK, clock_stamp, message_class
from hazard_bag.writer import COMPRESSIONS, MAX_CHUNK_SIZE, PROJECT_KEY, BagWriter
from hazard_msgs_py import qos
from hazard_msgs_py.names import Topics
from hazard_msgs_py.runtime import ConfigError, quiet_sub

EXIT_CONFIG = 2
EXIT_WRITE = 1
SKIPPED = ("/rosout", "/parameter_events")
READER_DEPTH = 10000
POLL_S = 0.005


PARAMETERS: tuple[tuple[str, Any, str, str], ...] = (
    ("output", "", "", "Bag directory to create (required; must not exist)"),
    ("topics", Parameter.Type.STRING_ARRAY, "",
     "Topics to record; empty: every topic but /rosout and /parameter_events"),
    ("compression", "none", "", "Chunk compression: none (rosbag2's default), zstd or lz4"),
    ("chunk_size", 1 << 20, "bytes", "MCAP chunk size"),
    ("scenario", "", "", "Scenario of the run ('paper' or a YAML path), stored in the bag for "
     "export and report"),
    ("drain", 0.5, "s", "On stop, keep taking messages until none came for this long"),
)
"""(name, default, units, description) of the recorder's parameters, all read-only."""


def parameter_table() -> str:
    """The README's table of the recorder's parameters."""
    rows = ["| parameter | default | units | description |", "|---|---|---|---|"]
    for name, default, units, text in PARAMETERS:
        shown = "[]" if isinstance(default, Parameter.Type) else repr(default)
        rows.append(f"| `{name}` | `{shown}` | {units} | {text} |")
    return "\n".join(rows)


def recorder_custom_data(scenario: str) -> dict[str, str]:
    """The project's metadata of a bag: format version, and the scenario it ran (YAML)."""
    data = {f"{PROJECT_KEY}.format": "1"}
    if scenario:
        from hazard_core.scenario import load_scenario

        scn = load_scenario(scenario)
        data[f"{PROJECT_KEY}.scenario"] = yaml.safe_dump(scn.to_dict(), sort_keys=False)
        data[f"{PROJECT_KEY}.policy"] = scn.guidance.policy
    return data


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        values = {name: self.declare_parameter(name, default, ParameterDescriptor(
            description=f"{text} [{units}]" if units else text, read_only=True,
            integer_range=[IntegerRange(from_value=1024, to_value=MAX_CHUNK_SIZE, step=1)]
            if name == "chunk_size" else [])).value
            for name, default, units, text in PARAMETERS}
        output, compression, scenario = values["output"], values["compression"], \
            values["scenario"]
        topics = values["topics"] or []
        chunk_size = values["chunk_size"]
        self.drain = float(values["drain"])
        if not output:
            raise ConfigError("parameter 'output' is required: the bag directory to create")
        if compression not in COMPRESSIONS:
            raise ConfigError(f"parameter 'compression' = {compression!r}: allowed "
                              + ", ".join(COMPRESSIONS))
        bad = [t for t in topics if not t.startswith("/")]
        if bad:
            raise ConfigError(f"parameter 'topics': '{bad[0]}' is not an absolute topic name")
        try:
            custom = recorder_custom_data(str(scenario))
        except Exception as exc:  # HazardCoreError, OSError: the scenario cannot be used
            raise ConfigError(f"parameter 'scenario' = {scenario!r}: {exc}") from None
        try:
            self.bag = BagWriter(str(output), compression=str(compression),
                                 chunk_size=int(chunk_size), custom_data=custom)
        except BagWriteError:
            raise  # a full disk: exit 1, not a configuration error
        except (BagError, OSError) as exc:
            raise ConfigError(f"parameter 'output': {exc}") from None
        self.wanted = list(dict.fromkeys(topics))
        self.subscribed: dict[str, Any] = {}
        self.last_message = time.monotonic()
        self.first_data: dict[str, bytes] = {}
        """The first message (CDR) recorded on each topic, for the first stamp."""
        # The subscriptions live on a hidden node that no executor spins: a timer takes
        # whatever has arrived on all of them every POLL_S, instead of one executor wake per
        # message (the recorder shares 2 cores with the graph it records).
        self.io = rclpy.create_node("_recorder_io", context=self.context,
                                    start_parameter_services=False)
        self.discovery = self.create_timer(0.05, self._discover)
        self._subscribe_contract_topics()
        self._discover()
        self.poller = self.create_timer(POLL_S, self.poll)
        what = ", ".join(self.wanted) if self.wanted else "every topic"
        self.get_logger().info(f"recorder: {what} -> {self.bag.file}")

    def _subscribe_contract_topics(self) -> None:
        """Listed topics of the hazard contract are subscribed at once, with the contract's
        type and QoS, before their publishers are discovered: the recorder is then in place
        before the run starts, whatever the discovery order."""
        for name in self.wanted:
            type_name, profile = Topics.type_of(name), qos.for_topic(name)
            if type_name and profile and name not in self.subscribed:
                self._subscribe(name, type_name, [], profile)

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self.subscribed or not types:
                continue
            if self.wanted and name not in self.wanted:
                continue
            if not self.wanted and name in SKIPPED:
                continue
            pubs = self.get_publishers_info_by_topic(name)
            if not pubs:
                continue
            self._subscribe(name, types[0], pubs)
        if self.wanted and len(self.subscribed) == len(self.wanted):
            self.discovery.cancel()  # every listed topic is in; stop polling the graph

    def _subscribe(self, name: str, type_name: str, pubs: Sequence[Any],
                   contract: QoSProfile | None = None) -> None:
        try:
            cls = message_class(self.bag.file, name, type_name)
            offered = [p.qos_profile for p in pubs] if contract is None else [contract]
            profiles = [profile_dict(q) for q in offered]
            hashes = {str(p.topic_type_hash) for p in pubs}
            digest = hashes.pop() if len(hashes) == 1 else None
            self.bag.add_topic(name, type_name, profiles,
                               digest if digest and digest.startswith("RIHS") else None)
        except Exception as exc:  # a type we cannot import or define: say so, skip it
            self.subscribed[name] = None
            self.get_logger().error(f"recorder: cannot record {name} ({type_name}): {exc}")
            return
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        request: QoSProfile = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
            else DurabilityPolicy.VOLATILE)
        self.subscribed[name] = self.io.create_subscription(
            cls, name, lambda _msg: None, request, raw=True, event_callbacks=quiet_sub())
        self.get_logger().info(f"recorder: recording {name} ({type_name})")

    def poll(self) -> int:
        """Take and write every message that has arrived; returns how many."""
        n = 0
        write = self.bag.write
        for name, sub in self.subscribed.items():
            if sub is None:
                continue
            handle = sub.handle
            while True:
                with handle:
                    got = handle.take_message(sub.msg_type, True)
                if got is None:
                    break
                data, info = got
                if name not in self.first_data:
                    self.first_data[name] = bytes(data)
                    self.get_logger().info(f"recorder: first message on {name}")
                write(name, data, time.time_ns(), int(info.get("source_timestamp", 0)) or None)
                n += 1
        if n:
            self.last_message = time.monotonic()
        return n

    def first_stamps(self) -> dict[str, int]:
        """The sim-time stamp (ns) of the first message recorded on each topic that has one
        (/clock: its time; others: header.stamp)."""
        from rclpy.serialization import deserialize_message

        out: dict[str, int] = {}
        for name, data in self.first_data.items():
            if name == CLOCK:
                stamp_ns = clock_stamp(data)
                if stamp_ns is not None:
                    out[name] = stamp_ns
                continue
            sub = self.subscribed.get(name)
            try:
                msg = deserialize_message(data, sub.msg_type) if sub is not None else None
                stamp = msg.header.stamp if msg is not None else None
            except Exception:  # no header, or does not deserialize: no stamp from it
                continue
            if stamp is not None:
                out[name] = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        return out

    def finish(self) -> dict[str, int]:
        self.poll()
        stamps = self.first_stamps()
        self.bag.first_stamps = stamps
        self.bag.first_stamp_ns = stamps.get(CLOCK, min(stamps.values(), default=None))
        self.bag.finish()
        return self.bag.counts()

    def destroy_node(self) -> None:
        self.io.destroy_node()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run_recorder(args))


def run_recorder(args: Sequence[str] | None = None) -> int:
    """Jazzy main with a draining stop: SIGINT/SIGTERM end the spin, queued messages are
    still taken, the bag is finalized; exit 0 (2 on a configuration error, 1 if the bag
    cannot be written)."""
    stop = {"asked": False}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop["asked"] = True

    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node: RecorderNode | None = None
    code = 0
    try:
        node = RecorderNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop["asked"] and ok():
            executor.spin_once(timeout_sec=0.1)
        deadline = time.monotonic() + 30.0
        while ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - node.last_message > node.drain:
                break
        counts = node.finish()
        node.get_logger().info(f"recorder: {sum(counts.values())} messages on "
                               f"{len(counts)} topics -> {node.bag.file}")
    except ConfigError as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except BagError as exc:  # BagWriteError: a full disk, a file size limit...
        print(f"recorder: error: {exc}", file=sys.stderr)
        code = EXIT_WRITE
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None:
            try:
                node.finish()
            except BagError as exc:
                print(f"recorder: error: {exc}", file=sys.stderr)
                code = EXIT_WRITE
    finally:
        if node is not None:
            try:
                node.bag.finish()
            except BagError as exc:
                if code == 0:
                    print(f"recorder: error: {exc}", file=sys.stderr)
                    code = EXIT_WRITE
            node.destroy_node()
        try_shutdown()
    return code


if __name__ == "__main__":
    main()
