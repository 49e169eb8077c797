"""Bags for the export and report tests (``test_bag_export_report.py``).

* :func:`record_paper_bags`: the paper study recorded through the node graph
  (``hazard run paper --record``), both policies, on an isolated ROS domain;
* :func:`write_synthetic_bag`: a small hazard bag written directly with
  :class:`hazard_bag.writer.BagWriter` and the contract's encoders, with known values: two
  sensors, a non-square 5 x 3 grid, a NaN ("no reading") measurement, events, so a round trip
  can be checked value by value and the field layout ([i, j] vs [j, i]) cannot hide;
* :func:`write_foreign_mcap`: a valid MCAP file that is not a hazard bag;
* :func:`truncated_copy`, :func:`read_csv`, :func:`png_size`: small file helpers;
* :func:`decode_topic`: a topic's messages decoded independently of ``hazard_bag.series``.
"""

from __future__ import annotations

import csv
import os
import shutil
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from conftest import PEAK_KB_SNIPPET, build_scenario
from graph_helpers import Launcher, hazard_executable, next_domain_id, ros_env

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def record_paper_bags(directory: Path, timeout: float = 150.0) -> dict[str, Path]:
    """Run ``hazard run paper --record <directory>/paper`` (both policies, lockstep) and
    return {policy: bag directory}."""
    launcher = Launcher(directory / "logs")
    domain = next_domain_id()
    try:
        proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--record",
                                         str(directory / "paper"), "--domain-id", str(domain)],
                              ros_env(domain))
        code = proc.wait(timeout)
        assert code == 0, f"hazard run --record exited {code}:\n{proc.stderr()[-3000:]}"
    finally:
        launcher.close()
    return {p: directory / f"paper_{p}" for p in ("binary", "ternary")}


def truncated_copy(src: Path, dst: Path, fraction: float) -> Path:
    """Copy file ``src`` to ``dst`` and cut it to ``fraction`` of its size."""
    shutil.copyfile(src, dst)
    os.truncate(dst, int(dst.stat().st_size * fraction))
    return dst


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of a CSV file."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the IHDR chunk; AssertionError if not a PNG."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_SIGNATURE, f"{path} is not a PNG (starts {head[:8]!r})"
    assert head[12:16] == b"IHDR", f"{path}: first chunk is {head[12:16]!r}, not IHDR"
    width, height = struct.unpack(">II", head[16:24])
    return width, height


def decode_topic(bag: Any, topic: str, decode: Callable[[Any], Any]) -> list[Any]:
    """Every message of ``topic`` in file order, deserialized by ``bag.decoded`` and decoded
    by ``decode`` (a hazard_msgs_py.codecs function)."""
    return [decode(msg) for _m, msg in bag.decoded([topic])]


# ---------------------------------------------------------------------------------------------
# A synthetic hazard bag
# ---------------------------------------------------------------------------------------------


@dataclass
class SyntheticRun:
    """What :func:`write_synthetic_bag` wrote: per stamp k (t = k dt) and sensor."""

    directory: Path
    dt: float
    t: list[float]
    sensors: list[str]
    x_nodes: np.ndarray
    y_nodes: np.ndarray
    fields: dict[str, np.ndarray]
    """topic -> (T, nx, ny) values indexed [k, ix, iy] (the encoder's layout)."""
    l2: np.ndarray
    """(T, 3): error, estimate_norm, truth_norm."""
    mass: dict[str, list[float]] = field(default_factory=dict)
    mode: dict[str, list[str]] = field(default_factory=dict)
    events: dict[str, list[tuple[float, str, float]]] = field(default_factory=dict)
    pose: dict[str, np.ndarray] = field(default_factory=dict)
    """sensor -> (T, 4): x, y, vx, vy."""
    cmd: dict[str, np.ndarray] = field(default_factory=dict)
    """sensor -> (T, 2): vx, vy."""
    reading: dict[str, np.ndarray] = field(default_factory=dict)
    """sensor -> (T,); NaN: no reading."""
    counts: dict[str, int] = field(default_factory=dict)
    """Messages written per topic."""


SYNTHETIC_STEPS = 6
SYNTHETIC_MODES = {"s0": ["sensitive", "sensitive", "averse", "averse", "averse", "inoperative"],
                   "s1": ["sensitive", "neutral", "neutral", "averse", "averse", "averse"]}


def write_synthetic_bag(directory: Path, rng: np.random.Generator,
                        policy: str = "binary", compression: str = "none",
                        chunk_size: int = 1 << 20, start_step: int = 0,
                        undecodable: Sequence[tuple[str, int]] = (),
                        log_time_jump_ns: int = 0) -> SyntheticRun:
    """A hazard bag of SYNTHETIC_STEPS stamps with random full-precision values; see module
    docstring. ``directory`` must not exist.

    ``start_step``: the stamps are k dt for k = start_step..start_step + SYNTHETIC_STEPS - 1
    (a recorder that joined late); ``undecodable``: (topic, step) pairs whose message is
    written cut to 6 bytes, so it does not deserialize; ``log_time_jump_ns``: added to the
    log time of the last step's messages (an absurd log time)."""
    from rclpy.serialization import serialize_message

    from hazard_bag.writer import PROJECT_KEY, BagWriter
    from hazard_msgs_py import codecs
    from hazard_msgs_py.names import MsgTypes, Topics

    scn = build_scenario({
        "mesh": {"nx": 4, "ny": 2},
        "time": {"t_end": 0.05, "dt": 0.01},
        "guidance": {"policy": policy, "m_max": 5.0, "m_thresh": 2.5, "eps": 1.0},
        "sensors": {"s0": {"edge": "interior", "position": [0.25, 0.5]},
                    "s1": {"edge": "interior", "position": [0.75, 0.5]}},
    })
    sensors = [s.name for s in scn.sensors]
    steps, dt_ns = SYNTHETIC_STEPS, codecs.ns_from_seconds(scn.time.dt)
    x_nodes, y_nodes = np.linspace(0.0, 1.0, 5), np.linspace(0.0, 1.0, 3)
    run = SyntheticRun(directory, scn.time.dt,
                       [(k + start_step) * dt_ns / 1e9 for k in range(steps)], sensors,
                       x_nodes, y_nodes,
                       fields={t: rng.normal(size=(steps, 5, 3)) for t in
                               (Topics.PLANT_FIELD, Topics.OBSERVER_ESTIMATE,
                                Topics.OBSERVER_ERROR)},
                       l2=rng.uniform(0.01, 2.0, size=(steps, 3)))
    for s in sensors:
        run.mass[s] = np.sort(rng.uniform(0.0, 5.0, size=steps)).tolist()
        run.mode[s] = SYNTHETIC_MODES[s]
        run.events[s] = []
        run.pose[s] = rng.uniform(0.0, 1.0, size=(steps, 4))
        run.cmd[s] = rng.uniform(-0.5, 0.5, size=(steps, 2))
        run.reading[s] = rng.normal(size=steps)
    run.reading["s0"][-1] = np.nan  # inoperative: no reading
    custom = {f"{PROJECT_KEY}.format": "1",
              f"{PROJECT_KEY}.scenario": yaml.safe_dump(scn.to_dict(), sort_keys=False),
              f"{PROJECT_KEY}.policy": policy}
    types = Topics.graph(sensors)
    cut = set(undecodable)
    with BagWriter(directory, compression=compression, chunk_size=chunk_size,
                   custom_data=custom) as bag:
        for topic, type_name in types.items():
            bag.add_topic(topic, type_name, [])

        def put(topic: str, msg: Any, k: int) -> None:
            data = serialize_message(msg)
            if (topic, k) in cut:
                data = data[:6]
            jump = log_time_jump_ns if k == steps - 1 else 0
            bag.write(topic, data, 1_700_000_000_000_000_000 + k * 1000 + jump)

        g = scn.guidance
        for k in range(steps):
            stamp = (k + start_step) * dt_ns
            put(Topics.CLOCK, codecs.encode_clock(stamp), k)
            for topic, values in run.fields.items():
                put(topic, codecs.encode_field(x_nodes, y_nodes, values[k], stamp), k)
            put(Topics.OBSERVER_L2_ERROR, codecs.encode_l2(stamp, *run.l2[k]), k)
            healths = []
            for s in sensors:
                mode = run.mode[s][k]
                events: tuple[tuple[float, str, float], ...] = ()
                if k and mode != run.mode[s][k - 1]:  # located inside the step (k-1, k]
                    ev = ((k + start_step - 1) * scn.time.dt
                          + float(rng.uniform(0, scn.time.dt)), mode,
                          run.mass[s][k - 1])
                    events = (ev,)
                    run.events[s].append(ev)
                healths.append(codecs.SensorHealth(s, mode, run.mass[s][k], g.m_thresh,
                                                   g.m_max, events))
                x, y, vx, vy = run.pose[s][k]
                put(Topics.odom(s), codecs.encode_odom(s, x, y, vx, vy, stamp), k)
                cvx, cvy = run.cmd[s][k]
                put(Topics.cmd_vel(s), codecs.encode_cmd_vel(cvx, cvy, stamp), k)
                put(Topics.measurement(s), codecs.encode_measurement(x, y, run.reading[s][k],
                                                                     stamp), k)
            put(Topics.DIAGNOSTICS, codecs.encode_diagnostics(healths, stamp), k)
        run.counts = bag.counts()
    assert set(run.counts) == set(types) and MsgTypes.FIELD in types.values()
    return run


def write_foreign_mcap(path: Path, profile: str = "ros2") -> Path:
    """A valid MCAP file with one ``std_msgs/msg/String`` message on /chatter and no hazard
    metadata (``profile`` 'ros2': a ROS 2 bag of another tool; anything else: not ROS 2)."""
    from mcap.writer import Writer
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile=profile, library="test")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        channel = writer.register_channel("/chatter", "cdr", schema)
        writer.add_message(channel, log_time=1, publish_time=1,
                           data=serialize_message(String(data="hello")))
        writer.finish()  # type: ignore[no-untyped-call]
    return path


# ---------------------------------------------------------------------------------------------
# Hand-made MCAP files: compression bombs, damaged bytes
# ---------------------------------------------------------------------------------------------

MCAP_MAGIC = b"\x89MCAP0\r\n"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


def mcap_record(opcode: int, body: bytes) -> bytes:
    """One MCAP record: opcode, u64 length, body."""
    return struct.pack("<BQ", opcode, len(body)) + body


def _s(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def message_record(channel: int, log_time: int, data: bytes, sequence: int = 0) -> bytes:
    return mcap_record(0x05, struct.pack("<HIQQ", channel, sequence, log_time, log_time)
                       + data)


def chunk_record(records: bytes, compression: str = "", declared: int | None = None,
                 payload: bytes | None = None, start: int = 0, end: int = 0) -> bytes:
    """A Chunk record holding ``records`` (CRC of them), compressed with ``compression``;
    ``payload`` replaces the compressed bytes and ``declared`` the declared uncompressed size
    (for bombs)."""
    import zlib

    if payload is None:
        if compression == "zstd":
            import zstandard

            payload = zstandard.ZstdCompressor().compress(records)
        elif compression == "lz4":
            import lz4.frame

            payload = lz4.frame.compress(records)
        else:
            payload = records
    size = len(records) if declared is None else declared
    body = (struct.pack("<QQQI", start, end, size, zlib.crc32(records)) + _s(compression)
            + struct.pack("<Q", len(payload)) + payload)
    return mcap_record(0x06, body)


def clock_cdr(stamp_ns: int) -> bytes:
    """A CDR rosgraph_msgs/msg/Clock (little endian)."""
    return b"\x00\x01\x00\x00" + struct.pack("<iI", stamp_ns // 1_000_000_000,
                                             stamp_ns % 1_000_000_000)


def raw_clock_bag(path: Path, chunks: Sequence[bytes]) -> Path:
    """A ROS 2 MCAP file with the Clock schema and a /clock channel in the data section,
    then ``chunks`` (records), DataEnd, Footer without a summary."""
    from hazard_bag.definitions import full_definition

    schema = mcap_record(0x03, struct.pack("<H", 1) + _s(CLOCK_TYPE) + _s("ros2msg")
                         + struct.pack("<I", len(full_definition(CLOCK_TYPE)))
                         + full_definition(CLOCK_TYPE).encode())
    channel = mcap_record(0x04, struct.pack("<HH", 1, 1) + _s("/clock") + _s("cdr")
                          + struct.pack("<I", 0))
    data = (MCAP_MAGIC + mcap_record(0x01, _s("ros2") + _s("test")) + schema + channel
            + b"".join(chunks) + mcap_record(0x0F, struct.pack("<I", 0))
            + mcap_record(0x02, struct.pack("<QQI", 0, 0, 0)) + MCAP_MAGIC)
    path.write_bytes(data)
    return path


def zstd_rle_frame(size: int, content_size: bool = True) -> bytes:
    """A zstd frame that decompresses to ``size`` zero bytes, made of RLE blocks (4 bytes per
    128 KiB: a 2.2 GB frame is 67 kB), built by hand in no time; ``content_size``: whether
    the frame header declares the size."""
    block = 1 << 17
    head = struct.pack("<I", 0xFD2FB528)
    if content_size:
        head += bytes([0xC0, 17 - 10 << 3]) + struct.pack("<Q", size)  # FCS 8 bytes, window
    else:
        head += bytes([0x00, 17 - 10 << 3])
    out = [head]
    left = size
    while left > 0:
        n = min(block, left)
        left -= n
        last = 1 if left == 0 else 0
        out.append((last | (1 << 1) | (n << 3)).to_bytes(3, "little") + b"\x00")
    return b"".join(out)


def bomb_bag(path: Path, compression: str, declared: int, actual: int) -> tuple[Path, list[int]]:
    """A ROS 2 bag: a good chunk (/clock at 1 s), a bomb chunk that declares ``declared``
    uncompressed bytes and decompresses to ``actual`` zero bytes, a good chunk (/clock at
    2 s). Returns the file and the stamps (ns) of the good messages."""
    if compression == "zstd":
        payload = zstd_rle_frame(actual)
    else:
        import lz4.frame

        payload = lz4.frame.compress(bytes(actual))
    good = [chunk_record(message_record(1, s, clock_cdr(s)), "zstd", start=s, end=s)
            for s in (1_000_000_000, 2_000_000_000)]
    bomb = chunk_record(b"", compression, declared=declared, payload=payload)
    return raw_clock_bag(path, [good[0], bomb, good[1]]), [1_000_000_000, 2_000_000_000]


def flip(path: Path, offset: int, mask: int = 0x01) -> Path:
    """XOR the byte at ``offset`` of file ``path`` with ``mask`` (in place)."""
    with open(path, "r+b") as fh:
        fh.seek(offset)
        b = fh.read(1)
        fh.seek(offset)
        fh.write(bytes([b[0] ^ mask]))
    return path


def peak_rss_of(args: Sequence[str], env: dict[str, str] | None = None,
                timeout: float = 120.0) -> tuple[int, str, int]:
    """Run ``hazard_bag.cli.main(args)`` in a fresh interpreter; (exit code, stderr, peak
    RSS in bytes of that process, from getrusage)."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from hazard_bag.cli import main\n"
            "try:\n"
            "    rc = main(sys.argv[1:])\n"
            "finally:\n"
            f"    kb = {PEAK_KB_SNIPPET}\n"
            "    sys.stdout.write(f'\\nPEAK_RSS_KB={kb}\\n')\n"
            "sys.exit(rc)\n")
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          timeout=timeout, env=env)
    kb = next(int(line.split("=")[1]) for line in proc.stdout.splitlines()
              if line.startswith("PEAK_RSS_KB="))
    return proc.returncode, proc.stderr, kb * 1024
