"""Bag format: what the writer puts in the MCAP file and metadata.yaml (rosbag2's layout,
design.md section 4), read back by our reader and by an independent decoder (mcap_ros2, the
ros2msg/CDR decoder Foxglove's reader is built on); and every kind of bad input.

No node is started; messages are real ROS messages serialized with rclpy (no rclpy.init()).
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory

pytestmark = pytest.mark.ros

FIELD_TYPE = "sensor_msgs/msg/PointCloud2"


def _codecs() -> Any:
    from hazard_msgs_py import codecs

    return codecs


def _write_bag(path: Path, n: int = 60, compression: str = "zstd", chunk_size: int = 20_000,
               custom: dict[str, str] | None = None) -> dict[str, list[bytes]]:
    """A bag with n fields, n clocks and n l2 messages; returns the serialized payloads."""
    from rclpy.serialization import serialize_message

    from hazard_bag.profiles import profile_dict
    from hazard_bag.writer import BagWriter
    from hazard_msgs_py import qos

    codecs = _codecs()
    rng = np.random.default_rng(7)
    x = np.linspace(0.0, 1.0, 6)
    sent: dict[str, list[bytes]] = {"/plant/field": [], "/clock": [], "/observer/l2_error": []}
    with BagWriter(path, compression=compression, chunk_size=chunk_size,
                   custom_data=custom if custom is not None else {"hazard_guidance.format": "1"}
                   ) as bag:
        bag.add_topic("/plant/field", FIELD_TYPE, [profile_dict(qos.FIELDS)])
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock", [profile_dict(qos.CLOCK)])
        bag.add_topic("/observer/l2_error", "geometry_msgs/msg/Vector3Stamped",
                      [profile_dict(qos.STREAM)])
        for k in range(n):
            stamp = k * 10_000_000
            msgs = {"/plant/field": codecs.encode_field(x, x, rng.random((6, 6)), stamp),
                    "/clock": codecs.encode_clock(stamp),
                    "/observer/l2_error": codecs.encode_l2(stamp, 1.0 / (k + 1), 2.0, 3.0)}
            for j, (topic, msg) in enumerate(msgs.items()):  # distinct, increasing log times
                data = serialize_message(msg)
                sent[topic].append(data)
                bag.write(topic, data, 1_000_000_000 + 1000 * k + j, 999_000_000 + 1000 * k)
    return sent


@pytest.fixture
def bag_dir(tmp_path: Path) -> Path:
    _write_bag(tmp_path / "run")
    return tmp_path / "run"


# ---------------------------------------------------------------------------------------------
# Layout: schemas, channels, records, metadata.yaml
# ---------------------------------------------------------------------------------------------


def test_schema_text_is_rosbag2s_concatenation() -> None:
    from hazard_bag.definitions import DELIMITER, full_definition

    text = full_definition(FIELD_TYPE)
    share = Path(__import__("sys").prefix) / "share"
    root = (share / "sensor_msgs/msg/PointCloud2.msg").read_text()
    assert text.startswith(root)
    blocks = text[len(root):].split("\n" + DELIMITER)
    names = [b.split("\n", 1)[0] for b in blocks[1:]]
    # depth first, each dependency once, sorted per message (std::set order in rosbag2):
    # sensor_msgs/PointField < std_msgs/Header, then Header's own builtin_interfaces/Time
    assert names == ["MSG: sensor_msgs/PointField", "MSG: std_msgs/Header",
                     "MSG: builtin_interfaces/Time"]
    for block in blocks[1:]:
        head, body = block.split("\n", 1)
        pkg, name = head[len("MSG: "):].split("/")
        assert body == (share / pkg / "msg" / f"{name}.msg").read_text()


def test_type_hash_is_the_rosidl_one() -> None:
    from hazard_bag.definitions import type_hash

    share = Path(__import__("sys").prefix) / "share"
    data = json.loads((share / "nav_msgs/msg/Odometry.json").read_text())
    want = next(h["hash_string"] for h in data["type_hashes"]
                if h["type_name"] == "nav_msgs/msg/Odometry")
    assert type_hash("nav_msgs/msg/Odometry") == want
    assert want.startswith("RIHS01_") and len(want) == 7 + 64


def test_mcap_records_follow_the_ros2_profile(bag_dir: Path) -> None:
    with open(bag_dir / "run_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 180
        assert len(summary.chunk_indexes) > 1  # chunked, several chunks at 20 kB
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            FIELD_TYPE: "ros2msg", "rosgraph_msgs/msg/Clock": "ros2msg",
            "geometry_msgs/msg/Vector3Stamped": "ros2msg"}
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            profiles = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert profiles[0]["reliability"] == "reliable"
            assert set(profiles[0]) == {
                "history", "depth", "reliability", "durability", "deadline", "lifespan",
                "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "serialized_metadata" in meta["rosbag2"]
        assert meta["hazard_guidance"] == {"hazard_guidance.format": "1"}
        times = [(m.log_time, m.publish_time) for _, _, m in reader.iter_messages()]
        assert times[0] == (1_000_000_000, 999_000_000)


def test_metadata_yaml_is_rosbag2_version_9(bag_dir: Path) -> None:
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert info["message_count"] == 180
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert info["duration"]["nanoseconds"] == 59 * 1000 + 2
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {n: t["message_count"] for n, t in topics.items()} == {
        "/plant/field": 60, "/clock": 60, "/observer/l2_error": 60}
    field = topics["/plant/field"]["topic_metadata"]
    assert field["type"] == FIELD_TYPE and field["serialization_format"] == "cdr"
    assert field["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert field["offered_qos_profiles"][0]["depth"] == 100
    assert field["type_description_hash"].startswith("RIHS01_")
    assert info["files"][0]["message_count"] == 180


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_independent_decoder_reads_every_message(tmp_path: Path, compression: str) -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud2

    sent = _write_bag(tmp_path / "b", compression=compression)
    with open(tmp_path / "b" / "b_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        got: dict[str, list[Any]] = {}
        for _schema, channel, _m, decoded in reader.iter_decoded_messages():
            got.setdefault(channel.topic, []).append(decoded)
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in sent.items()}
    for dyn, raw in zip(got["/plant/field"], sent["/plant/field"], strict=True):
        want = deserialize_message(raw, PointCloud2)
        assert (dyn.height, dyn.width, dyn.point_step) == (want.height, want.width,
                                                           want.point_step)
        assert bytes(dyn.data) == bytes(want.data)
        assert [f.name for f in dyn.fields] == [f.name for f in want.fields]
    assert [m.vector.x for m in got["/observer/l2_error"]] == [1.0 / (k + 1) for k in range(60)]


def test_reader_round_trips_payloads_and_topics(tmp_path: Path) -> None:
    from hazard_bag.reader import open_bag

    sent = _write_bag(tmp_path / "b")
    bag = open_bag(tmp_path / "b")
    assert bag.damage is None and bag.recovered is None
    assert bag.message_count == 180 and bag.is_ours
    assert {t: i.count for t, i in bag.topics.items()} == {t: 60 for t in sent}
    got: dict[str, list[bytes]] = {}
    for m in bag.messages():
        got.setdefault(m.topic, []).append(m.data)
    assert got == sent
    # the bare .mcap file opens the same
    assert open_bag(bag.file).message_count == 180
    decoded = [msg for _, msg in bag.decoded(["/observer/l2_error"])]
    assert [d.vector.x for d in decoded] == [1.0 / (k + 1) for k in range(60)]


def test_finish_is_idempotent_and_the_directory_must_be_new(tmp_path: Path) -> None:
    from hazard_bag.errors import BagError
    from hazard_bag.writer import BagWriter

    w = BagWriter(tmp_path / "b")
    w.finish()
    w.finish()
    assert (tmp_path / "b" / "metadata.yaml").is_file()
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path / "b")
    with pytest.raises(BagError, match="compression 'gzip': allowed none, zstd, lz4"):
        BagWriter(tmp_path / "c", compression="gzip")


# ---------------------------------------------------------------------------------------------
# Bad input: each gives one BagError naming the file and the problem
# ---------------------------------------------------------------------------------------------


def test_missing_bag(tmp_path: Path) -> None:
    from hazard_bag.errors import BagNotFoundError
    from hazard_bag.reader import open_bag

    with pytest.raises(BagNotFoundError, match=str(tmp_path / "nope")):
        open_bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagNotFoundError, match="empty"):
        open_bag(tmp_path / "empty")


def test_not_an_mcap_file(tmp_path: Path) -> None:
    from hazard_bag.errors import BagCorruptError
    from hazard_bag.reader import open_bag

    f = tmp_path / "x.mcap"
    f.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(BagCorruptError, match=r"x\.mcap: not an MCAP file"):
        open_bag(f)


def test_truncated_file_recovers_the_messages_before_the_damage(bag_dir: Path,
                                                                tmp_path: Path) -> None:
    from hazard_bag.reader import open_bag

    src = bag_dir / "run_0.mcap"
    whole = [m.data for m in open_bag(src).messages()]
    cut = tmp_path / "cut.mcap"
    data = src.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    bag = open_bag(cut)
    assert bag.damage is not None and "truncated" in bag.damage
    assert bag.recovered is not None and 0 < bag.recovered < 180
    got = [m.data for m in bag.messages()]
    assert got == whole[: len(got)] and len(got) == bag.recovered
    assert bag.is_ours  # the project metadata comes first in the file


def test_corrupted_chunk_costs_only_its_own_messages(bag_dir: Path, tmp_path: Path) -> None:
    from hazard_bag.reader import open_bag

    src = bag_dir / "run_0.mcap"
    data = bytearray(src.read_bytes())
    with open(src, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes  # type: ignore[union-attr]
    victim = chunks[len(chunks) // 2]
    data[victim.chunk_start_offset + victim.chunk_length // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    bag = open_bag(bad)
    assert bag.damage is not None and "chunk skipped" in bag.damage and bag.bad_chunks == 1
    intact = list(open_bag(src).messages())  # log times are distinct: they place the chunk
    inside = [m for m in intact
              if victim.message_start_time <= m.log_time_ns <= victim.message_end_time]
    kept = [m for m in intact if m not in inside]
    assert len(inside) > 0 and len(kept) > len(intact) // 2
    assert bag.recovered == len(kept)
    assert [m.data for m in bag.messages()] == [m.data for m in kept]


def test_a_bag_of_another_profile_is_foreign(tmp_path: Path) -> None:
    from hazard_bag.errors import ForeignBagError
    from hazard_bag.reader import open_bag

    f = tmp_path / "other.mcap"
    with open(f, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros1", library="test")
        sid = w.register_schema("std_msgs/String", "ros1msg", b"string data")
        cid = w.register_channel("/chatter", "ros1", sid)
        w.add_message(cid, log_time=1, data=b"\x00", publish_time=1)
        w.finish()
    with pytest.raises(ForeignBagError, match=r"other\.mcap: MCAP profile 'ros1'"):
        open_bag(f)


def test_a_ros2_bag_of_another_project_reads_but_is_not_ours(tmp_path: Path) -> None:
    from hazard_bag.errors import ForeignBagError
    from hazard_bag.reader import open_bag

    _write_bag(tmp_path / "foreign", custom={})
    bag = open_bag(tmp_path / "foreign")
    assert bag.message_count == 180 and not bag.is_ours
    with pytest.raises(ForeignBagError, match="not a hazard-guidance bag"):
        bag.require_ours()


def test_unknown_schema_encoding_and_unknown_type(tmp_path: Path) -> None:
    from hazard_bag.errors import UnknownSchemaError
    from hazard_bag.reader import open_bag

    def one(name: str, schema: str, encoding: str) -> Path:
        f = tmp_path / f"{name}.mcap"
        buf = io.BytesIO()
        w = Writer(buf)
        w.start(profile="ros2", library="test")
        sid = w.register_schema(schema, encoding, b"int32 x")
        cid = w.register_channel("/x", "cdr", sid)
        w.add_message(cid, log_time=1, data=b"\x00\x01\x00\x00\x00\x00\x00\x00",
                      publish_time=1)
        w.finish()
        f.write_bytes(buf.getvalue())
        return f

    with pytest.raises(UnknownSchemaError, match=r"json\.mcap: topic /x: schema 'a/msg/B' has "
                       "encoding 'jsonschema'"):
        open_bag(one("json", "a/msg/B", "jsonschema"))
    bag = open_bag(one("alien", "alien_msgs/msg/Thing", "ros2msg"))
    with pytest.raises(UnknownSchemaError, match="alien_msgs/msg/Thing' is not installed"):
        list(bag.decoded())


def test_cli_errors_name_the_file(tmp_path: Path) -> None:
    from hazard_bag.cli import main

    (tmp_path / "x.mcap").write_bytes(b"garbage")
    assert main(["bag", "info", str(tmp_path / "x.mcap")]) == 1
    assert main(["bag", "info", str(tmp_path / "missing")]) == 1
    assert main(["bag", "play", str(tmp_path / "x.mcap"), "--rate", "0"]) == 2


def test_info_lists_topics_counts_and_rates(bag_dir: Path, capsys: pytest.CaptureFixture[str]
                                            ) -> None:
    from hazard_bag.cli import main

    assert main(["bag", "info", str(bag_dir)]) == 0
    out = capsys.readouterr().out
    assert "Messages:     180" in out
    row = next(line for line in out.splitlines() if line.startswith("/plant/field"))
    _name, typ, count, rate = row.split()
    assert (typ, int(count)) == (FIELD_TYPE, 60)
    assert float(rate) == pytest.approx(59 / 59e-6, rel=1e-3)  # 60 messages over 59 us


def test_damaged_bag_info_says_how_many_were_recovered(bag_dir: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    from hazard_bag.cli import main

    cut = tmp_path / "cut"
    shutil.copytree(bag_dir, cut)
    f = cut / "run_0.mcap"
    f.write_bytes(f.read_bytes()[:-5000])
    assert main(["bag", "info", str(cut)]) == 0
    assert "messages recovered" in capsys.readouterr().out
