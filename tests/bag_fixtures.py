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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from conftest import build_scenario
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
                        policy: str = "binary") -> SyntheticRun:
    """A hazard bag of SYNTHETIC_STEPS stamps with random full-precision values; see module
    docstring. ``directory`` must not exist."""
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
    run = SyntheticRun(directory, scn.time.dt, [k * dt_ns / 1e9 for k in range(steps)], sensors,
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
    with BagWriter(directory, custom_data=custom) as bag:
        for topic, type_name in types.items():
            bag.add_topic(topic, type_name, [])

        def put(topic: str, msg: Any, k: int) -> None:
            bag.write(topic, serialize_message(msg), 1_700_000_000_000_000_000 + k * 1000)

        g = scn.guidance
        for k in range(steps):
            stamp = k * dt_ns
            put(Topics.CLOCK, codecs.encode_clock(stamp), k)
            for topic, values in run.fields.items():
                put(topic, codecs.encode_field(x_nodes, y_nodes, values[k], stamp), k)
            put(Topics.OBSERVER_L2_ERROR, codecs.encode_l2(stamp, *run.l2[k]), k)
            healths = []
            for s in sensors:
                mode = run.mode[s][k]
                events: tuple[tuple[float, str, float], ...] = ()
                if k and mode != run.mode[s][k - 1]:  # located inside the step (k-1, k]
                    ev = ((k - 1) * scn.time.dt + float(rng.uniform(0, scn.time.dt)), mode,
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
