"""Topic names, frame ids, message type names and health modes: the names of the contract.

:class:`Topics` gives each topic's name as it resolves in the root namespace (``/plant/field``):
the name bags, tests and the README use. Nodes create their endpoints with
:meth:`Topics.relative` (``plant/field``), so a graph started under a namespace
(``-r __ns:=/robot1``, ``hazard run --namespace robot1``) has its own ``/robot1/plant/field``,
and remapping is done with ROS remapping rules, not by editing code. Only ``/clock`` and
``/diagnostics`` stay absolute, by ROS convention; graphs that share a domain and a partition
keep their sim times apart by remapping ``/clock`` (``-r /clock:=/robot1/clock``, which
``hazard run --namespace`` does) and tell their statuses on ``/diagnostics`` apart by the
namespace prefix of the status names (:func:`status_prefix`). Per-sensor names are built from a
sensor name that must be a single ROS name token, ``[A-Za-z][A-Za-z0-9_]*`` (e.g. ``"s1"``,
``"uav_2"``).

This module is pure Python: it imports neither ``rclpy`` nor any message package.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Final

from hazard_msgs_py.exceptions import InvalidNameError

__all__ = ["Frames", "Modes", "MsgTypes", "Topics", "status_prefix", "validate_namespace",
           "validate_sensor_name"]

_TOKEN_RULE: Final = "must match [A-Za-z][A-Za-z0-9_]* (a ROS name token)"
_TOKEN_RE: Final = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def validate_sensor_name(sensor: str) -> str:
    """Return ``sensor`` unchanged if it is a valid sensor name.

    Raises:
        InvalidNameError (a ValueError): ``sensor`` is not a ``str`` or does not match
            ``[A-Za-z][A-Za-z0-9_]*``; the message names the value and the rule.
    """
    if not isinstance(sensor, str):
        raise InvalidNameError(sensor, f"must be a str, got {type(sensor).__name__}")
    if _TOKEN_RE.fullmatch(sensor) is None:
        raise InvalidNameError(sensor, _TOKEN_RULE)
    return sensor


_NAMESPACE_RULE: Final = ("must be '/' or '/'-separated tokens matching [A-Za-z][A-Za-z0-9_]* "
                         "(e.g. 'robot1' or '/fleet/robot1')")


def validate_namespace(namespace: str) -> str:
    """The absolute form of a ROS namespace: ``"robot1"`` -> ``"/robot1"``, ``""`` or ``"/"``
    -> ``"/"``.

    Raises:
        InvalidNameError (a ValueError): not a str, or a token that is not a ROS name token.
    """
    if not isinstance(namespace, str):
        raise InvalidNameError(namespace, f"must be a str, got {type(namespace).__name__}",
                               "namespace")
    tokens = namespace.strip("/").split("/") if namespace.strip("/") else []
    if any(_TOKEN_RE.fullmatch(t) is None for t in tokens) or "//" in namespace:
        raise InvalidNameError(namespace, _NAMESPACE_RULE, "namespace")
    return "/" + "/".join(tokens)


def status_prefix(namespace: str) -> str:
    """What a graph under ``namespace`` puts before its status names on ``/diagnostics``:
    ``""`` in the root namespace (the names of every earlier bag), ``"robot1/"`` under
    ``/robot1``."""
    ns = validate_namespace(namespace)
    return "" if ns == "/" else ns[1:] + "/"


class Frames:
    """Frame ids (REP-105). All positions and velocities of the contract are in :attr:`MAP`."""

    MAP: Final = "map"
    """World frame of the domain [0, 1] x [0, 1]; x, y in metres (domain units), z = 0."""

    @staticmethod
    def base_link(sensor: str) -> str:
        """Body frame of a vehicle, ``"<sensor>/base_link"`` (the Odometry child frame)."""
        return f"{validate_sensor_name(sensor)}/base_link"


class Topics:
    """Absolute topic names. Message types are listed in :class:`MsgTypes`."""

    CLOCK: Final = "/clock"
    """Simulated time published by the plant (``rosgraph_msgs/msg/Clock``)."""
    PLANT_FIELD: Final = "/plant/field"
    """True field u(t_k) on the grid (``sensor_msgs/msg/PointCloud2``, organized)."""
    PLANT_READINGS: Final = "/plant/readings"
    """Every sensor's reading of step k in one message (``sensor_msgs/msg/PointCloud2``, one
    point per sensor in the scenario's order, the layout of ``<sensor>/measurement``): the
    lockstep path of a plant with ``readings`` batch or both (hazard run), which its observer
    and guidance take with ``intake`` batch. The per-sensor topics stay the contract."""
    OBSERVER_ESTIMATE: Final = "/observer/estimate"
    """Estimated field u_hat(t_k) (``sensor_msgs/msg/PointCloud2``, organized)."""
    OBSERVER_ERROR: Final = "/observer/error"
    """Estimation error e = u - u_hat at t_k (``sensor_msgs/msg/PointCloud2``, organized)."""
    OBSERVER_VARIANCE: Final = "/observer/variance"
    """The estimate's error variance sigma^2 at t_k and the covariances of each node with its
    neighbours (``sensor_msgs/msg/PointCloud2``, organized: ``value`` = variance, then
    ``cov_x``, ``cov_y``, ``cov_xy``, ``cov_yx``); published when the estimator tracks a
    covariance (a Kalman filter, or a truth-free guidance measure)."""
    OBSERVER_L2_ERROR: Final = "/observer/l2_error"
    """L2 norms at t_k (``geometry_msgs/msg/Vector3Stamped``): x = ||u - u_hat||,
    y = ||u_hat||, z = ||u||, all L2(Omega) norms."""
    DIAGNOSTICS: Final = "/diagnostics"
    """Sensor health (``diagnostic_msgs/msg/DiagnosticArray``), one status per sensor."""

    ABSOLUTE: Final = (CLOCK, DIAGNOSTICS)
    """The topics that stay absolute under a namespace, by ROS convention."""

    @staticmethod
    def relative(name: str) -> str:
        """The name a node creates its endpoint with: ``"/plant/field"`` -> ``"plant/field"``
        (resolved in the node's namespace); ``/clock`` and ``/diagnostics`` stay absolute."""
        return name if name in Topics.ABSOLUTE or not name.startswith("/") else name[1:]

    @staticmethod
    def in_namespace(name: str, namespace: str) -> str:
        """The absolute name of topic ``name`` (as :class:`Topics` gives it) for a graph under
        ``namespace``: ``("/plant/field", "/robot1")`` -> ``"/robot1/plant/field"``. Without
        remapping; /clock and /diagnostics are unchanged."""
        ns = validate_namespace(namespace)
        if name in Topics.ABSOLUTE or ns == "/":
            return name
        return ns + "/" + Topics.relative(name)

    @staticmethod
    def cmd_vel(sensor: str) -> str:
        """``"/<sensor>/cmd_vel"``: commanded map-frame velocity (TwistStamped, m/s)."""
        return f"/{validate_sensor_name(sensor)}/cmd_vel"

    @staticmethod
    def odom(sensor: str) -> str:
        """``"/<sensor>/odom"``: vehicle pose and velocity in the map frame (Odometry)."""
        return f"/{validate_sensor_name(sensor)}/odom"

    @staticmethod
    def measurement(sensor: str) -> str:
        """``"/<sensor>/measurement"``: the reading at the sensor's position (PointCloud2)."""
        return f"/{validate_sensor_name(sensor)}/measurement"

    @staticmethod
    def sensor_of(name: str) -> tuple[str, str] | None:
        """``"/<sensor>/<kind>"`` -> (sensor, kind) for kind cmd_vel, odom or measurement."""
        m = _SENSOR_TOPIC_RE.fullmatch(name)
        return (m.group(1), m.group(2)) if m else None

    @staticmethod
    def contract_name(name: str) -> str | None:
        """The topic of the contract that absolute ``name`` is, under whatever namespace:
        ``"/robot1/observer/error"`` -> ``"/observer/error"``, ``"/robot1/clock"`` (a remapped
        clock) -> ``"/clock"``; None for a name that is no topic of the contract."""
        parts = name.split("/")
        for i in range(1, len(parts)):
            tail = "/" + "/".join(parts[i:])
            if tail in _FIXED_TYPES or tail == Topics.PLANT_READINGS or Topics.sensor_of(tail):
                return tail
        return None

    @staticmethod
    def type_of(name: str) -> str | None:
        """The type (``pkg/msg/Type``) of a topic of the contract, under any namespace
        (:meth:`contract_name`), None for any other."""
        base = Topics.contract_name(name)
        if base is None:
            return None
        if base in _FIXED_TYPES:
            return _FIXED_TYPES[base]
        if base == Topics.PLANT_READINGS:
            return MsgTypes.MEASUREMENT
        per_sensor = Topics.sensor_of(base)
        return _SENSOR_TYPES[per_sensor[1]] if per_sensor else None

    @staticmethod
    def graph(sensors: Sequence[str], variance: bool = False,
              batch: bool = False) -> dict[str, str]:
        """Every topic of the graph with these sensors -> its type (``pkg/msg/Type``): what a
        recorder of a whole run subscribes to (``observer/variance`` with ``variance``, when
        the estimator tracks a covariance; ``plant/readings`` with ``batch``)."""
        out = dict(_FIXED_TYPES)
        if not variance:
            del out[Topics.OBSERVER_VARIANCE]
        if batch:
            out[Topics.PLANT_READINGS] = MsgTypes.MEASUREMENT
        for s in sensors:
            for kind in (Topics.measurement(s), Topics.odom(s), Topics.cmd_vel(s)):
                out[kind] = _SENSOR_TYPES[kind.rsplit("/", 1)[1]]
        return out


class MsgTypes:
    """ROS type names (``pkg/msg/Type``) used on the topics, e.g. for bag metadata."""

    CLOCK: Final = "rosgraph_msgs/msg/Clock"
    FIELD: Final = "sensor_msgs/msg/PointCloud2"
    MEASUREMENT: Final = "sensor_msgs/msg/PointCloud2"
    L2_ERROR: Final = "geometry_msgs/msg/Vector3Stamped"
    CMD_VEL: Final = "geometry_msgs/msg/TwistStamped"
    ODOM: Final = "nav_msgs/msg/Odometry"
    DIAGNOSTICS: Final = "diagnostic_msgs/msg/DiagnosticArray"


class Modes:
    """Health modes of a sensor (design.md section 1, paper Tables I and II)."""

    SENSITIVE: Final = "sensitive"
    """Information-sensitive: m_thresh - m > eps; moves up the error gradient."""
    NEUTRAL: Final = "neutral"
    """Information-neutral: abs(m - m_thresh) <= eps."""
    AVERSE: Final = "averse"
    """Information-averse (latched): m - m_thresh > eps; moves down the error gradient."""
    INOPERATIVE: Final = "inoperative"
    """m >= m_max: the sensor stops and gives no more readings."""
    ALL: Final = (SENSITIVE, NEUTRAL, AVERSE, INOPERATIVE)


_FIXED_TYPES: Final = {
    Topics.CLOCK: MsgTypes.CLOCK, Topics.PLANT_FIELD: MsgTypes.FIELD,
    Topics.OBSERVER_ESTIMATE: MsgTypes.FIELD, Topics.OBSERVER_ERROR: MsgTypes.FIELD,
    Topics.OBSERVER_VARIANCE: MsgTypes.FIELD,
    Topics.OBSERVER_L2_ERROR: MsgTypes.L2_ERROR, Topics.DIAGNOSTICS: MsgTypes.DIAGNOSTICS,
}
_SENSOR_TYPES: Final = {"measurement": MsgTypes.MEASUREMENT, "odom": MsgTypes.ODOM,
                        "cmd_vel": MsgTypes.CMD_VEL}
_SENSOR_TOPIC_RE: Final = re.compile(r"/([A-Za-z][A-Za-z0-9_]*)/(cmd_vel|odom|measurement)")
