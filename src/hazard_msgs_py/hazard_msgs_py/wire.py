"""Pre-serialized CDR encoders of the per-step messages: the bytes of :mod:`codecs`' messages.

``Publisher.publish`` takes ``bytes`` and hands them to ``rcl_publish_serialized_message``
(rclpy's ``publish_raw`` copies them into a ``std::string`` first, so a buffer is never kept).
Building a message and letting rclpy convert and serialize it costs 11-17 us for a measurement
and 35-46 us for a 22 x 22 field (encode + publish, measured here); publishing bytes costs
about 2 us. Each class here is built once per publisher with the parts that do not change
(frame ids, the PointField layout, the grid coordinates, the sizes) and serializes a step by
patching a preallocated template (``struct.pack_into``, numpy views), returning a new ``bytes``.

The contract: for every input, ``Wire.encode(...)`` gives the bytes of
``rclpy.serialization.serialize_message(codecs.encode_x(...))`` (tests/test_wire.py), with the
same checks and the same :class:`~hazard_msgs_py.exceptions.CodecError`\\ s, which come from
codecs' own helpers. One difference: Fast-CDR leaves the alignment padding uninitialized (it
holds whatever was in the buffer); here it is zero. Readers skip padding.

The layout is plain CDR (XCDR1) little endian, as rmw_fastrtps writes it: the encapsulation
header ``00 01 00 00``, then each primitive aligned to its size (at most 8) relative to the end
of that header; a string is a uint32 length that counts the terminating NUL, the bytes and the
NUL; a sequence is a uint32 count and its elements; a fixed array (the covariances) is its
elements alone.
"""

from __future__ import annotations

import math
import struct
from typing import Final

import numpy as np
import numpy.typing as npt

from hazard_msgs_py import codecs
from hazard_msgs_py.codecs import VARIANCE_FIELDS
from hazard_msgs_py.exceptions import CodecError
from hazard_msgs_py.names import Frames

__all__ = [
    "ClockWire",
    "CmdVelWire",
    "FieldWire",
    "L2Wire",
    "MeasurementWire",
    "OdomWire",
    "ReadingsWire",
    "VarianceWire",
]

_ENCAPSULATION: Final = b"\x00\x01\x00\x00"  # CDR, little endian, no options
_STAMP: Final = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_F64: Final = struct.Struct("<d")
_F64X2: Final = struct.Struct("<dd")
_F64X3: Final = struct.Struct("<ddd")
_F64X4: Final = struct.Struct("<dddd")
_STAMP_AT: Final = 4  # every stamped message starts with header.stamp, right after the header
_CLOUD_FIELDS: Final = ("x", "y", "z", "value")
_FLOAT64: Final = 8  # PointField.FLOAT64


def _stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of ``ns``; anything but an in-range int is judged by codecs (the error)."""
    if type(ns) is int and 0 <= ns <= codecs._MAX_NS:
        return divmod(ns, codecs.NS_PER_S)
    stamp = codecs.stamp_from_ns(ns)
    return int(stamp.sec), int(stamp.nanosec)


def _frame(frame_id: str) -> str:
    """``frame_id``, checked as codecs checks a header's frame."""
    codecs._header(0, frame_id)
    return frame_id


class _Cdr:
    """Writes a CDR template and remembers where the per-step values and the padding go."""

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)
        self.padding: list[int] = []

    def align(self, size: int) -> int:
        pad = -(len(self.buf) - len(_ENCAPSULATION)) % size
        self.padding.extend(range(len(self.buf), len(self.buf) + pad))
        self.buf.extend(bytes(pad))
        return len(self.buf)

    def put(self, fmt: str, *values: float | int | bool) -> int:
        """Append ``values`` (struct format ``fmt``, one kind of primitive) aligned to its size;
        return their offset."""
        at = self.align(struct.calcsize("<" + fmt[0]))
        self.buf.extend(struct.pack("<" + fmt, *values))
        return at

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.put("I", len(data))
        self.buf.extend(data)

    def header(self, frame_id: str) -> None:
        self.put("iI", 0, 0)
        self.string(frame_id)

    def octets(self, size: int) -> int:
        """A uint8[] of ``size`` zero bytes; return the offset of its first byte."""
        self.put("I", size)
        at = len(self.buf)
        self.buf.extend(bytes(size))
        return at


class _Template:
    """A serialized message to patch: ``buf`` and the offsets of its padding bytes."""

    __slots__ = ("buf", "padding")

    def __init__(self, cdr: _Cdr) -> None:
        self.buf = cdr.buf
        self.padding: tuple[int, ...] = tuple(cdr.padding)


# ---------------------------------------------------------------------------------------------
# PointCloud2: measurements, fields, variance
# ---------------------------------------------------------------------------------------------


def _cloud(frame_id: str, height: int, width: int, names: tuple[str, ...]
           ) -> tuple[_Template, int, int]:
    """The template of codecs' organized cloud; returns it, the offset of ``data`` and that of
    ``is_dense`` (the last byte)."""
    cdr = _Cdr()
    cdr.header(frame_id)
    cdr.put("II", height, width)
    cdr.put("I", len(names))
    for i, name in enumerate(names):
        cdr.string(name)
        cdr.put("I", 8 * i)
        cdr.put("B", _FLOAT64)
        cdr.put("I", 1)
    cdr.put("?", False)  # is_bigendian
    point_step = 8 * len(names)
    cdr.put("II", point_step, point_step * width)
    data_at = cdr.octets(height * width * point_step)
    dense_at = cdr.put("?", True)
    return _Template(cdr), data_at, dense_at


class MeasurementWire:
    """The bytes of :func:`codecs.encode_measurement` for one frame (a one-point PointCloud2)."""

    def __init__(self, frame_id: str = Frames.MAP) -> None:
        """Raises: CodecError: ``frame_id`` is not a str."""
        self.template, self._data_at, self._dense_at = _cloud(_frame(frame_id), 1, 1,
                                                              _CLOUD_FIELDS)

    @property
    def padding(self) -> tuple[int, ...]:
        """Offsets of the alignment padding (zero here, uninitialized in Fast-CDR's output)."""
        return self.template.padding

    def encode(self, x: float, y: float, value: float, stamp_ns: int) -> bytes:
        """Serialize a reading (args as :func:`codecs.encode_measurement`; NaN: no reading).

        Raises:
            CodecError: x or y is not finite, value is infinite, or the stamp is invalid.
        """
        px = codecs._finite(x, "measurement x")
        py = codecs._finite(y, "measurement y")
        v = codecs._reading(value)
        sec, nanosec = _stamp(stamp_ns)
        buf = self.template.buf
        _STAMP.pack_into(buf, _STAMP_AT, sec, nanosec)
        _F64X4.pack_into(buf, self._data_at, px, py, 0.0, v)
        buf[self._dense_at] = not math.isnan(v)
        return bytes(buf)


class ReadingsWire:
    """The bytes of :func:`codecs.encode_readings` for ``sensors`` readings in one frame (one
    row of ``sensors`` points: ``/plant/readings``)."""

    def __init__(self, sensors: int, frame_id: str = Frames.MAP) -> None:
        """Raises: CodecError: ``sensors`` < 1 or ``frame_id`` is not a str."""
        if sensors < 1:
            raise CodecError(f"readings need at least one sensor, got {sensors}")
        self.template, data_at, self._dense_at = _cloud(_frame(frame_id), 1, sensors,
                                                        _CLOUD_FIELDS)
        self._points = np.frombuffer(self.template.buf, dtype="<f8", count=4 * sensors,
                                     offset=data_at).reshape(sensors, 4)

    @property
    def padding(self) -> tuple[int, ...]:
        """Offsets of the alignment padding (zero here, uninitialized in Fast-CDR's output)."""
        return self.template.padding

    def encode(self, positions: npt.ArrayLike, values: npt.ArrayLike, stamp_ns: int) -> bytes:
        """Serialize one step's readings (args as :func:`codecs.encode_readings`).

        Raises:
            CodecError: the shapes are not (sensors, 2) and (sensors,), a position is not
                finite, a value is infinite, or the stamp is invalid.
        """
        pos, val = codecs.readings_arrays(positions, values)
        if len(val) != len(self._points):
            raise CodecError(f"readings of {len(val)} sensors, expected {len(self._points)}")
        sec, nanosec = _stamp(stamp_ns)
        buf = self.template.buf
        _STAMP.pack_into(buf, _STAMP_AT, sec, nanosec)
        self._points[:, :2] = pos
        self._points[:, 3] = val
        buf[self._dense_at] = not bool(np.isnan(val).any())
        return bytes(buf)


class _GridWire:
    """A cloud on a fixed grid: x, y, z static, the channels from ``value`` on patched."""

    def __init__(self, x_nodes: npt.ArrayLike, y_nodes: npt.ArrayLike, frame_id: str,
                 names: tuple[str, ...]) -> None:
        x = codecs._grid_axis(x_nodes, "x_nodes")
        y = codecs._grid_axis(y_nodes, "y_nodes")
        self.shape = (x.size, y.size)
        self.template, data_at, self._dense_at = _cloud(_frame(frame_id), y.size, x.size, names)
        points = np.frombuffer(self.template.buf, dtype="<f8", count=y.size * x.size * len(names),
                               offset=data_at).reshape(y.size, x.size, len(names))
        points[:, :, 0] = x[np.newaxis, :]
        points[:, :, 1] = y[:, np.newaxis]
        # (channel, ix, iy) view of the channels from "value" on, the codecs' [ix, iy] order
        self._channels = points[:, :, 3:].transpose(2, 1, 0)

    @property
    def padding(self) -> tuple[int, ...]:
        """Offsets of the alignment padding (zero here, uninitialized in Fast-CDR's output)."""
        return self.template.padding

    def _finish(self, dense: bool, stamp_ns: int) -> bytes:
        buf = self.template.buf
        _STAMP.pack_into(buf, _STAMP_AT, *_stamp(stamp_ns))
        buf[self._dense_at] = dense
        return bytes(buf)


class FieldWire(_GridWire):
    """The bytes of :func:`codecs.encode_field` on one grid and frame."""

    def __init__(self, x_nodes: npt.ArrayLike, y_nodes: npt.ArrayLike,
                 frame_id: str = Frames.MAP) -> None:
        """Args as :func:`codecs.encode_field`.

        Raises:
            CodecError: a node array is not 1-D, finite and strictly increasing, or
                ``frame_id`` is not a str.
        """
        super().__init__(x_nodes, y_nodes, frame_id, _CLOUD_FIELDS)

    def encode(self, values: npt.ArrayLike, stamp_ns: int) -> bytes:
        """Serialize the field ``values`` (nx, ny) indexed ``[ix, iy]`` (NaN allowed).

        Raises:
            CodecError: ``values`` does not have shape (nx, ny), or the stamp is invalid.
        """
        v = codecs._field_values(values, self.shape)
        self._channels[0] = v
        return self._finish(bool(np.isfinite(v).all()), stamp_ns)


class VarianceWire(_GridWire):
    """The bytes of :func:`codecs.encode_variance` on one grid and frame."""

    def __init__(self, x_nodes: npt.ArrayLike, y_nodes: npt.ArrayLike,
                 frame_id: str = Frames.MAP) -> None:
        """Args and errors as :class:`FieldWire`."""
        super().__init__(x_nodes, y_nodes, frame_id, (*_CLOUD_FIELDS, *VARIANCE_FIELDS))

    def encode(self, local: npt.ArrayLike, stamp_ns: int) -> bytes:
        """Serialize the local covariance (5, nx, ny) (channel 0 the variance), u^2.

        Raises:
            CodecError: ``local`` does not have shape (5, nx, ny), or the stamp is invalid.
        """
        c = codecs._local_values(local, self.shape)
        self._channels[...] = c
        return self._finish(bool(np.isfinite(c).all()), stamp_ns)


# ---------------------------------------------------------------------------------------------
# Clock, commands, odometry, L2 error
# ---------------------------------------------------------------------------------------------


class ClockWire:
    """The bytes of :func:`codecs.encode_clock` (rosgraph_msgs/Clock: a bare Time)."""

    padding: Final[tuple[int, ...]] = ()

    def encode(self, ns: int) -> bytes:
        """Serialize simulated time ``ns`` (integer ns). Raises: CodecError: an invalid stamp."""
        return _ENCAPSULATION + _STAMP.pack(*_stamp(ns))


def _twist_stamped(frame_id: str) -> tuple[_Template, int]:
    cdr = _Cdr()
    cdr.header(frame_id)
    at = cdr.put("ddd", 0.0, 0.0, 0.0)  # twist.linear
    cdr.put("ddd", 0.0, 0.0, 0.0)  # twist.angular
    return _Template(cdr), at


class CmdVelWire:
    """The bytes of :func:`codecs.encode_cmd_vel` with ``twist.angular.z`` set, any frame.

    A template is kept per frame id (the guidance uses ``map`` or the odometry's child frame).
    """

    _MAX_FRAMES: Final = 16

    def __init__(self) -> None:
        self._templates: dict[str, tuple[_Template, int]] = {}

    def padding(self, frame_id: str = Frames.MAP) -> tuple[int, ...]:
        """Offsets of the alignment padding for ``frame_id``."""
        return self._template(frame_id)[0].padding

    def _template(self, frame_id: str) -> tuple[_Template, int]:
        got = self._templates.get(frame_id) if type(frame_id) is str else None
        if got is None:
            if len(self._templates) >= self._MAX_FRAMES:
                self._templates.clear()
            got = self._templates[frame_id] = _twist_stamped(_frame(frame_id))
        return got

    def encode(self, vx: float, vy: float, stamp_ns: int, frame_id: str = Frames.MAP,
               angular_z: float = 0.0) -> bytes:
        """Serialize a velocity command: linear (vx, vy, 0) m/s and angular (0, 0, angular_z)
        rad/s, expressed in ``frame_id``.

        Raises:
            CodecError: ``frame_id`` is not a str, the stamp is invalid, vx or vy is not
                finite, or angular_z is not a number.
        """
        template, at = self._template(frame_id)
        sec, nanosec = _stamp(stamp_ns)
        lx = codecs._finite(vx, "cmd_vel vx")
        ly = codecs._finite(vy, "cmd_vel vy")
        wz = codecs._real(angular_z, "cmd_vel angular_z")
        buf = template.buf
        _STAMP.pack_into(buf, _STAMP_AT, sec, nanosec)
        _F64X2.pack_into(buf, at, lx, ly)
        _F64.pack_into(buf, at + 40, wz)  # angular.z: after linear (3) and angular.x, .y
        return bytes(buf)


class OdomWire:
    """The bytes of :func:`codecs.encode_odom` for one sensor (nav_msgs/Odometry, REP-105)."""

    def __init__(self, sensor: str) -> None:
        """Raises: InvalidNameError: ``sensor`` is not a valid name."""
        cdr = _Cdr()
        cdr.header(Frames.MAP)
        cdr.string(Frames.base_link(sensor))
        self._position_at = cdr.put("ddd", 0.0, 0.0, 0.0)  # pose.pose.position
        cdr.put("dddd", 0.0, 0.0, 0.0, 1.0)  # pose.pose.orientation: the identity
        cdr.put("d" * 36, *([0.0] * 36))  # pose.covariance
        self._linear_at = cdr.put("ddd", 0.0, 0.0, 0.0)  # twist.twist.linear
        cdr.put("ddd", 0.0, 0.0, 0.0)  # twist.twist.angular
        cdr.put("d" * 36, *([0.0] * 36))  # twist.covariance
        self.template = _Template(cdr)
        self.sensor = sensor

    @property
    def padding(self) -> tuple[int, ...]:
        """Offsets of the alignment padding (zero here, uninitialized in Fast-CDR's output)."""
        return self.template.padding

    def encode(self, x: float, y: float, vx: float, vy: float, stamp_ns: int) -> bytes:
        """Serialize the state: position (x, y) m, map-frame velocity (vx, vy) m/s.

        Raises:
            CodecError: the stamp is invalid, or a value is not finite.
        """
        sec, nanosec = _stamp(stamp_ns)
        px = codecs._finite(x, "odom x")
        py = codecs._finite(y, "odom y")
        lx = codecs._finite(vx, "odom vx")
        ly = codecs._finite(vy, "odom vy")
        buf = self.template.buf
        _STAMP.pack_into(buf, _STAMP_AT, sec, nanosec)
        _F64X2.pack_into(buf, self._position_at, px, py)
        _F64X2.pack_into(buf, self._linear_at, lx, ly)
        return bytes(buf)


class L2Wire:
    """The bytes of :func:`codecs.encode_l2` for one frame (geometry_msgs/Vector3Stamped)."""

    def __init__(self, frame_id: str = Frames.MAP) -> None:
        """Raises: CodecError: ``frame_id`` is not a str."""
        cdr = _Cdr()
        cdr.header(_frame(frame_id))
        self._vector_at = cdr.put("ddd", 0.0, 0.0, 0.0)
        self.template = _Template(cdr)

    @property
    def padding(self) -> tuple[int, ...]:
        """Offsets of the alignment padding (zero here, uninitialized in Fast-CDR's output)."""
        return self.template.padding

    def encode(self, stamp_ns: int, error: float, estimate_norm: float,
               truth_norm: float) -> bytes:
        """Serialize L2 norms (args as :func:`codecs.encode_l2`; inf and NaN accepted).

        Raises:
            CodecError: the stamp is invalid, or a value is negative or not a number.
        """
        sec, nanosec = _stamp(stamp_ns)
        e = codecs._norm(error, "l2 error")
        est = codecs._norm(estimate_norm, "l2 estimate_norm")
        truth = codecs._norm(truth_norm, "l2 truth_norm")
        buf = self.template.buf
        _STAMP.pack_into(buf, _STAMP_AT, sec, nanosec)
        _F64X3.pack_into(buf, self._vector_at, e, est, truth)
        return bytes(buf)
