"""numpy <-> ROS message codecs of the contract (no ``rclpy.init()`` needed).

A message is turned into numpy / plain Python values once, here, at the boundary; nodes and
``hazard_core`` never read message fields themselves. Encoders validate their inputs and
decoders validate the message, both raising :class:`CodecError` (a ``ValueError``) whose text
names the field, the value and what was expected.

Conventions:

- Time is an ``int`` of nanoseconds since the start of the simulation (``stamp_ns``); it is the
  lockstep synchronization key, so it must be compared as an integer, never as a float.
- Positions are (x, y) in the ``map`` frame in domain units (metres), z = 0; velocities are
  map-frame (vx, vy) in m/s.
- A field is a scalar on a tensor grid: ``x_nodes`` (nx,), ``y_nodes`` (ny,), both strictly
  increasing, and ``values`` (nx, ny) float64 indexed ``[ix, iy]``.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Final

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from hazard_msgs_py.exceptions import CodecError, HazardMsgsError, InvalidNameError
from hazard_msgs_py.names import Frames, Modes, validate_sensor_name

__all__ = [
    "DIAGNOSTIC_PREFIX",
    "NS_PER_S",
    "VARIANCE_FIELDS",
    "CodecError",
    "Command",
    "FieldData",
    "FloatArray",
    "HazardMsgsError",
    "L2Error",
    "Measurement",
    "SensorHealth",
    "VehicleState",
    "decode_clock",
    "decode_cmd_vel",
    "decode_diagnostics",
    "decode_field",
    "decode_l2",
    "decode_measurement",
    "decode_odom",
    "decode_readings",
    "decode_variance",
    "encode_clock",
    "encode_cmd_vel",
    "encode_diagnostics",
    "encode_field",
    "encode_l2",
    "encode_measurement",
    "encode_odom",
    "encode_readings",
    "encode_variance",
    "ns_from_seconds",
    "ns_from_stamp",
    "readings_arrays",
    "seconds_from_ns",
    "stamp_from_ns",
]

FloatArray = npt.NDArray[np.float64]
"""A float64 numpy array; the shape is given where it is used."""

NS_PER_S: Final = 1_000_000_000
"""Nanoseconds per second."""

_MAX_NS: Final = (2**31) * NS_PER_S - 1  # builtin_interfaces/Time.sec is int32

# ---------------------------------------------------------------------------------------------
# Time
# ---------------------------------------------------------------------------------------------


def _as_ns(ns: int, what: str = "stamp_ns") -> int:
    """Return ``ns`` as a Python int, rejecting bools, floats and other non-integers."""
    if isinstance(ns, bool) or not isinstance(ns, int | np.integer):
        raise CodecError(
            f"{what} must be an integer number of nanoseconds, got {ns!r} ({type(ns).__name__})"
        )
    return int(ns)


def stamp_from_ns(ns: int) -> Time:
    """Convert a time in integer nanoseconds to a ``builtin_interfaces/Time``.

    Raises:
        CodecError: ``ns`` is not an integer or is outside [0, 2**31 s) (``Time.sec`` is int32).
    """
    ns = _as_ns(ns)
    if not 0 <= ns <= _MAX_NS:
        raise CodecError(f"stamp_ns {ns} is outside the representable range [0, {_MAX_NS}] ns")
    sec, nanosec = divmod(ns, NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def ns_from_stamp(stamp: Time) -> int:
    """Convert a ``builtin_interfaces/Time`` to integer nanoseconds (exact).

    Raises:
        CodecError: ``sec`` is negative or ``nanosec`` is not in [0, 1e9).
    """
    sec = int(stamp.sec)
    nanosec = int(stamp.nanosec)
    if sec < 0:
        raise CodecError(f"stamp sec is {sec}, expected >= 0")
    if not 0 <= nanosec < NS_PER_S:
        raise CodecError(f"stamp nanosec is {nanosec}, expected 0 <= nanosec < {NS_PER_S}")
    return sec * NS_PER_S + nanosec


def ns_from_seconds(t: float) -> int:
    """Round a time in seconds to the nearest integer nanosecond.

    The rounding is exact (done on the exact binary value of ``t``), so e.g.
    ``ns_from_seconds(0.01 * k) == k * 10_000_000``. Lockstep code should still count in
    integer nanoseconds (``k * dt_ns``) rather than accumulate float seconds.

    Raises:
        CodecError: ``t`` is not a finite real number.
    """
    try:
        tf = float(t)
    except (TypeError, ValueError) as exc:
        raise CodecError(f"time {t!r} is not a real number of seconds") from exc
    if not math.isfinite(tf):
        raise CodecError(f"time {tf!r} s is not finite")
    return round(Fraction(tf) * NS_PER_S)


def seconds_from_ns(ns: int) -> float:
    """Convert integer nanoseconds to float seconds (correctly rounded)."""
    return _as_ns(ns, "ns") / NS_PER_S


def _header(stamp_ns: int, frame_id: str) -> Header:
    if not isinstance(frame_id, str):
        raise CodecError(f"frame_id must be a str, got {frame_id!r}")
    return Header(stamp=stamp_from_ns(stamp_ns), frame_id=frame_id)


def _finite(value: float, what: str) -> float:
    """Return ``value`` as a float, raising CodecError unless it is finite."""
    v = _real(value, what)
    if not math.isfinite(v):
        raise CodecError(f"{what} must be finite, got {v!r}")
    return v


def _real(value: float, what: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise CodecError(f"{what} must be a real number, got {value!r}") from exc


# ---------------------------------------------------------------------------------------------
# PointCloud2 layout shared by fields and measurements
# ---------------------------------------------------------------------------------------------

_CLOUD_FIELDS: Final = ("x", "y", "z", "value")
_FLOAT64: Final[int] = int(PointField.FLOAT64)  # 8


def _point_fields(names: Sequence[str] = _CLOUD_FIELDS) -> list[PointField]:
    return [
        PointField(name=name, offset=8 * i, datatype=_FLOAT64, count=1)
        for i, name in enumerate(names)
    ]


def _cloud(points: FloatArray, stamp_ns: int, frame_id: str, is_dense: bool,
           names: Sequence[str] = _CLOUD_FIELDS) -> PointCloud2:
    """Build an organized cloud from ``points`` (height, width, len(names)) little-endian
    float64."""
    height, width, _ = points.shape
    msg = PointCloud2()
    msg.header = _header(stamp_ns, frame_id)
    msg.height = height
    msg.width = width
    msg.fields = _point_fields(names)
    msg.is_bigendian = False
    msg.point_step = 8 * len(names)
    msg.row_step = 8 * len(names) * width
    # Assigning an array.array('B') filled by frombytes() is the only form that is fast with and
    # without ROS_PYTHON_CHECK_FIELDS=1. Measured for 101x101 points (326,432 bytes), rclpy 7.1.6:
    # bytes 14 us (checks off) but 26 ms (checks on: per-element validation); array.array 15 us /
    # 8 us; memoryview 10 ms / 37 ms; numpy uint8 array 19 ms / rejected. Whole encode_field,
    # median of 200 (2 cores): 64 us at 101x101, 30 us at 22x22; decode_field 60 us / 29 us.
    data = array.array("B")
    data.frombytes(points.view(np.uint8).reshape(-1).data)  # 1-D uint8 view, no copy
    msg.data = data
    msg.is_dense = is_dense
    return msg


def _points(msg: PointCloud2, names: Sequence[str] = _CLOUD_FIELDS) -> npt.NDArray[np.void]:
    """Validate the layout of ``msg`` and return a zero-copy structured view (height, width).

    The view has fields x, y, z, value (float64, in the message's byte order) and aliases
    ``msg.data``; callers copy what they keep.
    """
    height, width = int(msg.height), int(msg.width)
    if height < 1 or width < 1:
        raise CodecError(f"PointCloud2 is empty (height {height}, width {width})")
    offsets: dict[str, int] = {}
    for field in msg.fields:
        name = str(field.name)
        if name not in names:
            continue
        if name in offsets:
            raise CodecError(f"PointCloud2 field {name!r} is declared twice")
        if int(field.datatype) != _FLOAT64:
            raise CodecError(
                f"PointCloud2 field {name!r} has datatype {int(field.datatype)}, "
                f"expected FLOAT64 ({_FLOAT64})"
            )
        if int(field.count) != 1:
            raise CodecError(f"PointCloud2 field {name!r} has count {int(field.count)}, expected 1")
        offsets[name] = int(field.offset)
    missing = [name for name in names if name not in offsets]
    if missing:
        raise CodecError(
            f"PointCloud2 lacks field(s) {', '.join(map(repr, missing))}; "
            f"expected {', '.join(names)} as FLOAT64"
        )
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    for name, offset in offsets.items():
        if offset < 0 or offset + 8 > point_step:
            raise CodecError(
                f"PointCloud2 field {name!r} at offset {offset} does not fit in "
                f"point_step {point_step}"
            )
    if row_step < width * point_step:
        raise CodecError(
            f"PointCloud2 row_step {row_step} is less than width * point_step = "
            f"{width} * {point_step}"
        )
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if data.size != height * row_step:
        raise CodecError(
            f"PointCloud2 data has {data.size} bytes, expected height * row_step = "
            f"{height} * {row_step} = {height * row_step}"
        )
    fmt = ">f8" if msg.is_bigendian else "<f8"
    try:
        dtype = np.dtype(
            {
                "names": list(offsets),
                "formats": [fmt] * len(offsets),
                "offsets": list(offsets.values()),
                "itemsize": point_step,
            }
        )
    except (TypeError, ValueError) as exc:
        raise CodecError(f"PointCloud2 field layout {offsets} is not usable: {exc}") from exc
    return np.ndarray(
        shape=(height, width), dtype=dtype, buffer=data, strides=(row_step, point_step)
    )


# ---------------------------------------------------------------------------------------------
# Fields
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, slots=True)
class FieldData:
    """A scalar field on a tensor grid, decoded from an organized PointCloud2.

    Attributes:
        stamp_ns: time of the field, integer ns.
        frame_id: frame of the node coordinates (normally ``"map"``).
        x_nodes: (nx,) strictly increasing x coordinates of the grid nodes, m.
        y_nodes: (ny,) strictly increasing y coordinates of the grid nodes, m.
        values: (nx, ny) float64 field values indexed ``[ix, iy]``, i.e. ``values[i, j]`` is the
            value at ``(x_nodes[i], y_nodes[j])``; NaN where there is no value.

    The arrays are read-only copies (not views of the message buffer).
    """

    stamp_ns: int
    frame_id: str
    x_nodes: FloatArray
    y_nodes: FloatArray
    values: FloatArray


def _grid_axis(nodes: npt.ArrayLike, what: str) -> FloatArray:
    axis = np.asarray(nodes, dtype=np.float64)
    if axis.ndim != 1 or axis.size < 1:
        raise CodecError(f"{what} must be a non-empty 1-D array, got shape {axis.shape}")
    if not np.isfinite(axis).all():
        raise CodecError(f"{what} must be finite, got {axis!r}")
    if axis.size > 1 and not (np.diff(axis) > 0.0).all():
        raise CodecError(f"{what} must be strictly increasing, got {axis!r}")
    return axis


def _field_values(values: npt.ArrayLike, shape: tuple[int, int]) -> FloatArray:
    """``values`` as float64 of the grid's (nx, ny) ``shape`` (encode_field, wire.FieldWire)."""
    v: FloatArray = np.asarray(values, dtype=np.float64)
    if v.shape != shape:
        raise CodecError(f"values has shape {v.shape}, expected (nx, ny) = {shape} indexed "
                         "[ix, iy]")
    return v


def _local_values(local: npt.ArrayLike, shape: tuple[int, int]) -> FloatArray:
    """``local`` as float64 of shape (5, nx, ny) (encode_variance, wire.VarianceWire)."""
    c: FloatArray = np.asarray(local, dtype=np.float64)
    if c.shape != (5, *shape):
        raise CodecError(f"local covariance has shape {c.shape}, expected (5, {shape[0]}, "
                         f"{shape[1]})")
    return c


def encode_field(
    x_nodes: npt.ArrayLike,
    y_nodes: npt.ArrayLike,
    values: npt.ArrayLike,
    stamp_ns: int,
    frame_id: str = Frames.MAP,
) -> PointCloud2:
    """Encode a grid field as an organized ``sensor_msgs/PointCloud2``.

    Args:
        x_nodes: (nx,) strictly increasing, finite node x coordinates, m.
        y_nodes: (ny,) strictly increasing, finite node y coordinates, m.
        values: (nx, ny) field values indexed ``[ix, iy]``; NaN allowed (then is_dense False).
        stamp_ns: time of the field, integer ns.
        frame_id: frame of the coordinates.

    Returns:
        A cloud with height = ny (a row is one y), width = nx, fields x, y, z, value as
        little-endian FLOAT64 at offsets 0, 8, 16, 24, point_step 32, row_step 32 * nx, z = 0.
        The point at row r, column c is (x_nodes[c], y_nodes[r], 0, values[c, r]).

    Raises:
        CodecError: a node array is not 1-D, finite and strictly increasing, ``values`` does
            not have shape (nx, ny), or the stamp is invalid.
    """
    x = _grid_axis(x_nodes, "x_nodes")
    y = _grid_axis(y_nodes, "y_nodes")
    v = _field_values(values, (x.size, y.size))
    points = np.empty((y.size, x.size, len(_CLOUD_FIELDS)), dtype="<f8")
    points[:, :, 0] = x[np.newaxis, :]
    points[:, :, 1] = y[:, np.newaxis]
    points[:, :, 2] = 0.0
    points[:, :, 3] = v.T
    return _cloud(points, stamp_ns, frame_id, is_dense=bool(np.isfinite(v).all()))


def decode_field(msg: PointCloud2, shape: tuple[int, int] | None = None) -> FieldData:
    """Decode an organized PointCloud2 written by :func:`encode_field` (any compatible layout).

    ``shape``, when given, is the (nx, ny) grid the receiver's model needs; another grid size
    raises CodecError.

    Values are decoded bit for bit. Extra fields, padding (point_step > 32, row_step larger
    than width * point_step) and big-endian data are accepted.

    Raises:
        CodecError: a field x, y, z or value is missing, not FLOAT64 or not count 1; the sizes
            of data, row_step, point_step and width/height disagree; node coordinates are not
            finite; the points are not a tensor grid (x must depend only on the column, y only
            on the row); or the node coordinates are not strictly increasing.
    """
    pts = _points(msg)
    if shape is not None and (pts.shape[1], pts.shape[0]) != tuple(shape):
        raise CodecError(f"PointCloud2 grid is {pts.shape[1]} x {pts.shape[0]} nodes, "
                         f"expected {shape[0]} x {shape[1]}")
    xs, ys = pts["x"], pts["y"]
    if not (np.isfinite(xs).all() and np.isfinite(ys).all()):
        raise CodecError("PointCloud2 grid coordinates x, y are not all finite")
    x_nodes = np.array(xs[0, :], dtype=np.float64)
    y_nodes = np.array(ys[:, 0], dtype=np.float64)
    if not (xs == x_nodes[np.newaxis, :]).all():
        raise CodecError("PointCloud2 is not a tensor grid: x varies along a column")
    if not (ys == y_nodes[:, np.newaxis]).all():
        raise CodecError("PointCloud2 is not a tensor grid: y varies along a row")
    for axis, what in ((x_nodes, "x (along a row)"), (y_nodes, "y (down a column)")):
        if axis.size > 1 and not (np.diff(axis) > 0.0).all():
            raise CodecError(f"PointCloud2 grid {what} is not strictly increasing")
    values = np.array(pts["value"].T, dtype=np.float64, order="C")
    for arr in (x_nodes, y_nodes, values):
        arr.setflags(write=False)
    return FieldData(
        stamp_ns=ns_from_stamp(msg.header.stamp),
        frame_id=str(msg.header.frame_id),
        x_nodes=x_nodes,
        y_nodes=y_nodes,
        values=values,
    )


VARIANCE_FIELDS: Final = ("cov_x", "cov_y", "cov_xy", "cov_yx")
"""The extra fields of ``observer/variance`` after ``value`` (the variance): the covariances
of each node with its neighbours (hazard_core.covariance.LOCAL_CHANNELS)."""


def encode_variance(x_nodes: npt.ArrayLike, y_nodes: npt.ArrayLike, local: npt.ArrayLike,
                    stamp_ns: int, frame_id: str = Frames.MAP) -> PointCloud2:
    """Encode the estimate's local covariance (5, nx, ny) (u^2; channel 0 the variance) as
    an organized PointCloud2: the :func:`encode_field` layout with ``value`` = the variance
    (any field viewer shows it), then FLOAT64 fields :data:`VARIANCE_FIELDS`.

    Raises:
        CodecError: as :func:`encode_field`, or ``local`` not of shape (5, nx, ny).
    """
    x = _grid_axis(x_nodes, "x_nodes")
    y = _grid_axis(y_nodes, "y_nodes")
    c = _local_values(local, (x.size, y.size))
    names = (*_CLOUD_FIELDS, *VARIANCE_FIELDS)
    points = np.empty((y.size, x.size, len(names)), dtype="<f8")
    points[:, :, 0] = x[np.newaxis, :]
    points[:, :, 1] = y[:, np.newaxis]
    points[:, :, 2] = 0.0
    for ch in range(5):
        points[:, :, 3 + ch] = c[ch].T
    return _cloud(points, stamp_ns, frame_id, bool(np.isfinite(c).all()), names)


def decode_variance(msg: PointCloud2, shape: tuple[int, int] | None = None
                    ) -> tuple[FieldData, FloatArray]:
    """Decode :func:`encode_variance`: the variance as a :class:`FieldData` (checked like
    :func:`decode_field`) and the local covariance (5, nx, ny), bit for bit.

    Raises:
        CodecError: as :func:`decode_field`, or a field of :data:`VARIANCE_FIELDS` missing.
    """
    field = decode_field(msg, shape)
    pts = _points(msg, VARIANCE_FIELDS)
    local = np.empty((5, *field.values.shape))
    local[0] = field.values
    for ch, name in enumerate(VARIANCE_FIELDS, start=1):
        local[ch] = pts[name].T
    return field, local


# ---------------------------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Measurement:
    """One sensor reading at the sensor's position.

    Attributes:
        stamp_ns: time of the reading, integer ns.
        frame_id: frame of (x, y), normally ``"map"``.
        x, y: sensor position, m.
        value: the reading (units of the field); NaN means "no reading" (inoperative sensor).
    """

    stamp_ns: int
    frame_id: str
    x: float
    y: float
    value: float

    @property
    def has_reading(self) -> bool:
        """False when the sensor gave no reading (``value`` is NaN)."""
        return not math.isnan(self.value)


def _reading(value: float) -> float:
    v = _real(value, "measurement value")
    if math.isinf(v):
        raise CodecError(f"measurement value must be finite or NaN (no reading), got {v!r}")
    return v


def encode_measurement(
    x: float, y: float, value: float, stamp_ns: int, frame_id: str = Frames.MAP
) -> PointCloud2:
    """Encode a reading at (x, y) as a one-point PointCloud2 (same layout as fields).

    Args:
        x, y: sensor position, m (finite).
        value: the reading; NaN for "no reading" (then is_dense is False).
        stamp_ns: time of the reading, integer ns.
        frame_id: frame of (x, y).

    Raises:
        CodecError: x or y is not finite, value is infinite, or the stamp is invalid.
    """
    point = np.array(
        [[[_finite(x, "measurement x"), _finite(y, "measurement y"), 0.0, _reading(value)]]],
        dtype="<f8",
    )
    return _cloud(point, stamp_ns, frame_id, is_dense=not math.isnan(float(point[0, 0, 3])))


def decode_measurement(msg: PointCloud2) -> Measurement:
    """Decode a one-point PointCloud2 written by :func:`encode_measurement`.

    Raises:
        CodecError: the layout is invalid (see :func:`decode_field`), the cloud does not hold
            exactly one point, x or y is not finite, or value is infinite.
    """
    pts = _points(msg)
    if pts.shape != (1, 1):
        raise CodecError(
            f"measurement PointCloud2 must hold one point, got height {pts.shape[0]} x "
            f"width {pts.shape[1]}"
        )
    point = pts[0, 0]
    return Measurement(
        stamp_ns=ns_from_stamp(msg.header.stamp),
        frame_id=str(msg.header.frame_id),
        x=_finite(point["x"], "measurement x"),
        y=_finite(point["y"], "measurement y"),
        value=_reading(point["value"]),
    )


def readings_arrays(positions: npt.ArrayLike, values: npt.ArrayLike
                    ) -> tuple[FloatArray, FloatArray]:
    """The checked (n, 2) positions and (n,) values of :func:`encode_readings`.

    Raises:
        CodecError: the shapes disagree or are empty, a position is not finite, or a value is
            infinite.
    """
    pos = np.asarray(positions, dtype=float)
    val = np.asarray(values, dtype=float)
    n = val.shape[0] if val.ndim == 1 else -1
    if n < 1 or pos.shape != (n, 2):
        raise CodecError(f"readings need (n, 2) positions and (n,) values, n >= 1; got "
                         f"{pos.shape} and {val.shape}")
    if not np.isfinite(pos).all():
        raise CodecError(f"reading position {pos[~np.isfinite(pos).all(axis=1)][0].tolist()} "
                         "is not finite")
    if np.isinf(val).any():
        raise CodecError(f"measurement value must be finite or NaN (no reading), got "
                         f"{val[np.isinf(val)][0]!r}")
    return pos, val


def encode_readings(positions: npt.ArrayLike, values: npt.ArrayLike, stamp_ns: int,
                    frame_id: str = Frames.MAP) -> PointCloud2:
    """Every sensor's reading of one step as one PointCloud2 (``/plant/readings``): height 1,
    one point per sensor in the scenario's order, the layout of :func:`encode_measurement`.

    Args:
        positions: (n, 2) sensor positions, m (finite).
        values: (n,) readings; NaN for "no reading" (then is_dense is False).

    Raises:
        CodecError: the shapes disagree or are empty, a position is not finite, a value is
            infinite, or the stamp is invalid.
    """
    pos, val = readings_arrays(positions, values)
    n = len(val)
    points = np.zeros((1, n, 4), dtype="<f8")
    points[0, :, :2] = pos
    points[0, :, 3] = val
    return _cloud(points, stamp_ns, frame_id, is_dense=not bool(np.isnan(val).any()))


def decode_readings(msg: PointCloud2) -> list[Measurement]:
    """Decode a ``/plant/readings`` cloud (:func:`encode_readings`): one Measurement per
    point, in order, each stamped and framed as the message.

    Raises:
        CodecError: the layout is invalid (see :func:`decode_field`), the cloud is not one
            row, a position is not finite, or a value is infinite.
    """
    pts = _points(msg)
    if pts.shape[0] != 1:
        raise CodecError(f"readings PointCloud2 must be one row, got height {pts.shape[0]}")
    stamp, frame = ns_from_stamp(msg.header.stamp), str(msg.header.frame_id)
    return [Measurement(stamp_ns=stamp, frame_id=frame, x=_finite(p["x"], "measurement x"),
                        y=_finite(p["y"], "measurement y"), value=_reading(p["value"]))
            for p in pts[0]]


# ---------------------------------------------------------------------------------------------
# Commands and odometry
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Command:
    """A velocity command: map-frame velocity (vx, vy) in m/s, for the step stamped stamp_ns."""

    stamp_ns: int
    vx: float
    vy: float


def encode_cmd_vel(vx: float, vy: float, stamp_ns: int, frame_id: str = Frames.MAP) -> TwistStamped:
    """Encode a map-frame velocity command as ``geometry_msgs/TwistStamped``.

    ``twist.linear.x, .y`` = (vx, vy) in m/s, expressed in ``frame_id``; the other components
    are 0.

    Raises:
        CodecError: vx or vy is not finite, or the stamp is invalid.
    """
    msg = TwistStamped()
    msg.header = _header(stamp_ns, frame_id)
    msg.twist.linear.x = _finite(vx, "cmd_vel vx")
    msg.twist.linear.y = _finite(vy, "cmd_vel vy")
    return msg


def decode_cmd_vel(msg: TwistStamped, expected_frame: str | None = Frames.MAP) -> Command:
    """Decode a TwistStamped command into a :class:`Command` (linear.x, linear.y in m/s).

    Args:
        msg: the command.
        expected_frame: the frame the velocity must be expressed in; ``None`` accepts any.

    Raises:
        CodecError: linear.x or linear.y is not finite, the stamp is invalid, or the frame is
            not ``expected_frame``.
    """
    frame = str(msg.header.frame_id)
    if expected_frame is not None and frame != expected_frame:
        raise CodecError(f"cmd_vel frame_id is {frame!r}, expected {expected_frame!r}")
    return Command(
        stamp_ns=ns_from_stamp(msg.header.stamp),
        vx=_finite(msg.twist.linear.x, "cmd_vel linear.x"),
        vy=_finite(msg.twist.linear.y, "cmd_vel linear.y"),
    )


@dataclass(frozen=True, slots=True)
class VehicleState:
    """A vehicle's map-frame position (x, y) in m and velocity (vx, vy) in m/s at stamp_ns."""

    stamp_ns: int
    sensor: str
    x: float
    y: float
    vx: float
    vy: float


_BASE_LINK_SUFFIX: Final = "/base_link"
_IDENTITY_TOL: Final = 1e-9


def encode_odom(sensor: str, x: float, y: float, vx: float, vy: float, stamp_ns: int) -> Odometry:
    """Encode a vehicle state as ``nav_msgs/Odometry`` (REP-105).

    header.frame_id ``"map"``, child_frame_id ``"<sensor>/base_link"``; pose.position
    (x, y, 0) m with identity orientation, so the child-frame twist (vx, vy, 0) m/s equals the
    map-frame velocity. Covariances are left at zero (the plant knows the state exactly).

    Raises:
        InvalidNameError: ``sensor`` is not a valid name.
        CodecError: a value is not finite, or the stamp is invalid.
    """
    msg = Odometry()
    msg.header = _header(stamp_ns, Frames.MAP)
    msg.child_frame_id = Frames.base_link(sensor)
    msg.pose.pose.position.x = _finite(x, "odom x")
    msg.pose.pose.position.y = _finite(y, "odom y")
    msg.pose.pose.position.z = 0.0
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = _finite(vx, "odom vx")
    msg.twist.twist.linear.y = _finite(vy, "odom vy")
    return msg


def decode_odom(msg: Odometry) -> VehicleState:
    """Decode an Odometry written by :func:`encode_odom`.

    Raises:
        CodecError: frame_id is not ``"map"``, child_frame_id is not ``"<sensor>/base_link"``
            with a valid sensor name, the orientation is not the identity (within 1e-9, since
            the twist is then not the map-frame velocity), a value is not finite, or the stamp
            is invalid.
    """
    if msg.header.frame_id != Frames.MAP:
        raise CodecError(f"odom frame_id is {msg.header.frame_id!r}, expected {Frames.MAP!r}")
    child = str(msg.child_frame_id)
    if not child.endswith(_BASE_LINK_SUFFIX):
        raise CodecError(f"odom child_frame_id is {child!r}, expected '<sensor>/base_link'")
    try:
        sensor = validate_sensor_name(child[: -len(_BASE_LINK_SUFFIX)])
    except InvalidNameError as exc:
        raise CodecError(f"odom child_frame_id {child!r}: {exc}") from exc
    q = msg.pose.pose.orientation
    quat = (float(q.x), float(q.y), float(q.z), float(q.w))
    if max(abs(a - b) for a, b in zip(quat, (0.0, 0.0, 0.0, 1.0), strict=True)) > _IDENTITY_TOL:
        raise CodecError(f"odom orientation (x, y, z, w) = {quat} is not the identity")
    return VehicleState(
        stamp_ns=ns_from_stamp(msg.header.stamp),
        sensor=sensor,
        x=_finite(msg.pose.pose.position.x, "odom position.x"),
        y=_finite(msg.pose.pose.position.y, "odom position.y"),
        vx=_finite(msg.twist.twist.linear.x, "odom twist.linear.x"),
        vy=_finite(msg.twist.twist.linear.y, "odom twist.linear.y"),
    )


# ---------------------------------------------------------------------------------------------
# Clock and L2 error
# ---------------------------------------------------------------------------------------------


def encode_clock(ns: int) -> Clock:
    """Encode simulated time (integer ns) as ``rosgraph_msgs/Clock``."""
    return Clock(clock=stamp_from_ns(ns))


def decode_clock(msg: Clock) -> int:
    """Decode a ``rosgraph_msgs/Clock`` to integer ns."""
    return ns_from_stamp(msg.clock)


@dataclass(frozen=True, slots=True)
class L2Error:
    """L2(Omega) norms at stamp_ns: ``error`` = ||u - u_hat||, ``estimate_norm`` = ||u_hat||,
    ``truth_norm`` = ||u|| (field units times m)."""

    stamp_ns: int
    error: float
    estimate_norm: float
    truth_norm: float


def _norm(value: float, what: str) -> float:
    v = _real(value, what)
    if v < 0.0:
        raise CodecError(f"{what} is a norm and must not be negative, got {v!r}")
    return v


def encode_l2(
    stamp_ns: int,
    error: float,
    estimate_norm: float,
    truth_norm: float,
    frame_id: str = Frames.MAP,
) -> Vector3Stamped:
    """Encode L2 norms as ``geometry_msgs/Vector3Stamped``: x = error, y = estimate, z = truth.

    A stamped scalar triple; common_interfaces has no stamped Float64. Non-negative values,
    inf and NaN are accepted so that a diverging observer can still report.

    Raises:
        CodecError: a value is negative or not a number, or the stamp is invalid.
    """
    msg = Vector3Stamped()
    msg.header = _header(stamp_ns, frame_id)
    msg.vector.x = _norm(error, "l2 error")
    msg.vector.y = _norm(estimate_norm, "l2 estimate_norm")
    msg.vector.z = _norm(truth_norm, "l2 truth_norm")
    return msg


def decode_l2(msg: Vector3Stamped) -> L2Error:
    """Decode a Vector3Stamped written by :func:`encode_l2`.

    Raises:
        CodecError: a component is negative, or the stamp is invalid.
    """
    return L2Error(
        stamp_ns=ns_from_stamp(msg.header.stamp),
        error=_norm(msg.vector.x, "l2 error (vector.x)"),
        estimate_norm=_norm(msg.vector.y, "l2 estimate_norm (vector.y)"),
        truth_norm=_norm(msg.vector.z, "l2 truth_norm (vector.z)"),
    )


# ---------------------------------------------------------------------------------------------
# Diagnostics
# ---------------------------------------------------------------------------------------------

DIAGNOSTIC_PREFIX: Final = "hazard_guidance/"
"""Prefix of the DiagnosticStatus names written by :func:`encode_diagnostics`."""

_LEVELS: Final[dict[str, bytes]] = {
    Modes.SENSITIVE: DiagnosticStatus.OK,
    Modes.NEUTRAL: DiagnosticStatus.WARN,
    Modes.AVERSE: DiagnosticStatus.ERROR,
    Modes.INOPERATIVE: DiagnosticStatus.STALE,
}


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """Health of one sensor (accumulated mass, eq. 8-9; modes of Tables I and II).

    Attributes:
        sensor: sensor name, ``[A-Za-z][A-Za-z0-9_]*``.
        mode: one of ``Modes.ALL``: "sensitive", "neutral", "averse", "inoperative".
        mass: accumulated mass m(t) (field units times s; < 0 only if readings are).
        m_thresh: switching threshold, 0 <= m_thresh <= m_max.
        m_max: mass at which the sensor becomes inoperative, > 0.

    Raises:
        CodecError: on construction, if a value is out of range (numbers are stored as float).
    """

    sensor: str
    mode: str
    mass: float
    m_thresh: float
    m_max: float
    events: tuple[tuple[float, str, float], ...] = ()
    """Mode changes located in the step that produced this health: (t s, new mode, mass)."""

    def __post_init__(self) -> None:
        try:
            validate_sensor_name(self.sensor)
        except InvalidNameError as exc:
            raise CodecError(str(exc)) from exc
        if self.mode not in Modes.ALL:
            raise CodecError(f"health mode {self.mode!r} is not one of {Modes.ALL}")
        mass = _finite(self.mass, "health mass")
        m_thresh = _finite(self.m_thresh, "health m_thresh")
        m_max = _finite(self.m_max, "health m_max")
        if m_max <= 0.0:
            raise CodecError(f"health m_max {m_max!r} must be > 0")
        if not 0.0 <= m_thresh <= m_max:
            raise CodecError(f"health m_thresh {m_thresh!r} must be in [0, m_max = {m_max!r}]")
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "m_thresh", m_thresh)
        object.__setattr__(self, "m_max", m_max)

    @property
    def life_left(self) -> float:
        """Remaining fraction of life, ``max(0, 1 - mass / m_max)`` in [0, 1] (eq. 13 factor)."""
        return max(0.0, 1.0 - self.mass / self.m_max)

    @property
    def level(self) -> bytes:
        """DiagnosticStatus level: OK sensitive, WARN neutral, ERROR averse, STALE inoperative."""
        return _LEVELS[self.mode]


def _status(health: SensorHealth, prefix: str) -> DiagnosticStatus:
    status = DiagnosticStatus()
    status.level = health.level
    status.name = prefix + DIAGNOSTIC_PREFIX + health.sensor
    status.hardware_id = health.sensor
    status.message = (
        f"{health.mode}: mass {health.mass:.3g} of {health.m_max:.3g} "
        f"({health.life_left:.0%} life left)"
    )
    status.values = [
        KeyValue(key="mass", value=repr(health.mass)),
        KeyValue(key="m_thresh", value=repr(health.m_thresh)),
        KeyValue(key="m_max", value=repr(health.m_max)),
        KeyValue(key="mode", value=health.mode),
        KeyValue(key="life_left", value=repr(health.life_left)),
    ]
    status.values.extend(KeyValue(key="event", value=f"{t!r} {mode} {m!r}")
                         for t, mode, m in health.events)
    return status


def encode_diagnostics(healths: Sequence[SensorHealth], stamp_ns: int,
                       prefix: str = "") -> DiagnosticArray:
    """Encode sensor healths as a ``diagnostic_msgs/DiagnosticArray``, one status per sensor.

    Each status: name ``prefix + "hazard_guidance/<sensor>"`` (``prefix``: the graph's
    namespace, :func:`hazard_msgs_py.names.status_prefix`), hardware_id ``<sensor>``, level from
    :attr:`SensorHealth.level`, message e.g. ``"averse: mass 3.61 of 5 (28% life left)"``, and
    KeyValues mass, m_thresh, m_max, mode, life_left (floats as ``repr``, so they round-trip
    exactly).

    Raises:
        CodecError: two healths name the same sensor, or the stamp is invalid.
    """
    sensors = [h.sensor for h in healths]
    duplicates = sorted({s for s in sensors if sensors.count(s) > 1})
    if duplicates:
        raise CodecError(f"diagnostics name sensor(s) {duplicates} more than once")
    msg = DiagnosticArray()
    msg.header = _header(stamp_ns, "")
    msg.status = [_status(h, prefix) for h in healths]
    return msg


def decode_diagnostics(msg: DiagnosticArray, prefix: str = "") -> list[SensorHealth]:
    """Decode the ``prefix + "hazard_guidance/*"`` statuses of a DiagnosticArray, in message
    order (``prefix``: the graph's namespace, :func:`hazard_msgs_py.names.status_prefix`).

    Statuses with other names (other publishers on /diagnostics, other namespaces' graphs)
    are ignored.

    Raises:
        CodecError: a hazard_guidance status lacks a key, has an unparsable or out-of-range
            value, an invalid sensor name, or a level that does not match its mode.
    """
    healths: list[SensorHealth] = []
    for status in msg.status:
        name = str(status.name)
        if not name.startswith(prefix + DIAGNOSTIC_PREFIX):
            continue
        values = {str(kv.key): str(kv.value) for kv in status.values}
        missing = [k for k in ("mode", "mass", "m_thresh", "m_max") if k not in values]
        if missing:
            raise CodecError(f"diagnostic status {name!r} lacks key(s) {missing}")
        numbers: dict[str, float] = {}
        for key in ("mass", "m_thresh", "m_max"):
            try:
                numbers[key] = float(values[key])
            except ValueError as exc:
                raise CodecError(
                    f"diagnostic status {name!r} key {key!r} is {values[key]!r}, not a number"
                ) from exc
        events = []
        for kv in status.values:
            if str(kv.key) != "event":
                continue
            parts = str(kv.value).split()
            try:
                t_s, mode_s, m_s = parts
                events.append((float(t_s), mode_s, float(m_s)))
            except ValueError as exc:
                raise CodecError(
                    f"diagnostic status {name!r} event {kv.value!r} is not 't mode m'"
                ) from exc
            if mode_s not in Modes.ALL:
                raise CodecError(f"diagnostic status {name!r} event mode {mode_s!r} unknown")
        health = SensorHealth(
            sensor=name[len(prefix) + len(DIAGNOSTIC_PREFIX) :],
            mode=values["mode"],
            mass=numbers["mass"],
            m_thresh=numbers["m_thresh"],
            m_max=numbers["m_max"],
            events=tuple(events),
        )
        if bytes(status.level) != health.level:
            raise CodecError(
                f"diagnostic status {name!r} has level {bytes(status.level)!r}, but mode "
                f"{health.mode!r} means level {health.level!r}"
            )
        healths.append(health)
    return healths
