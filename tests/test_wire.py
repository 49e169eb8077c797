"""Tests of hazard_msgs_py.wire: its bytes are those of serialize_message(codecs.encode_*(...)).

Fast-CDR leaves alignment padding uninitialized (serializing one message twice can differ
there), so a comparison skips the padding the wire encoder reports, after checking that it is
padding: zero in our bytes, a run shorter than the alignment, ending at an aligned offset.
Everything else must be equal byte for byte, and our bytes must deserialize to a message that
serializes to the same bytes again. No rclpy.init() is needed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from hazard_msgs_py import codecs, wire
from hazard_msgs_py.exceptions import CodecError, InvalidNameError

# rosidl_generator_py imports lark, which imports the deprecated sre_parse/sre_constants the
# first time a message type support is loaded; pyproject turns warnings into errors.
pytestmark = pytest.mark.filterwarnings(r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")

MAX_NS = 2**31 * codecs.NS_PER_S - 1
STAMPS: list[Any] = [0, 1, 999_999_999, 10**9, 10**9 + 1, 12_340_000_000, MAX_NS - 1, MAX_NS,
                     np.int64(5_000_000_000)]
FLOATS: list[Any] = [0.0, -0.0, 1.0, -1.5, 5e-324, -5e-324, 1.7976931348623157e308, 0.1,
                     np.float64(2.5), np.float32(0.3), 3]
FRAMES = ["", "m", "ma", "map", "odom", "s0/base_link", "carte_\u00e9", "f" * 301]
SENSORS = ["s", "s0", "abc", "sensor_12", "S" + "x" * 60]
RANDOM_CASES = 200


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261215)


def assert_same_bytes(data: bytes, msg: Any, padding: tuple[int, ...]) -> None:
    """``data`` equals serialize_message(msg) outside the padding, and round-trips."""
    assert type(data) is bytes  # Publisher.publish takes bytes, not bytearray
    ref = serialize_message(msg)
    assert len(data) == len(ref)
    assert data[:4] == b"\x00\x01\x00\x00"
    pad = set(padding)
    for run_start in (p for p in pad if p - 1 not in pad):
        end = run_start
        while end in pad:
            end += 1
        assert end - run_start < 8 and (end - 4) % 4 == 0, (run_start, end)
    assert all(data[p] == 0 for p in pad)
    diff = [i for i in range(len(ref)) if data[i] != ref[i] and i not in pad]
    assert not diff, f"bytes differ at {diff[:10]}: {data[diff[0]]} != {ref[diff[0]]}"
    again = serialize_message(deserialize_message(data, type(msg)))
    assert len(again) == len(ref)
    assert all(again[i] == ref[i] for i in range(len(ref)) if i not in pad)


def assert_same_error(ours: Callable[[], object], theirs: Callable[[], object]) -> None:
    """Both raise, the same exception type with the same text."""
    with pytest.raises(Exception) as got:
        ours()
    with pytest.raises(Exception) as want:
        theirs()
    assert type(got.value) is type(want.value)
    assert str(got.value) == str(want.value)


def random_float(rng: np.random.Generator) -> float:
    return float(rng.normal() * 10.0 ** rng.integers(-300, 300))


def random_stamp(rng: np.random.Generator) -> int:
    return int(rng.integers(0, MAX_NS, endpoint=True))


# ---------------------------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("frame", FRAMES)
def test_measurement_bytes_edge_cases(frame: str) -> None:
    w = wire.MeasurementWire(frame)
    for i, stamp in enumerate(STAMPS):
        for j, value in enumerate([*FLOATS, math.nan, -math.nan]):
            x, y = FLOATS[(i + j) % len(FLOATS)], -0.0
            assert_same_bytes(w.encode(x, y, value, stamp),
                              codecs.encode_measurement(x, y, value, stamp, frame), w.padding)


def test_measurement_bytes_random(rng: np.random.Generator) -> None:
    w = wire.MeasurementWire()
    for _ in range(RANDOM_CASES):
        x, y, v, s = random_float(rng), random_float(rng), random_float(rng), random_stamp(rng)
        if rng.random() < 0.2:
            v = math.nan
        assert_same_bytes(w.encode(x, y, v, s), codecs.encode_measurement(x, y, v, s),
                          w.padding)


@pytest.mark.parametrize(("x", "y", "value", "stamp"), [
    (math.nan, 0.0, 1.0, 0), (0.0, math.inf, 1.0, 0), ("a", 0.0, 1.0, 0), (None, 0.0, 1.0, 0),
    (0.0, 0.0, math.inf, 0), (0.0, 0.0, -math.inf, 0), (0.0, 0.0, "v", 0),
    (0.0, 0.0, 1.0, -1), (0.0, 0.0, 1.0, MAX_NS + 1), (0.0, 0.0, 1.0, 1.5),
    (0.0, 0.0, 1.0, True), (0.0, 0.0, 1.0, "3"), (math.nan, 0.0, math.inf, -1),
])
def test_measurement_rejects_as_codecs(x: Any, y: Any, value: Any, stamp: Any) -> None:
    w = wire.MeasurementWire()
    assert_same_error(lambda: w.encode(x, y, value, stamp),
                      lambda: codecs.encode_measurement(x, y, value, stamp))


@pytest.mark.parametrize("sensors", [1, 2, 16])
def test_readings_bytes_random(rng: np.random.Generator, sensors: int) -> None:
    w = wire.ReadingsWire(sensors)
    for _ in range(RANDOM_CASES // 4):
        pos = [[random_float(rng), random_float(rng)] for _ in range(sensors)]
        val = [math.nan if rng.random() < 0.2 else random_float(rng) for _ in range(sensors)]
        s = random_stamp(rng)
        assert_same_bytes(w.encode(pos, val, s), codecs.encode_readings(pos, val, s), w.padding)
    got = codecs.decode_readings(deserialize_message(w.encode(pos, val, s), PointCloud2))
    assert [(m.x, m.y) for m in got] == [tuple(p) for p in pos]


@pytest.mark.parametrize(("positions", "values", "stamp"), [
    ([[0.0, math.inf]], [1.0], 0), ([[0.0, 0.0]], [-math.inf], 0), ([[0.0, 0.0]], [1.0], -1),
    ([[0.0, 0.0], [1.0, 1.0]], [1.0], 0), ([[0.0, 0.0]], [1.0], 1.5),
])
def test_readings_reject_as_codecs(positions: Any, values: Any, stamp: Any) -> None:
    w = wire.ReadingsWire(len(positions))
    assert_same_error(lambda: w.encode(positions, values, stamp),
                      lambda: codecs.encode_readings(positions, values, stamp))


def test_readings_of_another_count_are_refused() -> None:
    with pytest.raises(CodecError, match="readings of 1 sensors, expected 2"):
        wire.ReadingsWire(2).encode([[0.0, 0.0]], [1.0], 0)
    with pytest.raises(CodecError, match="at least one sensor"):
        wire.ReadingsWire(0)


def test_measurement_round_trip() -> None:
    w = wire.MeasurementWire()
    got = codecs.decode_measurement(deserialize_message(w.encode(0.25, -0.0, math.nan,
                                                                 MAX_NS), PointCloud2))
    assert (got.stamp_ns, got.frame_id, got.x, got.y) == (MAX_NS, "map", 0.25, 0.0)
    assert math.copysign(1.0, got.y) < 0 and not got.has_reading
    assert codecs.decode_measurement(deserialize_message(w.encode(1.0, 2.0, 3.0, 7),
                                                         PointCloud2)).value == 3.0


# ---------------------------------------------------------------------------------------------
# Fields and variance
# ---------------------------------------------------------------------------------------------

GRIDS = [(1, 1), (1, 9), (9, 1), (2, 3), (22, 22), (7, 4), (60, 60)]


def grid(rng: np.random.Generator, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.cumsum(rng.uniform(0.01, 1.0, nx)) - 3.0
    y = np.cumsum(rng.uniform(0.01, 1.0, ny))
    return x, y


def random_values(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    v = rng.normal(size=shape) * 10.0 ** rng.integers(-300, 300, size=shape)
    flat = v.reshape(-1)
    for special in (math.nan, math.inf, -math.inf, -0.0):
        if rng.random() < 0.3:
            flat[rng.integers(flat.size)] = special
    return v


@pytest.mark.parametrize(("nx", "ny"), GRIDS)
@pytest.mark.parametrize("frame", ["map", "", "abcde", "g" * 99])
def test_field_bytes(rng: np.random.Generator, nx: int, ny: int, frame: str) -> None:
    x, y = grid(rng, nx, ny)
    w = wire.FieldWire(x, y, frame)
    for stamp in [*STAMPS, *(random_stamp(rng) for _ in range(10))]:
        v = random_values(rng, (nx, ny))
        assert_same_bytes(w.encode(v, stamp), codecs.encode_field(x, y, v, stamp, frame),
                          w.padding)
    v = np.zeros((nx, ny))  # dense again after a sparse step
    assert_same_bytes(w.encode(v, 0), codecs.encode_field(x, y, v, 0, frame), w.padding)
    lists = v.tolist()  # any array-like, as codecs takes it
    assert_same_bytes(w.encode(lists, 3), codecs.encode_field(x, y, lists, 3, frame), w.padding)


def test_field_values_are_not_kept(rng: np.random.Generator) -> None:
    """The returned bytes are a copy: a later encode does not change them."""
    x, y = grid(rng, 3, 2)
    w = wire.FieldWire(x, y)
    first = w.encode(np.ones((3, 2)), 5)
    w.encode(np.full((3, 2), 2.0), 6)
    assert_same_bytes(first, codecs.encode_field(x, y, np.ones((3, 2)), 5), w.padding)


@pytest.mark.parametrize(("x", "y", "frame"), [
    ([1.0, 0.0], [0.0], "map"), ([0.0, 1.0], [0.0, math.nan], "map"), ([], [0.0], "map"),
    ([[0.0, 1.0]], [0.0], "map"), ([0.0, 0.0], [0.0], "map"), ([0.0, 1.0], [0.0], 5),
])
def test_field_grid_rejects_as_codecs(x: Any, y: Any, frame: Any) -> None:
    values = np.zeros((np.size(x), np.size(y)))
    assert_same_error(lambda: wire.FieldWire(x, y, frame),
                      lambda: codecs.encode_field(x, y, values, 0, frame))
    assert_same_error(lambda: wire.VarianceWire(x, y, frame),
                      lambda: codecs.encode_variance(x, y, np.zeros((5, *values.shape)), 0,
                                                     frame))


@pytest.mark.parametrize(("values", "stamp"), [
    (np.zeros((2, 3)), 0), (np.zeros(6), 0), (np.zeros((3, 2)), -1), (np.zeros((3, 2)), 0.5),
    (np.zeros((2, 3)), -1), (np.zeros((3, 2, 1)), 0),
])
def test_field_rejects_as_codecs(values: Any, stamp: Any) -> None:
    x, y = [0.0, 1.0, 2.0], [0.0, 1.0]
    w = wire.FieldWire(x, y)
    assert_same_error(lambda: w.encode(values, stamp),
                      lambda: codecs.encode_field(x, y, values, stamp))


def test_field_round_trip(rng: np.random.Generator) -> None:
    x, y = grid(rng, 1, 5)
    v = random_values(rng, (1, 5))
    got = codecs.decode_field(deserialize_message(wire.FieldWire(x, y).encode(v, 42),
                                                  PointCloud2), shape=(1, 5))
    assert got.stamp_ns == 42 and got.frame_id == "map"
    assert got.x_nodes.tobytes() == x.tobytes() and got.y_nodes.tobytes() == y.tobytes()
    assert got.values.tobytes() == v.tobytes()  # bit for bit, NaN and -0.0 included


@pytest.mark.parametrize(("nx", "ny"), GRIDS[:-1])
def test_variance_bytes_and_round_trip(rng: np.random.Generator, nx: int, ny: int) -> None:
    x, y = grid(rng, nx, ny)
    w = wire.VarianceWire(x, y)
    for stamp in (0, MAX_NS, random_stamp(rng)):
        c = random_values(rng, (5, nx, ny))
        data = w.encode(c, stamp)
        assert_same_bytes(data, codecs.encode_variance(x, y, c, stamp), w.padding)
        field, local = codecs.decode_variance(deserialize_message(data, PointCloud2))
        assert field.stamp_ns == stamp and local.tobytes() == c.tobytes()
    assert_same_error(lambda: w.encode(np.zeros((4, nx, ny)), 0),
                      lambda: codecs.encode_variance(x, y, np.zeros((4, nx, ny)), 0))


# ---------------------------------------------------------------------------------------------
# Clock, commands, odometry, L2 error
# ---------------------------------------------------------------------------------------------


def test_clock_bytes_and_round_trip(rng: np.random.Generator) -> None:
    w = wire.ClockWire()
    for stamp in [*STAMPS, *(random_stamp(rng) for _ in range(RANDOM_CASES))]:
        data = w.encode(stamp)
        assert_same_bytes(data, codecs.encode_clock(stamp), w.padding)
        assert codecs.decode_clock(deserialize_message(data, Clock)) == stamp
    bads: list[Any] = [-1, MAX_NS + 1, 0.0, True, None]
    for bad in bads:
        assert_same_error(partial(w.encode, bad), partial(codecs.encode_clock, bad))


def cmd_vel(vx: float, vy: float, stamp: int, frame: str, wz: float) -> TwistStamped:
    msg = codecs.encode_cmd_vel(vx, vy, stamp, frame)
    msg.twist.angular.z = wz  # as the guidance sets it
    return msg


def test_cmd_vel_bytes(rng: np.random.Generator) -> None:
    w = wire.CmdVelWire()
    for frame in FRAMES:
        for stamp in STAMPS:
            for v in FLOATS:
                assert_same_bytes(w.encode(v, -v, stamp, frame, float(v)),
                                  cmd_vel(v, -v, stamp, frame, float(v)), w.padding(frame))
    for i in range(RANDOM_CASES):  # frames come and go (more than the cache keeps)
        frame = f"s{i % 40}/base_link"
        vx, vy, wz, s = random_float(rng), random_float(rng), random_float(rng), random_stamp(rng)
        assert_same_bytes(w.encode(vx, vy, s, frame, wz), cmd_vel(vx, vy, s, frame, wz),
                          w.padding(frame))
    assert_same_bytes(w.encode(1.0, 2.0, 3), cmd_vel(1.0, 2.0, 3, "map", 0.0), w.padding())


@pytest.mark.parametrize(("vx", "vy", "stamp", "frame"), [
    (math.nan, 0.0, 0, "map"), (0.0, math.inf, 0, "map"), (0.0, "a", 0, "map"),
    (0.0, 0.0, -1, "map"), (0.0, 0.0, MAX_NS + 1, "map"), (0.0, 0.0, 0, 5),
    (0.0, 0.0, 0, None), (math.nan, 0.0, -1, 5), (math.nan, 0.0, -1, "map"),
])
def test_cmd_vel_rejects_as_codecs(vx: Any, vy: Any, stamp: Any, frame: Any) -> None:
    w = wire.CmdVelWire()
    assert_same_error(lambda: w.encode(vx, vy, stamp, frame),
                      lambda: codecs.encode_cmd_vel(vx, vy, stamp, frame))
    with pytest.raises(CodecError, match="angular_z"):
        w.encode(0.0, 0.0, 0, "map", "z")  # type: ignore[arg-type]


def test_cmd_vel_round_trip() -> None:
    data = wire.CmdVelWire().encode(0.5, -0.0, 10**9, "s0/base_link", -0.25)
    msg = deserialize_message(data, TwistStamped)
    got = codecs.decode_cmd_vel(msg, expected_frame="s0/base_link")
    assert (got.stamp_ns, got.vx, got.vy, msg.twist.angular.z) == (10**9, 0.5, 0.0, -0.25)


@pytest.mark.parametrize("sensor", SENSORS)
def test_odom_bytes(rng: np.random.Generator, sensor: str) -> None:
    w = wire.OdomWire(sensor)
    for stamp in STAMPS:
        for v in FLOATS:
            assert_same_bytes(w.encode(v, -v, 2.0, v, stamp),
                              codecs.encode_odom(sensor, v, -v, 2.0, v, stamp), w.padding)
    for _ in range(RANDOM_CASES // 5):
        x, y, vx, vy = (random_float(rng) for _ in range(4))
        s = random_stamp(rng)
        assert_same_bytes(w.encode(x, y, vx, vy, s), codecs.encode_odom(sensor, x, y, vx, vy, s),
                          w.padding)


def test_odom_rejects_as_codecs() -> None:
    w = wire.OdomWire("s0")
    cases: list[tuple[Any, ...]] = [
        (math.nan, 0.0, 0.0, 0.0, 0), (0.0, 0.0, 0.0, math.inf, 0), (0.0, 0.0, 0.0, 0.0, -1),
        (math.nan, 0.0, 0.0, 0.0, -1), ("x", 0, 0, 0, 0)]
    for args in cases:
        assert_same_error(partial(w.encode, *args), partial(codecs.encode_odom, "s0", *args))
    names: list[Any] = ["0s", "a-b", "", 5]
    for bad in names:
        assert_same_error(partial(wire.OdomWire, bad),
                          partial(codecs.encode_odom, bad, 0.0, 0.0, 0.0, 0.0, 0))
    with pytest.raises(InvalidNameError):
        wire.OdomWire("a/b")


def test_odom_round_trip() -> None:
    data = wire.OdomWire("s_1").encode(0.5, 0.25, -1.0, -0.0, 3)
    got = codecs.decode_odom(deserialize_message(data, Odometry))
    assert (got.stamp_ns, got.sensor, got.x, got.y, got.vx, got.vy) == \
        (3, "s_1", 0.5, 0.25, -1.0, 0.0)


@pytest.mark.parametrize("frame", FRAMES)
def test_l2_bytes(rng: np.random.Generator, frame: str) -> None:
    w = wire.L2Wire(frame)
    norms: list[Any] = [0.0, -0.0, 5e-324, 1.0, 1e308, math.inf, math.nan, np.float64(2.0), 4]
    for stamp in STAMPS:
        for n in norms:
            assert_same_bytes(w.encode(stamp, n, 1.0, n), codecs.encode_l2(stamp, n, 1.0, n,
                                                                           frame), w.padding)
    for _ in range(RANDOM_CASES // 5):
        e, est, t = (abs(random_float(rng)) for _ in range(3))
        s = random_stamp(rng)
        assert_same_bytes(w.encode(s, e, est, t), codecs.encode_l2(s, e, est, t, frame),
                          w.padding)


def test_l2_rejects_as_codecs_and_round_trips() -> None:
    w = wire.L2Wire()
    cases: list[tuple[Any, ...]] = [(0, -1.0, 0.0, 0.0), (0, 0.0, -math.inf, 0.0),
                                    (0, 0.0, 0.0, "t"), (-1, 0.0, 0.0, 0.0), (-1, -1.0, 0.0, 0.0)]
    for args in cases:
        assert_same_error(partial(w.encode, *args), partial(codecs.encode_l2, *args))
    bad: Any = 3
    assert_same_error(partial(wire.L2Wire, bad), partial(codecs.encode_l2, 0, 0.0, 0.0, 0.0, bad))
    got = codecs.decode_l2(deserialize_message(w.encode(9, 0.5, math.inf, 0.0), Vector3Stamped))
    assert (got.stamp_ns, got.error, got.estimate_norm, got.truth_norm) == (9, 0.5, math.inf,
                                                                            0.0)
