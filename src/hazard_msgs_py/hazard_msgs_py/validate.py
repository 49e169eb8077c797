"""What a node accepts from its subscriptions: every message is checked before it changes state.

Each ``check_*`` function decodes one message with :mod:`hazard_msgs_py.codecs` and checks it
against what the receiving node knows (:class:`Expected`: the scenario's grid, domain, time
step and sensors) and the stamps it can still use (:class:`Window`). It returns the decoded
value, or a :class:`Rejection`: a reason from :class:`Reasons` and a one-line detail naming the
field, its value and what was expected. The smaller ``*_problem`` functions return a Rejection
or None. Nothing here imports rclpy or calls ``rclpy.init()``; the nodes count and log what is
rejected (:mod:`hazard_msgs_py.node_status`) and drop the message.

Checks run in this order, so a message is counted under its first problem: it decodes
(malformed, size, non_finite), its frame, its content (geometry, non_finite values,
outside_domain, dead_sensor), then its stamp (off_grid, stale, future). The stamp comes last
because whether a stamp is stale depends on when the message arrives; a message with bad
content is counted as bad content whenever it arrives. :class:`SyncIntake`, the gate in front
of a node's stamp sync, adds flood before all of them (a per-topic rate limit,
:class:`FloodGate`, checked before decoding) and duplicate after them: a second message for a
topic and stamp the node still holds is rejected, so the first one stands.

Stamp window (:func:`window_after`): an observer or guidance input is stale at or before the
last stamp the node has processed, and in the future more than :data:`MAX_STEPS_AHEAD` steps
after the node's current time, the later of that last stamp and its sim clock (``/clock``,
when it runs with ``use_sim_time``). The bound is the ``max_ahead`` argument: the node setting
``max_steps_ahead``, 100 by default and :data:`LOCKSTEP_STEPS_AHEAD` (2) in ``hazard run``'s
lockstep. The plant is the time source: a command must be stamped exactly its current step
(:func:`window_at`).

Cost, measured on the paper scenario (2 cores): a few microseconds per message on top of
decoding. A field takes 32 us to decode and 4 us more to check, a measurement 10 us and 2 us
(with the stamp window), a command 2 us and 2 us. The flood gate adds about 2 us a message.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Final, Generic, Protocol, TypeVar

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import PointCloud2

from hazard_core.scenario import Scenario
from hazard_msgs_py import codecs
from hazard_msgs_py.codecs import CodecError, Command, FieldData, FloatArray, Measurement
from hazard_msgs_py.names import Frames
from hazard_msgs_py.poses import yaw_from_quaternion
from hazard_msgs_py.sync import StampSync

__all__ = [
    "LOCKSTEP_STEPS_AHEAD",
    "MAX_STEPS_AHEAD",
    "Expected",
    "FloodGate",
    "OdomPose",
    "Reasons",
    "Rejection",
    "SyncIntake",
    "Window",
    "check_command",
    "check_field",
    "check_in_window",
    "check_measurement",
    "check_odom",
    "check_reading",
    "decode_readings",
    "duplicate",
    "frame_problem",
    "grid_problem",
    "position_problem",
    "reading_problem",
    "stamp_problem",
    "values_problem",
    "window_after",
    "window_at",
]

MAX_STEPS_AHEAD: Final = 100
"""How many steps past its current time an observer or guidance input may be stamped, by
default (the node setting ``max_steps_ahead``).

In realtime, and when a bag is played into a node, the data run at their own pace: the
current time follows the sim clock, and the node can trail the data by several steps (a bag's
/clock may lag its data by a few steps too, as the recorder heard them); 100 steps (1 s of the
paper scenario) is ample slack, equals the history of the field writers (qos.FIELDS, depth
100), and bounds the observer's catch-up (it integrates across a gap step by step) to 100
steps. A message stamped further ahead (say t = 1e6 s) would otherwise complete a stamp and
make the node jump to it, dropping every real stamp before it as stale."""
LOCKSTEP_STEPS_AHEAD: Final = 2
"""The look-ahead a lockstep graph needs (``hazard run`` sets ``max_steps_ahead`` to it).

In lockstep an input is at most one step ahead of the last processed stamp: the plant
publishes t_k+1 only after the guidance's command for t_k, which needs the observer's error
at t_k. Two steps is what a restarted guidance needs: it resumes at the last step it saved,
which may be one before the last command it sent (it saves after publishing), while the
plant's history already holds the next step. A reading stamped further ahead is rejected as
future, so it cannot be taken before its legitimate publisher sends one for that stamp (the
real one would then be a duplicate)."""
FLOOD_BURST: Final = 2000
"""Messages a topic may bring at once (:class:`FloodGate`): twice the history of the lockstep
writers (qos.LOCKSTEP, depth 1000), which a node that joins late receives in one burst."""
FLOOD_PER_STEP: Final = 10
"""Messages per topic and step of the node's time (its last processed stamp, or the sim
clock when that is later) the gate lets through on top (the legitimate rate is one)."""
FLOOD_PER_S: Final = 200.0
"""Messages per topic and wall second it lets through while the node's time stands still,
so a legitimate message still gets in now and then during a flood."""

_BASE_LINK: Final = "/base_link"
_GRID_TOL: Final = 1e-9
"""Grid nodes may differ from the receiver's by this fraction of the domain length."""


class Reasons:
    """Why a message was rejected (the diagnostics count ``rejected_<reason>``)."""

    MALFORMED: Final = "malformed"
    """Cannot be decoded: PointCloud2 layout or field types, stamp fields out of range."""
    SIZE: Final = "size"
    """Wrong array size: a field grid that is not the scenario's, a measurement of != 1 point."""
    NON_FINITE: Final = "non_finite"
    """NaN or infinity where a number is required (a reading may be NaN: "no reading")."""
    GEOMETRY: Final = "geometry"
    """A field whose grid coordinates are not the scenario's nodes."""
    FRAME: Final = "frame"
    """A frame id that is not the one of the contract (``map``)."""
    UNKNOWN_SENSOR: Final = "unknown_sensor"
    """A frame id naming a sensor other than the topic's (``<other>/base_link``)."""
    OUTSIDE_DOMAIN: Final = "outside_domain"
    """A position outside [0, lx] x [0, ly], or an edge sensor off its edge."""
    DEAD_SENSOR: Final = "dead_sensor"
    """A finite reading from a sensor the node knows is inoperative (it only sends NaN)."""
    OFF_GRID: Final = "off_grid"
    """A stamp that is not a whole number of time steps, k dt."""
    STALE: Final = "stale"
    """A stamp the node has already processed (or, at the plant, before its current step)."""
    DUPLICATE: Final = "duplicate"
    """A second message for a stamp and topic the node already holds."""
    FUTURE: Final = "future"
    """A stamp too far after the node's current time (see :data:`MAX_STEPS_AHEAD`)."""
    FLOOD: Final = "flood"
    """More messages on a topic than its rate limit allows (:class:`FloodGate`); dropped
    before decoding."""
    ALL: Final = (MALFORMED, SIZE, NON_FINITE, GEOMETRY, FRAME, UNKNOWN_SENSOR, OUTSIDE_DOMAIN,
                  DEAD_SENSOR, OFF_GRID, STALE, DUPLICATE, FUTURE, FLOOD)


@dataclass(frozen=True, slots=True)
class Rejection:
    """Why one message was rejected: ``reason`` (one of :attr:`Reasons.ALL`) and a one-line
    ``detail`` naming the field, its value and what was expected."""

    reason: str
    detail: str

    def __str__(self) -> str:
        return f"{self.reason}: {self.detail}"


@dataclass(frozen=True, slots=True)
class Window:
    """The stamps (int ns, both ends inclusive) a node can use now."""

    first_ns: int
    last_ns: int


@dataclass(frozen=True, eq=False)
class Expected:
    """What the receiving node knows about the messages it may get.

    Attributes:
        dt_ns: the time step, integer ns; every stamp is k dt_ns.
        lx, ly: the domain [0, lx] x [0, ly], m.
        x_nodes: (nx + 1,) grid node x coordinates, m (a field's x must be these).
        y_nodes: (ny + 1,) grid node y coordinates, m.
        edges: sensor name -> edge ("interior", "top" or "right") of the scenario's sensors.
    """

    dt_ns: int
    lx: float
    ly: float
    x_nodes: FloatArray
    y_nodes: FloatArray
    edges: Mapping[str, str]
    x_bytes: bytes = field(init=False, repr=False)
    y_bytes: bytes = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Native float64 bytes, to compare a decoded grid with the expected one in ~0.3 us.
        object.__setattr__(self, "x_bytes", np.asarray(self.x_nodes, np.float64).tobytes())
        object.__setattr__(self, "y_bytes", np.asarray(self.y_nodes, np.float64).tobytes())

    @classmethod
    def from_scenario(cls, scenario: Scenario, x_nodes: FloatArray,
                      y_nodes: FloatArray) -> Expected:
        """From the node's scenario and its mesh nodes (``mesh.x_nodes``, ``mesh.y_nodes``)."""
        return cls(dt_ns=codecs.ns_from_seconds(scenario.time.dt), lx=scenario.domain.lx,
                   ly=scenario.domain.ly, x_nodes=np.asarray(x_nodes, np.float64),
                   y_nodes=np.asarray(y_nodes, np.float64),
                   edges={s.name: s.edge for s in scenario.sensors})

    @property
    def shape(self) -> tuple[int, int]:
        """(nx + 1, ny + 1): the node grid of a field."""
        return len(self.x_nodes), len(self.y_nodes)


# ---------------------------------------------------------------------------------------------
# Stamps
# ---------------------------------------------------------------------------------------------


def window_after(last_done_ns: int | None, dt_ns: int, now_ns: int = 0,
                 max_ahead: int = MAX_STEPS_AHEAD) -> Window:
    """Observer and guidance inputs: after the last processed stamp (from 0 if none), and at
    most ``max_ahead`` steps after the current time, max(last processed, ``now_ns``)."""
    done = -1 if last_done_ns is None else last_done_ns
    return Window(done + 1, max(done, now_ns, 0) + max_ahead * dt_ns)


def window_at(now_ns: int) -> Window:
    """Plant commands: exactly the current step (the plant is the time source, so nothing can
    be stamped after it, and a command for a step it has left comes too late)."""
    return Window(now_ns, now_ns)


def stamp_problem(stamp_ns: int, dt_ns: int, window: Window) -> Rejection | None:
    """off_grid unless a multiple of ``dt_ns``; stale before, future after ``window``."""
    if stamp_ns % dt_ns:
        return Rejection(Reasons.OFF_GRID,
                         f"stamp {stamp_ns} ns is not a multiple of the step dt = {dt_ns} ns")
    if stamp_ns < window.first_ns:
        return Rejection(Reasons.STALE, f"stamp {stamp_ns / 1e9:g} s (step {stamp_ns // dt_ns})"
                                        f" is before step {-(-window.first_ns // dt_ns)}, "
                                        "already processed")
    if stamp_ns > window.last_ns:
        return Rejection(Reasons.FUTURE, f"stamp {stamp_ns / 1e9:g} s (step {stamp_ns // dt_ns})"
                                         f" is after step {window.last_ns // dt_ns}, the latest "
                                         "usable now")
    return None


def duplicate(stamp_ns: int) -> Rejection:
    """A second message for a stamp already held (the first one is kept)."""
    return Rejection(Reasons.DUPLICATE, f"a message stamped {stamp_ns / 1e9:g} s is already held")


# ---------------------------------------------------------------------------------------------
# Content
# ---------------------------------------------------------------------------------------------


def frame_problem(frame_id: str, what: str, sensor: str | None = None) -> Rejection | None:
    """None for ``map``. A ``<name>/base_link`` naming another sensor than ``sensor`` is
    unknown_sensor; any other frame is frame."""
    if frame_id == Frames.MAP:
        return None
    if sensor is not None and frame_id.endswith(_BASE_LINK):
        owner = frame_id[: -len(_BASE_LINK)]
        if owner != sensor:
            return Rejection(Reasons.UNKNOWN_SENSOR, f"{what} frame_id {frame_id!r} names sensor "
                                                     f"{owner!r}, not {sensor!r}")
    return Rejection(Reasons.FRAME, f"{what} frame_id {frame_id!r}, expected {Frames.MAP!r}")


def position_problem(x: float, y: float, expected: Expected,
                     edge: str = "interior") -> Rejection | None:
    """non_finite, or outside_domain: (x, y) m outside [0, lx] x [0, ly], or an edge sensor
    off its edge (the plant projects a top sensor onto y = ly, a right one onto x = lx)."""
    if not (math.isfinite(x) and math.isfinite(y)):
        return Rejection(Reasons.NON_FINITE, f"position ({x!r}, {y!r}) is not finite")
    lx, ly = expected.lx, expected.ly
    if not (0.0 <= x <= lx and 0.0 <= y <= ly):
        return Rejection(Reasons.OUTSIDE_DOMAIN,
                         f"position ({x!r}, {y!r}) is outside [0, {lx!r}] x [0, {ly!r}]")
    if (edge == "top" and y != ly) or (edge == "right" and x != lx):
        side = f"y = ly = {ly!r}" if edge == "top" else f"x = lx = {lx!r}"
        return Rejection(Reasons.OUTSIDE_DOMAIN,
                         f"position ({x!r}, {y!r}) of a {edge}-edge sensor is not on {side}")
    return None


def reading_problem(value: float, operative: bool = True) -> Rejection | None:
    """non_finite for an infinite reading; dead_sensor for a finite one from an inoperative
    sensor. NaN is accepted: it is what a sensor sends once it is inoperative (no reading)."""
    if math.isinf(value):
        return Rejection(Reasons.NON_FINITE,
                         f"reading {value!r} is infinite (NaN is 'no reading', inf is not)")
    if not operative and not math.isnan(value):
        return Rejection(Reasons.DEAD_SENSOR,
                         f"finite reading {value!r} from an inoperative sensor (it sends NaN)")
    return None


def grid_problem(grid: FieldData, expected: Expected) -> Rejection | None:
    """size unless the grid is (nx + 1, ny + 1); geometry unless its nodes are the
    scenario's (within 1e-9 of the domain length)."""
    if grid.values.shape != expected.shape:
        return Rejection(Reasons.SIZE, f"grid of {grid.values.shape[0]} x "
                                       f"{grid.values.shape[1]} nodes, expected "
                                       f"{expected.shape[0]} x {expected.shape[1]}")
    for got, want, want_bytes, length, axis in (
            (grid.x_nodes, expected.x_nodes, expected.x_bytes, expected.lx, "x"),
            (grid.y_nodes, expected.y_nodes, expected.y_bytes, expected.ly, "y")):
        if got.tobytes() == want_bytes:  # the usual case: the same mesh code made both
            continue
        err = float(np.max(np.abs(got - want)))
        if not err <= _GRID_TOL * length:
            return Rejection(Reasons.GEOMETRY, f"grid {axis} nodes differ from the scenario's by "
                                               f"up to {err:.3g} m (nodes {got[0]:g}..{got[-1]:g}, "
                                               f"expected {want[0]:g}..{want[-1]:g})")
    return None


def values_problem(values: FloatArray, what: str) -> Rejection | None:
    """non_finite unless every value is finite."""
    finite = np.isfinite(values)
    if finite.all():
        return None
    return Rejection(Reasons.NON_FINITE, f"{what}: {int(values.size - finite.sum())} of "
                                         f"{values.size} values are not finite")


# ---------------------------------------------------------------------------------------------
# Whole messages
# ---------------------------------------------------------------------------------------------


def _cloud_failure(msg: PointCloud2, exc: CodecError, what: str) -> Rejection:
    """Classify a PointCloud2 the codec refused: malformed layout or stamp, non-finite
    numbers, or (fields) a point set that is not a tensor grid."""
    try:
        pts = codecs._points(msg)  # the codec's own layout check and zero-copy view
    except CodecError:
        return Rejection(Reasons.MALFORMED, f"{what}: {exc}")
    coords_finite = bool(np.isfinite(pts["x"]).all() and np.isfinite(pts["y"]).all())
    reading_finite = what != "measurement" or not bool(np.isinf(pts["value"]).any())
    if not (coords_finite and reading_finite):
        return Rejection(Reasons.NON_FINITE, f"{what}: {exc}")
    try:
        codecs.ns_from_stamp(msg.header.stamp)
    except CodecError:
        return Rejection(Reasons.MALFORMED, f"{what}: {exc}")
    return Rejection(Reasons.GEOMETRY if what != "measurement" else Reasons.MALFORMED,
                     f"{what}: {exc}")


def decode_one_point(msg: PointCloud2) -> Measurement | Rejection:
    """A measurement cloud decoded: exactly one point (size), a layout that decodes
    (malformed)."""
    if int(msg.height) * int(msg.width) != 1:
        return Rejection(Reasons.SIZE, f"measurement has {int(msg.height)} x {int(msg.width)} "
                                       "points, expected 1")
    try:
        return codecs.decode_measurement(msg)
    except CodecError as exc:
        return _cloud_failure(msg, exc, "measurement")


def check_measurement(msg: PointCloud2, expected: Expected, sensor: str, window: Window,
                      operative: bool = True) -> Measurement | Rejection:
    """A ``/<sensor>/measurement``: one point in ``map`` inside the domain (on its edge for an
    edge sensor), a finite or NaN reading (finite only while ``operative``), stamp in
    ``window``."""
    m = decode_one_point(msg)
    if isinstance(m, Rejection):
        return m
    return check_reading(m, expected, sensor, window, operative)


def decode_readings(msg: PointCloud2, sensors: int) -> list[Measurement] | Rejection:
    """A ``/plant/readings`` cloud decoded: one row of ``sensors`` points (size), a layout
    that decodes (malformed); each point is then checked as its sensor's measurement
    (:func:`check_reading`)."""
    if int(msg.height) != 1 or int(msg.width) != sensors:
        return Rejection(Reasons.SIZE, f"readings have {int(msg.height)} x {int(msg.width)} "
                                       f"points, expected 1 x {sensors} (one per sensor)")
    try:
        return codecs.decode_readings(msg)
    except CodecError as exc:
        return _cloud_failure(msg, exc, "readings")


def check_reading(m: Measurement, expected: Expected, sensor: str, window: Window,
                  operative: bool = True) -> Measurement | Rejection:
    """A decoded reading of ``sensor``, alone (:func:`check_measurement`) or in a batch:
    frame, position, value and stamp as :func:`check_measurement` says."""
    return (frame_problem(m.frame_id, "measurement", sensor)
            or position_problem(m.x, m.y, expected, expected.edges.get(sensor, "interior"))
            or reading_problem(m.value, operative)
            or stamp_problem(m.stamp_ns, expected.dt_ns, window)
            or m)


def check_field(msg: PointCloud2, expected: Expected, window: Window,
                what: str = "field") -> FieldData | Rejection:
    """A grid field (``/plant/field``, ``/observer/error``): the scenario's grid in ``map``,
    every value finite, stamp in ``window``."""
    got = (int(msg.width), int(msg.height))
    if got != expected.shape:
        return Rejection(Reasons.SIZE, f"{what} grid of {got[0]} x {got[1]} nodes, expected "
                                       f"{expected.shape[0]} x {expected.shape[1]}")
    try:
        f = codecs.decode_field(msg)
    except CodecError as exc:
        return _cloud_failure(msg, exc, what)
    return (frame_problem(f.frame_id, what)
            or grid_problem(f, expected)
            or values_problem(f.values, what)
            or stamp_problem(f.stamp_ns, expected.dt_ns, window)
            or f)


def check_command(msg: TwistStamped, expected: Expected, sensor: str,
                  window: Window) -> Command | Rejection:
    """A ``/<sensor>/cmd_vel``: a finite map-frame velocity (a frame naming another sensor's
    base_link is unknown_sensor), stamp in ``window``."""
    problem = frame_problem(str(msg.header.frame_id), "cmd_vel", sensor)
    if problem is not None:
        return problem
    vx, vy = float(msg.twist.linear.x), float(msg.twist.linear.y)
    if not (math.isfinite(vx) and math.isfinite(vy)):
        return Rejection(Reasons.NON_FINITE, f"cmd_vel linear ({vx!r}, {vy!r}) is not finite")
    try:
        cmd = codecs.decode_cmd_vel(msg, expected_frame=None)
    except CodecError as exc:
        return Rejection(Reasons.MALFORMED, f"cmd_vel: {exc}")
    return stamp_problem(cmd.stamp_ns, expected.dt_ns, window) or cmd


@dataclass(frozen=True, slots=True)
class OdomPose:
    """An external vehicle's odometry as the plant files it: ``stamp_ns`` (int ns, on the
    vehicle's clock), x, y (m) and yaw (rad) in the odometry frame."""

    stamp_ns: int
    x: float
    y: float
    yaw: float


def check_odom(msg: Odometry, frame: str, present_ns: int,
               tolerance_ns: int) -> OdomPose | Rejection:
    """An external vehicle's own ``<sensor>/odom`` (plant setting ``vehicles: external``):
    header.frame_id ``frame`` (the plant's ``odom_frame``), a finite pose (position x, y and
    the orientation quaternion; z, the twist and the covariances are not used, so not
    checked), and a stamp no later than ``present_ns`` + ``tolerance_ns``, both on the
    vehicle's clock (the plant's ``odom_time``). How old it may be is the pose history's rule
    (:mod:`hazard_msgs_py.poses`), not a rejection: an old sample still brackets old times."""
    frame_id = str(msg.header.frame_id)
    if frame_id != frame:
        return Rejection(Reasons.FRAME, f"odom frame_id {frame_id!r}, expected {frame!r} "
                                        "(the plant's odom_frame)")
    pos, q = msg.pose.pose.position, msg.pose.pose.orientation
    x, y = float(pos.x), float(pos.y)
    quat = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(v) for v in (x, y, *quat)):
        return Rejection(Reasons.NON_FINITE, f"odom position ({x!r}, {y!r}) or orientation "
                                             f"{quat!r} is not finite")
    try:
        stamp = codecs.ns_from_stamp(msg.header.stamp)
    except CodecError as exc:
        return Rejection(Reasons.MALFORMED, f"odom: {exc}")
    if stamp > present_ns + tolerance_ns:
        return Rejection(Reasons.FUTURE, f"odom stamp {_exact_s(stamp)} s is "
                                         f"{(stamp - present_ns) / 1e9:.3g} s after the "
                                         f"present {_exact_s(present_ns)} s (more than "
                                         f"odom_future_tolerance {tolerance_ns / 1e9:g} s)")
    return OdomPose(stamp, x, y, yaw_from_quaternion(*quat))


def _exact_s(ns: int) -> str:
    """Integer ns as exact decimal seconds (``1.2``, ``1797326455.383237321``): wall-clock
    stamps need all their digits."""
    sec, frac = divmod(ns, 1_000_000_000)
    return f"{sec}.{frac:09d}".rstrip("0").rstrip(".")


T = TypeVar("T")


def check_in_window(check: Callable[[Window], T | Rejection], last_done_ns: int | None,
                    dt_ns: int, now_ns: Callable[[], int],
                    max_ahead: int = MAX_STEPS_AHEAD) -> T | Rejection:
    """Run an observer or guidance ``check`` with :func:`window_after` of the last processed
    stamp (``max_ahead`` steps of look-ahead); only a future verdict is checked again against
    the node's current time ``now_ns()`` (its sim clock, 0 without one), which is read only
    then (2 us)."""
    got = check(window_after(last_done_ns, dt_ns, max_ahead=max_ahead))
    if isinstance(got, Rejection) and got.reason == Reasons.FUTURE:
        now = now_ns()
        if now > 0:
            got = check(window_after(last_done_ns, dt_ns, now, max_ahead))
    return got


class _Stamped(Protocol):
    @property
    def stamp_ns(self) -> int: ...  # read-only: the decoded messages are frozen dataclasses


S = TypeVar("S", bound=_Stamped)


class FloodGate:
    """A token bucket per topic, checked before a message is decoded: each topic holds up to
    ``burst`` tokens, gains ``per_step`` for every step the node's time advances
    (:meth:`reached`) and ``per_s`` per wall second, and each message takes one. A message that
    finds no token is rejected as flood. ``clock`` gives wall seconds (monotonic; injectable
    for tests).

    The gate bounds the work a flood can cause a node (a dropped message costs ~1 us instead
    of its decoding and checks) and counts it; it cannot tell a forged message from a real
    one (rclpy 7.1.6 gives a subscription callback no publisher GID), so it is no defence
    against a forger: the peer check (:mod:`hazard_msgs_py.peers`) is.
    """

    def __init__(self, burst: int = FLOOD_BURST, per_step: int = FLOOD_PER_STEP,
                 per_s: float = FLOOD_PER_S, clock: Callable[[], float] = time.monotonic) -> None:
        self.burst = float(burst)
        self.per_step = per_step
        self.per_s = per_s
        self._clock = clock
        self._tokens: dict[str, tuple[float, float]] = {}  # topic -> (tokens, at wall time)
        self.step = 0
        """The latest step of the node's time the gate has been told of."""

    def reached(self, step: int) -> None:
        """The node's time is at ``step``: every topic gains ``per_step`` tokens for each step
        since the latest one it was told of (a topic not seen yet starts with a full
        bucket). Cheap when nothing changed (one comparison)."""
        if step > self.step:
            add = (step - self.step) * self.per_step
            self.step = step
            self._tokens = {t: (min(n + add, self.burst), at)
                            for t, (n, at) in self._tokens.items()}

    def admit(self, topic: str) -> Rejection | None:
        """Take a token for one message on ``topic``: None, or a flood rejection."""
        now = self._clock()
        tokens, at = self._tokens.get(topic, (self.burst, now))
        tokens = min(tokens + (now - at) * self.per_s, self.burst)
        if tokens < 1.0:
            self._tokens[topic] = (tokens, now)
            return Rejection(Reasons.FLOOD, f"more than {self.burst:g} messages at once, "
                                            f"{self.per_step} per step or {self.per_s:g} per "
                                            "s on this topic")
        self._tokens[topic] = (tokens - 1.0, now)
        return None


class SyncIntake(Generic[S]):
    """The gate in front of an observer's or guidance's :class:`~hazard_msgs_py.sync.StampSync`:
    a message first passes the :class:`FloodGate` of its topic, then is checked in the stamp
    window of the sync's last completed stamp (:func:`check_in_window`, ``max_ahead`` steps of
    look-ahead); a second message for
    a (key, stamp) still held is a :func:`duplicate`, and a rejection goes to
    ``reject(topic, rejection)`` (the node's reporter) instead of the sync."""

    def __init__(self, sync: StampSync[S], dt_ns: int, now_ns: Callable[[], int],
                 reject: Callable[[str, Rejection], None],
                 flood: FloodGate | None = None, max_ahead: int = MAX_STEPS_AHEAD) -> None:
        self.sync = sync
        self.dt_ns = dt_ns
        self.now_ns = now_ns
        self.reject = reject
        self.max_ahead = max_ahead
        self.flood = flood if flood is not None else FloodGate()

    def offer(self, topic: str, key: str,
              check: Callable[[Window], S | Rejection]) -> S | None:
        """The accepted value (not yet filed: ``sync.add`` it), or None if it was rejected."""
        done = self.sync.last_done
        if done is not None:
            self.flood.reached(done // self.dt_ns)
        flood = self.flood.admit(topic)
        if flood is not None:  # the sim clock may be ahead of the last processed stamp
            now = self.now_ns()
            if now > 0:
                self.flood.reached(now // self.dt_ns)
                flood = self.flood.admit(topic)
        if flood is not None:
            self.reject(topic, flood)
            return None
        got = check_in_window(check, self.sync.last_done, self.dt_ns, self.now_ns,
                              self.max_ahead)
        if not isinstance(got, Rejection) and self.sync.holds(key, got.stamp_ns):
            got = duplicate(got.stamp_ns)
        if isinstance(got, Rejection):
            self.reject(topic, got)
            return None
        return got
