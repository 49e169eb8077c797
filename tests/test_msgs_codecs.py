"""Tests of hazard_msgs_py: names, QoS profiles and codecs, without rclpy.init().

Run: /tmp/probe/bin/python -m pytest -q tests/test_msgs_codecs.py -p no:cacheprovider \
     -o pythonpath=src/hazard_msgs_py
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

from hazard_msgs_py import codecs, exceptions, names

# rosidl_generator_py imports lark, which imports the deprecated sre_parse/sre_constants the
# first time a message type support is loaded (serialize/deserialize); pyproject turns
# warnings into errors.
pytestmark = pytest.mark.filterwarnings(r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")

PKG_DIR = Path(__file__).resolve().parents[1] / "src" / "hazard_msgs_py"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


def _grid(nx: int, ny: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.sort(rng.uniform(0.0, 1.0, nx))
    y = np.sort(rng.uniform(0.0, 1.0, ny))
    # Full-range doubles (incl. subnormals, negative zero) via random bit patterns, then
    # finite ones only, so "bitwise" means every bit.
    bits = rng.integers(0, 2**64, size=(nx, ny), dtype=np.uint64, endpoint=False)
    values = bits.view(np.float64).copy()
    values[~np.isfinite(values)] = -0.0
    return x, y, values


def _roundtrip_wire(msg: object) -> object:
    """Serialize to CDR and back, as a subscriber would receive it (no rclpy.init needed)."""
    return deserialize_message(serialize_message(msg), type(msg))


# ---------------------------------------------------------------------------------------------
# names
# ---------------------------------------------------------------------------------------------


def test_topic_and_frame_names() -> None:
    assert names.Topics.cmd_vel("s1") == "/s1/cmd_vel"
    assert names.Topics.odom("uav_2") == "/uav_2/odom"
    assert names.Topics.measurement("S") == "/S/measurement"
    assert names.Frames.base_link("s1") == "s1/base_link"
    assert names.Frames.MAP == "map"
    assert names.Topics.CLOCK == "/clock"
    assert names.Topics.PLANT_FIELD == "/plant/field"
    assert names.Topics.OBSERVER_ESTIMATE == "/observer/estimate"
    assert names.Topics.OBSERVER_ERROR == "/observer/error"
    assert names.Topics.OBSERVER_L2_ERROR == "/observer/l2_error"
    assert names.Topics.DIAGNOSTICS == "/diagnostics"


def test_generated_topic_names_pass_rclpy_validation() -> None:
    from rclpy.validate_full_topic_name import validate_full_topic_name

    for sensor in ("s1", "uav_2", "A"):
        for topic in (
            names.Topics.cmd_vel(sensor),
            names.Topics.odom(sensor),
            names.Topics.measurement(sensor),
        ):
            assert validate_full_topic_name(topic) is True
    for topic in (
        names.Topics.CLOCK,
        names.Topics.PLANT_FIELD,
        names.Topics.OBSERVER_ESTIMATE,
        names.Topics.OBSERVER_ERROR,
        names.Topics.OBSERVER_L2_ERROR,
        names.Topics.DIAGNOSTICS,
    ):
        assert validate_full_topic_name(topic) is True


@pytest.mark.parametrize("bad", ["", "1s", "_s", "s-1", "s/1", "s 1", "s1\n", "é", "/s1"])
@pytest.mark.parametrize(
    "build",
    [names.Topics.cmd_vel, names.Topics.odom, names.Topics.measurement, names.Frames.base_link],
)
def test_invalid_sensor_names_raise_value_error_naming_value_and_rule(build, bad: str) -> None:
    with pytest.raises(ValueError, match=r"\[A-Za-z\]\[A-Za-z0-9_\]\*") as info:
        build(bad)
    assert repr(bad) in str(info.value)
    assert isinstance(info.value, exceptions.InvalidNameError)
    assert isinstance(info.value, exceptions.HazardMsgsError)


def test_sensor_name_must_be_str() -> None:
    with pytest.raises(exceptions.InvalidNameError, match="must be a str"):
        names.validate_sensor_name(3)  # type: ignore[arg-type]


def test_exception_hierarchy() -> None:
    assert issubclass(codecs.CodecError, exceptions.HazardMsgsError)
    assert issubclass(codecs.CodecError, ValueError)
    assert issubclass(exceptions.InvalidNameError, exceptions.HazardMsgsError)


# ---------------------------------------------------------------------------------------------
# imports and QoS
# ---------------------------------------------------------------------------------------------


def _run_python(code: str) -> str:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PKG_DIR), *sys.path]))
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_importing_package_names_codecs_does_not_import_rclpy() -> None:
    out = _run_python(
        """
        import sys
        import hazard_msgs_py, hazard_msgs_py.names, hazard_msgs_py.codecs
        hazard_msgs_py.codecs.encode_field([0.0, 1.0], [0.0], [[1.0], [2.0]], 5)
        print(sorted(m for m in sys.modules if m == "rclpy" or m.startswith("rclpy.")))
        """
    )
    assert out == "[]"


def test_importing_qos_does_not_init_rclpy() -> None:
    out = _run_python(
        """
        import hazard_msgs_py.qos
        import rclpy
        from rclpy.utilities import get_default_context
        print(rclpy.ok(), get_default_context().ok())
        """
    )
    assert out == "False False"


def test_qos_profiles() -> None:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    from hazard_msgs_py import qos

    assert qos.LOCKSTEP.reliability == ReliabilityPolicy.RELIABLE
    assert qos.LOCKSTEP.history == HistoryPolicy.KEEP_LAST
    assert qos.LOCKSTEP.depth == 1000
    assert qos.FIELDS.depth == 100
    assert qos.LOCKSTEP.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.DIAGNOSTICS.reliability == ReliabilityPolicy.RELIABLE
    assert qos.DIAGNOSTICS.depth == 5000
    assert qos.DIAGNOSTICS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.CLOCK.durability == DurabilityPolicy.VOLATILE


def test_clock_qos_matches_rclpy_time_source_subscription() -> None:
    """The /clock publisher must be compatible with what rclpy's TimeSource subscribes with."""
    import inspect

    from rclpy import time_source
    from rclpy.qos import QoSCompatibility, QoSProfile, ReliabilityPolicy, qos_check_compatible

    from hazard_msgs_py import qos

    # The profile TimeSource uses (checked in its source, so a change in rclpy shows up here).
    source = inspect.getsource(time_source.TimeSource._subscribe_to_clock_topic)
    assert "QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)" in source
    time_source_sub = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    compat, reason = qos_check_compatible(qos.CLOCK, time_source_sub)
    assert compat != QoSCompatibility.ERROR, reason
    compat, reason = qos_check_compatible(qos.CLOCK, qos.CLOCK)
    assert compat == QoSCompatibility.OK, reason
    compat, reason = qos_check_compatible(qos.LOCKSTEP, qos.LOCKSTEP)
    assert compat == QoSCompatibility.OK, reason


# ---------------------------------------------------------------------------------------------
# time
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 10 * 10**9, 2**31 * 10**9 - 1])
def test_stamp_ns_round_trip(ns: int) -> None:
    stamp = codecs.stamp_from_ns(ns)
    assert stamp.sec * 10**9 + stamp.nanosec == ns
    assert codecs.ns_from_stamp(stamp) == ns
    assert codecs.ns_from_stamp(_roundtrip_wire(stamp)) == ns


def test_ns_from_seconds() -> None:
    assert codecs.ns_from_seconds(10.0) == 10_000_000_000
    assert codecs.stamp_from_ns(codecs.ns_from_seconds(10.0)) == Time(sec=10, nanosec=0)
    for k in range(1001):
        assert codecs.ns_from_seconds(0.01 * k) == k * 10_000_000, k
    assert codecs.ns_from_seconds(1.4e-9) == 1
    assert codecs.ns_from_seconds(1.6e-9) == 2
    assert codecs.seconds_from_ns(1_500_000_000) == 1.5


@pytest.mark.parametrize("bad", [-1, 2**31 * 10**9, 1.5, True])
def test_stamp_from_ns_rejects(bad: object) -> None:
    with pytest.raises(codecs.CodecError, match="stamp_ns"):
        codecs.stamp_from_ns(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [math.nan, math.inf, "x"])
def test_ns_from_seconds_rejects(bad: object) -> None:
    with pytest.raises(codecs.CodecError, match="time"):
        codecs.ns_from_seconds(bad)  # type: ignore[arg-type]


def test_ns_from_stamp_rejects_bad_nanosec() -> None:
    with pytest.raises(codecs.CodecError, match="nanosec"):
        codecs.ns_from_stamp(Time(sec=1, nanosec=1_000_000_000))


# ---------------------------------------------------------------------------------------------
# fields
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("nx", "ny"), [(5, 7), (7, 5), (101, 101), (1, 1)])
def test_field_bitwise_round_trip(nx: int, ny: int, rng: np.random.Generator) -> None:
    x, y, values = _grid(nx, ny, rng)
    msg = codecs.encode_field(x, y, values, 1_230_000_001, frame_id="map")
    for received in (msg, _roundtrip_wire(msg)):
        field = codecs.decode_field(received)
        assert field.stamp_ns == 1_230_000_001
        assert field.frame_id == "map"
        assert field.values.shape == (nx, ny)
        assert field.values.tobytes() == values.tobytes()
        assert field.x_nodes.tobytes() == x.tobytes()
        assert field.y_nodes.tobytes() == y.tobytes()
        assert not field.values.flags.writeable


def test_field_geometry_and_layout(rng: np.random.Generator) -> None:
    nx, ny = 5, 7
    x, y, _ = _grid(nx, ny, rng)
    values = rng.standard_normal((nx, ny))
    msg = codecs.encode_field(x, y, values, 42)
    assert (msg.height, msg.width) == (ny, nx)
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ("x", 0, PointField.FLOAT64, 1),
        ("y", 8, PointField.FLOAT64, 1),
        ("z", 16, PointField.FLOAT64, 1),
        ("value", 24, PointField.FLOAT64, 1),
    ]
    assert PointField.FLOAT64 == 8
    assert (msg.point_step, msg.row_step) == (32, 32 * nx)
    assert msg.is_bigendian is False
    assert msg.is_dense is True
    assert msg.header.frame_id == "map"
    assert len(msg.data) == 32 * nx * ny
    raw = bytes(msg.data)
    for r in range(ny):
        for c in range(nx):
            px, py, pz, pv = struct.unpack_from("<4d", raw, r * msg.row_step + c * msg.point_step)
            assert (px, py, pz, pv) == (x[c], y[r], 0.0, values[c, r]), (r, c)


def test_field_with_nan_is_not_dense(rng: np.random.Generator) -> None:
    x, y, values = _grid(3, 4, rng)
    values[1, 2] = math.nan
    msg = codecs.encode_field(x, y, values, 0)
    assert msg.is_dense is False
    decoded = codecs.decode_field(msg).values
    assert np.isnan(decoded[1, 2])
    assert np.array_equal(decoded, values, equal_nan=True)


def test_field_decode_accepts_padding_and_big_endian(rng: np.random.Generator) -> None:
    nx, ny = 4, 3
    x, y, values = _grid(nx, ny, rng)
    point_step, row_step = 48, 48 * nx + 16
    data = bytearray(row_step * ny)
    for r in range(ny):
        for c in range(nx):
            # value first, then x, y, z; big-endian
            struct.pack_into(
                ">4d", data, r * row_step + c * point_step, values[c, r], x[c], y[r], 0
            )
    msg = PointCloud2(height=ny, width=nx, point_step=point_step, row_step=row_step)
    msg.is_bigendian = True
    msg.fields = [
        PointField(name=n, offset=o, datatype=PointField.FLOAT64, count=1)
        for n, o in (("value", 0), ("x", 8), ("y", 16), ("z", 24))
    ] + [PointField(name="rgb", offset=32, datatype=PointField.FLOAT32, count=1)]
    msg.data = bytes(data)
    field = codecs.decode_field(msg)
    assert field.values.tobytes() == values.tobytes()
    assert field.x_nodes.tobytes() == x.tobytes()
    assert field.y_nodes.tobytes() == y.tobytes()


def _field_msg() -> PointCloud2:
    return codecs.encode_field([0.0, 0.5, 1.0], [0.0, 1.0], np.arange(6.0).reshape(3, 2), 7)


def test_decode_field_rejects_wrong_datatype() -> None:
    msg = _field_msg()
    msg.fields[3].datatype = PointField.FLOAT32
    with pytest.raises(
        codecs.CodecError, match=r"field 'value' has datatype 7, expected FLOAT64 \(8\)"
    ):
        codecs.decode_field(msg)


def test_decode_field_rejects_missing_field() -> None:
    msg = _field_msg()
    msg.fields = msg.fields[:3]
    with pytest.raises(codecs.CodecError, match=r"lacks field.*'value'"):
        codecs.decode_field(msg)


@pytest.mark.parametrize(
    ("attr", "value", "pattern"),
    [
        ("width", 4, "row_step 96 is less than width \\* point_step = 4 \\* 32"),
        ("height", 3, "data has 192 bytes, expected height \\* row_step = 3 \\* 96 = 288"),
        ("row_step", 128, "data has 192 bytes, expected height \\* row_step = 2 \\* 128"),
        ("row_step", 64, "row_step 64 is less than width"),
        ("point_step", 16, "does not fit in point_step 16"),
        ("height", 0, "empty"),
    ],
)
def test_decode_field_rejects_inconsistent_sizes(attr: str, value: int, pattern: str) -> None:
    msg = _field_msg()
    setattr(msg, attr, value)
    with pytest.raises(codecs.CodecError, match=pattern):
        codecs.decode_field(msg)


def test_decode_field_rejects_truncated_data() -> None:
    msg = _field_msg()
    msg.data = msg.data[:-8]
    with pytest.raises(codecs.CodecError, match="data has 184 bytes, expected"):
        codecs.decode_field(msg)


@pytest.mark.parametrize(("offset", "axis"), [(0, "x varies along a column"), (8, "y varies")])
def test_decode_field_rejects_non_tensor_grid(offset: int, axis: str) -> None:
    msg = _field_msg()
    raw = bytearray(msg.data)
    # point at row 1, column 2: nudge its x (offset 0) or y (offset 8)
    at = 1 * msg.row_step + 2 * msg.point_step + offset
    (old,) = struct.unpack_from("<d", raw, at)
    struct.pack_into("<d", raw, at, old + 0.25)
    msg.data = bytes(raw)
    with pytest.raises(codecs.CodecError, match=f"not a tensor grid: {axis}"):
        codecs.decode_field(msg)


def test_decode_field_rejects_decreasing_nodes() -> None:
    x = np.array([0.0, 0.5, 1.0])
    msg = codecs.encode_field(x, [0.0, 1.0], np.zeros((3, 2)), 0)
    raw = bytearray(msg.data)
    for r in range(2):  # swap x of columns 0 and 2 in both rows: still a tensor grid
        struct.pack_into("<d", raw, r * msg.row_step, 1.0)
        struct.pack_into("<d", raw, r * msg.row_step + 2 * msg.point_step, 0.0)
    msg.data = bytes(raw)
    with pytest.raises(codecs.CodecError, match="not strictly increasing"):
        codecs.decode_field(msg)


@pytest.mark.parametrize(
    ("x", "y", "values", "pattern"),
    [
        ([0.0, 1.0], [0.0, 1.0, 2.0], np.zeros((3, 2)), r"shape \(3, 2\), expected \(nx, ny\)"),
        ([1.0, 0.0], [0.0], np.zeros((2, 1)), "x_nodes must be strictly increasing"),
        ([0.0, 1.0], [0.0, math.nan], np.zeros((2, 2)), "y_nodes must be finite"),
        ([], [0.0], np.zeros((0, 1)), "x_nodes must be a non-empty 1-D array"),
    ],
)
def test_encode_field_rejects(
    x: list[float], y: list[float], values: np.ndarray, pattern: str
) -> None:
    with pytest.raises(codecs.CodecError, match=pattern):
        codecs.encode_field(x, y, values, 0)


# ---------------------------------------------------------------------------------------------
# measurements
# ---------------------------------------------------------------------------------------------


def test_measurement_round_trip() -> None:
    msg = codecs.encode_measurement(0.25, 0.75, 3.5e-3, 20_000_000)
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 1, 32, 32)
    assert msg.is_dense is True
    for received in (msg, _roundtrip_wire(msg)):
        m = codecs.decode_measurement(received)
        assert m == codecs.Measurement(20_000_000, "map", 0.25, 0.75, 3.5e-3)
        assert m.has_reading


def test_nan_measurement_round_trip_is_not_dense() -> None:
    msg = codecs.encode_measurement(0.1, 0.2, math.nan, 5)
    assert msg.is_dense is False
    m = codecs.decode_measurement(_roundtrip_wire(msg))
    assert math.isnan(m.value)
    assert not m.has_reading
    assert (m.x, m.y, m.stamp_ns) == (0.1, 0.2, 5)


def test_measurement_rejects() -> None:
    with pytest.raises(codecs.CodecError, match="finite or NaN"):
        codecs.encode_measurement(0.1, 0.2, math.inf, 5)
    with pytest.raises(codecs.CodecError, match="measurement x must be finite"):
        codecs.encode_measurement(math.nan, 0.2, 1.0, 5)
    with pytest.raises(codecs.CodecError, match="must hold one point, got height 2 x width 3"):
        codecs.decode_measurement(_field_msg())


# ---------------------------------------------------------------------------------------------
# commands, odometry, clock, L2
# ---------------------------------------------------------------------------------------------


def test_cmd_vel_round_trip() -> None:
    msg = codecs.encode_cmd_vel(-0.5, 0.125, 30_000_000)
    assert isinstance(msg, TwistStamped)
    assert (msg.twist.linear.x, msg.twist.linear.y, msg.header.frame_id) == (-0.5, 0.125, "map")
    got = codecs.decode_cmd_vel(_roundtrip_wire(msg))
    assert got == codecs.Command(stamp_ns=30_000_000, vx=-0.5, vy=0.125)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_cmd_vel_rejects_non_finite(bad: float) -> None:
    with pytest.raises(codecs.CodecError, match="vx must be finite"):
        codecs.encode_cmd_vel(bad, 0.0, 0)
    msg = codecs.encode_cmd_vel(0.0, 0.0, 0)
    msg.twist.linear.y = bad
    with pytest.raises(codecs.CodecError, match=r"linear\.y must be finite"):
        codecs.decode_cmd_vel(msg)


def test_cmd_vel_rejects_other_frame() -> None:
    msg = codecs.encode_cmd_vel(1.0, 0.0, 0, frame_id="s1/base_link")
    with pytest.raises(codecs.CodecError, match="frame_id is 's1/base_link', expected 'map'"):
        codecs.decode_cmd_vel(msg)
    assert codecs.decode_cmd_vel(msg, expected_frame=None).vx == 1.0


def test_odom_round_trip() -> None:
    msg = codecs.encode_odom("s2", 0.3, 0.4, 1.5, -2.0, 99)
    assert isinstance(msg, Odometry)
    assert (msg.header.frame_id, msg.child_frame_id) == ("map", "s2/base_link")
    q = msg.pose.pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    assert msg.pose.pose.position.z == 0.0
    got = codecs.decode_odom(_roundtrip_wire(msg))
    assert got == codecs.VehicleState(stamp_ns=99, sensor="s2", x=0.3, y=0.4, vx=1.5, vy=-2.0)


def test_odom_rejects() -> None:
    with pytest.raises(exceptions.InvalidNameError):
        codecs.encode_odom("2s", 0.0, 0.0, 0.0, 0.0, 0)
    msg = codecs.encode_odom("s2", 0.3, 0.4, 1.5, -2.0, 99)
    msg.pose.pose.orientation.z = 0.5
    with pytest.raises(codecs.CodecError, match="not the identity"):
        codecs.decode_odom(msg)
    msg = codecs.encode_odom("s2", 0.3, 0.4, 1.5, -2.0, 99)
    msg.child_frame_id = "s2/odom"
    with pytest.raises(codecs.CodecError, match="child_frame_id"):
        codecs.decode_odom(msg)


def test_clock_round_trip() -> None:
    msg = codecs.encode_clock(12_340_000_000)
    assert (msg.clock.sec, msg.clock.nanosec) == (12, 340_000_000)
    assert codecs.decode_clock(_roundtrip_wire(msg)) == 12_340_000_000


def test_l2_round_trip() -> None:
    msg = codecs.encode_l2(10, 0.125, 2.5, 2.25)
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.125, 2.5, 2.25)
    assert codecs.decode_l2(_roundtrip_wire(msg)) == codecs.L2Error(10, 0.125, 2.5, 2.25)
    assert math.isinf(codecs.decode_l2(codecs.encode_l2(10, math.inf, 1.0, 1.0)).error)
    with pytest.raises(codecs.CodecError, match="must not be negative"):
        codecs.encode_l2(10, -1.0, 1.0, 1.0)


# ---------------------------------------------------------------------------------------------
# diagnostics
# ---------------------------------------------------------------------------------------------

_HEALTHS = [
    codecs.SensorHealth("s1", names.Modes.SENSITIVE, 0.1, 2.0, 5.0),
    codecs.SensorHealth("s2", names.Modes.NEUTRAL, 2.0000000000000004, 2.0, 5.0),
    codecs.SensorHealth("s3", names.Modes.AVERSE, 3.61, 2.0, 5.0),
    codecs.SensorHealth("s4", names.Modes.INOPERATIVE, 5.3, 2.0, 5.0),
]


def test_diagnostics_levels_for_all_modes() -> None:
    msg = codecs.encode_diagnostics(_HEALTHS, 77)
    levels = {s.hardware_id: s.level for s in msg.status}
    assert levels == {
        "s1": DiagnosticStatus.OK,
        "s2": DiagnosticStatus.WARN,
        "s3": DiagnosticStatus.ERROR,
        "s4": DiagnosticStatus.STALE,
    }
    assert isinstance(DiagnosticStatus.OK, bytes)
    assert [s.name for s in msg.status] == [f"hazard_guidance/s{i}" for i in range(1, 5)]
    assert msg.status[2].message == "averse: mass 3.61 of 5 (28% life left)"
    assert msg.status[3].message == "inoperative: mass 5.3 of 5 (0% life left)"
    values = {kv.key: kv.value for kv in msg.status[2].values}
    assert values == {
        "mass": "3.61",
        "m_thresh": "2.0",
        "m_max": "5.0",
        "mode": "averse",
        "life_left": repr(1.0 - 3.61 / 5.0),
    }


def test_diagnostics_round_trip_ignores_foreign_statuses() -> None:
    msg = codecs.encode_diagnostics(_HEALTHS, 77)
    foreign = DiagnosticStatus(level=DiagnosticStatus.ERROR, name="battery", message="low")
    msg.status.insert(1, foreign)
    got = codecs.decode_diagnostics(_roundtrip_wire(msg))
    assert got == _HEALTHS
    assert got[1].mass == 2.0000000000000004
    assert msg.header.stamp == codecs.stamp_from_ns(77)


def test_life_left() -> None:
    assert _HEALTHS[0].life_left == pytest.approx(0.98, abs=1e-15)
    assert _HEALTHS[3].life_left == 0.0


def test_sensor_health_validation() -> None:
    with pytest.raises(codecs.CodecError, match="mode 'brave'"):
        codecs.SensorHealth("s1", "brave", 0.0, 1.0, 2.0)
    with pytest.raises(codecs.CodecError, match="m_thresh"):
        codecs.SensorHealth("s1", names.Modes.SENSITIVE, 0.0, 3.0, 2.0)
    with pytest.raises(codecs.CodecError, match="invalid sensor name"):
        codecs.SensorHealth("s-1", names.Modes.SENSITIVE, 0.0, 1.0, 2.0)
    # numpy scalars are stored as float, so repr() in the KeyValues stays parseable
    h = codecs.SensorHealth("s1", names.Modes.SENSITIVE, np.float64(0.5), 1.0, 2.0)  # type: ignore[arg-type]
    assert type(h.mass) is float
    assert codecs.decode_diagnostics(codecs.encode_diagnostics([h], 0)) == [h]


def test_decode_diagnostics_rejects_inconsistent_status() -> None:
    msg = codecs.encode_diagnostics(_HEALTHS[:1], 0)
    msg.status[0].level = DiagnosticStatus.ERROR
    with pytest.raises(codecs.CodecError, match="level"):
        codecs.decode_diagnostics(msg)
    msg = codecs.encode_diagnostics(_HEALTHS[:1], 0)
    msg.status[0].values = [kv for kv in msg.status[0].values if kv.key != "m_max"]
    with pytest.raises(codecs.CodecError, match="lacks key"):
        codecs.decode_diagnostics(msg)
    msg = DiagnosticArray(status=[DiagnosticStatus(name="hazard_guidance/s1")])
    msg.status[0].values = [
        KeyValue(key="mode", value="sensitive"),
        KeyValue(key="mass", value="heavy"),
        KeyValue(key="m_thresh", value="1"),
        KeyValue(key="m_max", value="2"),
    ]
    with pytest.raises(codecs.CodecError, match="'heavy', not a number"):
        codecs.decode_diagnostics(msg)


def test_encode_diagnostics_rejects_duplicate_sensors() -> None:
    with pytest.raises(codecs.CodecError, match="more than once"):
        codecs.encode_diagnostics([_HEALTHS[0], _HEALTHS[0]], 0)


def test_decode_field_rejects_another_grid_size() -> None:
    msg = codecs.encode_field(np.linspace(0, 1, 5), np.linspace(0, 1, 7), np.zeros((5, 7)), 0)
    assert codecs.decode_field(msg, (5, 7)).values.shape == (5, 7)
    with pytest.raises(exceptions.CodecError, match="5 x 7 nodes, expected 22 x 22"):
        codecs.decode_field(msg, (22, 22))
