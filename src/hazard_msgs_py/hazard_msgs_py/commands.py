"""Safe velocity commands: from hazard_core's world-frame command to what a vehicle takes.

Pure Python and numpy-free arithmetic on floats (no rclpy, no message packages), like
nav2_simple_commander's geometry helpers: the guidance node converts messages at its boundary
and calls these functions once per sensor and step. Issue 10, point 4.

Frames and units: world frame ``map`` is ENU (x east, y north, yaw counter-clockwise from the
x axis), positions in m (the domain [0, lx] x [0, ly]), velocities in m/s, yaw in rad,
angular rates in rad/s, dt in s. The body frame ``base_link`` is FLU (x forward, y left).

The pipeline of one command (:meth:`CommandShaper.shape`), in this order:

1. **Speed limit** (:func:`speed_limit`): each axis saturated at the vehicle's ``v_max``
   (scenario ``sensors.<s>.vehicle.v_max``), exactly as ``hazard_core.vehicle`` saturates a
   command: the paper's vehicles move "with a maximum speed in each direction", and eq. (13)
   sets each axis's speed, so the per-axis box is the paper's limit (a norm limit would change
   every diagonal command of the sign law and the graph would no longer equal the core).
2. **Geofence** (:func:`geofence_clip`): the command is clipped so that the position after dt
   stays in the rectangle (default the domain), axis by axis.
3. **Frame** (:func:`world_to_body`): ``command_frame: map`` leaves the world velocity as it
   is (ArduPilot's ``/ap/cmd_vel``, MAVROS); ``base_link`` rotates it into the body frame by
   the odometry yaw.
4. **Kind** (:func:`unicycle`): ``vehicle_kind: unicycle`` turns the desired velocity into
   ``linear.x`` and ``angular.z`` for a differential-drive base (Nav2, ros2_control's
   diff_drive_controller); such a command is in the body frame by nature, so unicycle needs
   ``command_frame: base_link``.

With the defaults (map, holonomic, geofence = the domain) every stage is the identity, bit for
bit, for a command that keeps the vehicle inside the domain, so the lockstep graph still equals
the in-process core; a command that would leave it is clipped to the position the core's
vehicle projects onto (``hazard_core.vehicle``: the same end point for a kinematic vehicle).

PX4 (px4_msgs is not installable here; these are plain data, shaped like its messages):
:func:`px4_velocity_setpoint` maps an ENU world velocity to a ``px4_msgs/TrajectorySetpoint``
in NED with NaN for the fields PX4 must not control, :func:`px4_offboard_mode` gives the
matching ``px4_msgs/OffboardControlMode``, and :class:`OffboardHeartbeat` says when the next
OffboardControlMode is due. PX4's offboard mode (docs.px4.io, "Offboard Mode"): the external
controller must stream a 2 Hz "proof of life" (OffboardControlMode or a setpoint) for more
than a second before offboard is entered, and PX4 leaves offboard if it comes slower than
2 Hz; "setting a value to NaN means the state should not be controlled" (TrajectorySetpoint).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

from hazard_msgs_py.exceptions import HazardMsgsError
from hazard_msgs_py.poses import wrap_angle

__all__ = [
    "COMMAND_FRAMES",
    "VEHICLE_KINDS",
    "CommandError",
    "CommandShaper",
    "Geofence",
    "OffboardControlMode",
    "OffboardHeartbeat",
    "TrajectorySetpoint",
    "UnicycleGains",
    "VehicleCommand",
    "body_to_world",
    "check_input_timeout",
    "enu_to_ned",
    "geofence_clip",
    "px4_offboard_mode",
    "px4_velocity_setpoint",
    "speed_limit",
    "timestamp_us",
    "unicycle",
    "world_to_body",
    "yaw_enu_to_ned",
]

COMMAND_FRAMES: Final = ("map", "base_link")
"""Allowed ``command_frame`` values: world frame ``map`` (ENU) or the body frame."""
VEHICLE_KINDS: Final = ("holonomic", "unicycle")
"""Allowed ``vehicle_kind`` values: a holonomic velocity or (linear.x, angular.z)."""


class CommandError(HazardMsgsError, ValueError):
    """A command setting or argument that cannot be used: names it, its value and what is
    allowed (the guidance turns it into one line and exit code 2)."""


def _finite(value: float, what: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise CommandError(f"{what} = {v!r}: allowed a finite number")
    return v


def check_input_timeout(timeout_s: float, dt_s: float, what: str = "input_timeout") -> float:
    """The guidance's ``input_timeout`` (s): 0 (off) or more than the step ``dt_s`` (s). An
    input comes once a step, so in lockstep the newest estimate is up to one step old while
    the next step's /clock is in; a timeout of at most dt would stop a healthy run.

    Raises:
        CommandError: negative, not finite, or in (0, dt].
    """
    t = float(timeout_s)
    if not math.isfinite(t) or t < 0.0 or 0.0 < t <= dt_s:
        raise CommandError(f"parameter '{what}' = {timeout_s!r}: allowed 0 (off) or more than "
                           f"time.dt = {dt_s:g} s")
    return t


# ---------------------------------------------------------------------------------------------
# 1. Speed limit
# ---------------------------------------------------------------------------------------------


def speed_limit(vx: float, vy: float, v_max: float) -> tuple[float, float]:
    """Each axis of the world velocity (vx, vy) (m/s) saturated at ``v_max`` (m/s, > 0): the
    same rule as ``hazard_core.vehicle.Vehicle.step``; a non-finite component becomes 0 (no
    motion on an axis whose command is not a number). Returns the arguments themselves when
    they are within the limit (bit for bit)."""
    vm = float(v_max)
    x = 0.0 if not math.isfinite(vx) else min(max(vx, -vm), vm)
    y = 0.0 if not math.isfinite(vy) else min(max(vy, -vm), vm)
    return x, y


# ---------------------------------------------------------------------------------------------
# 2. Geofence
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Geofence:
    """An axis-aligned rectangle [xmin, xmax] x [ymin, ymax] in ``map`` (m), xmin < xmax and
    ymin < ymax, all finite."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float

    def __post_init__(self) -> None:
        vals = [self.xmin, self.ymin, self.xmax, self.ymax]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                   for v in vals) or not (self.xmin < self.xmax and self.ymin < self.ymax):
            raise CommandError(f"geofence {vals!r}: allowed [xmin, ymin, xmax, ymax], finite, "
                               "with xmin < xmax and ymin < ymax (m)")
        for name in ("xmin", "ymin", "xmax", "ymax"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @classmethod
    def of_domain(cls, lx: float, ly: float) -> Geofence:
        """The domain [0, lx] x [0, ly] (m)."""
        return cls(0.0, 0.0, lx, ly)

    @classmethod
    def from_sequence(cls, values: Sequence[Any], lx: float, ly: float,
                      what: str = "geofence") -> Geofence:
        """The ``geofence`` setting: ``[]`` is the domain [0, lx] x [0, ly]; otherwise
        ``[xmin, ymin, xmax, ymax]`` (m), a valid rectangle inside the domain (a fence outside
        it would keep the vehicles where the model has no field).

        Raises:
            CommandError: names ``what``, the value and the allowed form.
        """
        vals = list(values)
        if not vals:
            return cls.of_domain(lx, ly)
        allowed = (f"allowed [] (the domain) or [xmin, ymin, xmax, ymax] with 0 <= xmin < xmax "
                   f"<= {lx:g} and 0 <= ymin < ymax <= {ly:g} (m, inside the domain)")
        if len(vals) != 4:
            raise CommandError(f"parameter '{what}' = {vals!r}: {allowed}")
        try:
            fence = cls(*vals)
        except (CommandError, TypeError):
            raise CommandError(f"parameter '{what}' = {vals!r}: {allowed}") from None
        if fence.xmin < 0.0 or fence.ymin < 0.0 or fence.xmax > lx or fence.ymax > ly:
            raise CommandError(f"parameter '{what}' = {vals!r}: {allowed}")
        return fence

    def as_list(self) -> list[float]:
        return [self.xmin, self.ymin, self.xmax, self.ymax]


def _clip_axis(p: float, v: float, lo: float, hi: float, dt: float) -> float:
    if p > hi:  # outside: only back toward the inside
        v = min(v, 0.0)
    elif p < lo:
        v = max(v, 0.0)
    q = p + v * dt
    if q > hi and v > 0.0:
        return (hi - p) / dt
    if q < lo and v < 0.0:
        return (lo - p) / dt
    return v


def geofence_clip(x: float, y: float, vx: float, vy: float, dt: float,
                  fence: Geofence) -> tuple[float, float]:
    """The world velocity (vx, vy) (m/s) clipped so that the position (x, y) (m, ``map``)
    held for ``dt`` (s, > 0) stays inside ``fence``.

    Rule, for each axis on its own (so a vehicle driven into a wall slides along it, as
    ``hazard_core.vehicle`` projects a position onto the domain): with p the position, v the
    velocity and [lo, hi] the fence on that axis,

    * inside (lo <= p <= hi): if p + v dt > hi the velocity becomes (hi - p) / dt, if
      p + v dt < lo it becomes (lo - p) / dt (the vehicle stops at the edge in one step);
      otherwise it is returned unchanged, bit for bit;
    * outside (p > hi, or p < lo): only motion back toward the inside is kept (v <= 0 above
      hi, v >= 0 below lo; the other sign becomes 0), clipped as above at the far edge.

    Raises:
        CommandError: x, y not finite or dt not positive (vx, vy: apply :func:`speed_limit`
            first, which maps a non-finite component to 0).
    """
    _finite(x, "position x")
    _finite(y, "position y")
    if not (math.isfinite(dt) and dt > 0.0):
        raise CommandError(f"dt = {dt!r}: allowed a finite number > 0 (s)")
    return (_clip_axis(x, vx, fence.xmin, fence.xmax, dt),
            _clip_axis(y, vy, fence.ymin, fence.ymax, dt))


# ---------------------------------------------------------------------------------------------
# 3. Frames
# ---------------------------------------------------------------------------------------------


def world_to_body(vx: float, vy: float, yaw: float) -> tuple[float, float]:
    """A ``map`` (ENU) velocity (vx, vy) (m/s) in the body frame ``base_link`` of a vehicle
    with heading ``yaw`` (rad from the map x axis, counter-clockwise): R(yaw)^T v, i.e.
    (cos yaw vx + sin yaw vy, -sin yaw vx + cos yaw vy)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * vx + s * vy, -s * vx + c * vy


def body_to_world(bx: float, by: float, yaw: float) -> tuple[float, float]:
    """The inverse of :func:`world_to_body`: R(yaw) b, a body velocity in ``map`` (m/s)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * bx - s * by, s * bx + c * by


# ---------------------------------------------------------------------------------------------
# 4. Unicycle
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class UnicycleGains:
    """Gains of :func:`unicycle`: k_v (dimensionless, on the speed along the heading), k_w
    (1/s, on the heading error in rad) and the turn-rate limit w_max (rad/s); each > 0."""

    k_v: float = 1.0
    k_w: float = 2.0
    w_max: float = 1.5

    def __post_init__(self) -> None:
        for name, key in (("k_v", "unicycle_k_v"), ("k_w", "unicycle_k_w"),
                          ("w_max", "unicycle_w_max")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > 0.0):
                raise CommandError(f"parameter '{key}' = {v!r}: allowed a finite number > 0")
            object.__setattr__(self, name, float(v))


def unicycle(vx: float, vy: float, yaw: float, gains: UnicycleGains,
             v_max: float) -> tuple[float, float]:
    """The (linear.x m/s, angular.z rad/s) of a differential-drive base with heading ``yaw``
    (rad) that follows the desired ``map`` velocity (vx, vy) (m/s).

        v = clip(k_v (vx cos yaw + vy sin yaw), 0, v_max)
        w = clip(k_w wrap(atan2(vy, vx) - yaw), -w_max, w_max),   wrap to [-pi, pi]

    and (0, 0) for a zero desired velocity. Forward only (v >= 0), by choice: the base drives
    along its heading at the desired velocity's component on it, and turns toward the desired
    direction; a direction more than 90 degrees off gives v = 0 and a turn in place (Nav2's
    rotate-to-heading behaviour) instead of reversing, so the heading loop never changes sign
    and the vehicle faces where it goes (a forward-facing gas inlet does too).
    """
    if vx == 0.0 and vy == 0.0:
        return 0.0, 0.0
    v = gains.k_v * (vx * math.cos(yaw) + vy * math.sin(yaw))
    v = min(max(v, 0.0), float(v_max))
    w = gains.k_w * wrap_angle(math.atan2(vy, vx) - yaw)
    w = min(max(w, -gains.w_max), gains.w_max)
    return v, w


# ---------------------------------------------------------------------------------------------
# The pipeline
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class VehicleCommand:
    """What goes into a ``geometry_msgs/TwistStamped``: ``twist.linear.x, .y`` (m/s) and
    ``twist.angular.z`` (rad/s), expressed in ``frame`` (``map`` or ``base_link``)."""

    linear_x: float
    linear_y: float
    angular_z: float
    frame: str

    @property
    def is_zero(self) -> bool:
        return self.linear_x == 0.0 and self.linear_y == 0.0 and self.angular_z == 0.0


@dataclass(frozen=True)
class CommandShaper:
    """The guidance's command settings, validated (:meth:`from_settings`), and the pipeline
    of the module docstring (:meth:`shape`)."""

    fence: Geofence
    frame: str = "map"
    kind: str = "holonomic"
    gains: UnicycleGains = field(default_factory=UnicycleGains)

    def __post_init__(self) -> None:
        if self.frame not in COMMAND_FRAMES:
            raise CommandError(f"parameter 'command_frame' = {self.frame!r}: allowed "
                               + ", ".join(COMMAND_FRAMES))
        if self.kind not in VEHICLE_KINDS:
            raise CommandError(f"parameter 'vehicle_kind' = {self.kind!r}: allowed "
                               + ", ".join(VEHICLE_KINDS))
        if self.kind == "unicycle" and self.frame != "base_link":
            raise CommandError(f"parameter 'vehicle_kind' = 'unicycle' needs parameter "
                               f"'command_frame' = 'base_link', got {self.frame!r} (linear.x "
                               "and angular.z are body-frame commands)")

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any], lx: float, ly: float) -> CommandShaper:
        """From the guidance node settings ``command_frame``, ``vehicle_kind``,
        ``unicycle_k_v``, ``unicycle_k_w``, ``unicycle_w_max`` and ``geofence``, for the
        domain [0, lx] x [0, ly] (m).

        Raises:
            CommandError: one line naming the parameter, its value and what is allowed.
        """
        return cls(fence=Geofence.from_sequence(settings["geofence"], lx, ly),
                   frame=str(settings["command_frame"]), kind=str(settings["vehicle_kind"]),
                   gains=UnicycleGains(settings["unicycle_k_v"], settings["unicycle_k_w"],
                                       settings["unicycle_w_max"]))

    @property
    def needs_heading(self) -> bool:
        """Whether :meth:`shape` needs the odometry yaw (base_link or unicycle)."""
        return self.frame == "base_link"

    def zero(self) -> VehicleCommand:
        """The explicit stop, in this shaper's frame."""
        return VehicleCommand(0.0, 0.0, 0.0, self.frame)

    def shape(self, vx: float, vy: float, *, x: float, y: float, yaw: float | None,
              dt: float, v_max: float) -> VehicleCommand:
        """The core's world command (vx, vy) (m/s, ``map``) for a vehicle at (x, y) (m,
        ``map``) with heading ``yaw`` (rad; None: no odometry yet), held for ``dt`` (s), with
        per-axis limit ``v_max`` (m/s): speed limit, geofence, frame, kind (module
        docstring). Without a heading a base_link command is the zero: no heading, no
        motion.

        Raises:
            CommandError: x, y not finite, or dt not positive.
        """
        cx, cy = speed_limit(vx, vy, v_max)
        cx, cy = geofence_clip(x, y, cx, cy, dt, self.fence)
        if self.frame == "map":
            return VehicleCommand(cx, cy, 0.0, "map")
        if yaw is None or not math.isfinite(yaw):
            return self.zero()
        if self.kind == "unicycle":
            v, w = unicycle(cx, cy, yaw, self.gains, v_max)
            return VehicleCommand(v, 0.0, w, "base_link")
        bx, by = world_to_body(cx, cy, yaw)
        return VehicleCommand(bx, by, 0.0, "base_link")


# ---------------------------------------------------------------------------------------------
# PX4
# ---------------------------------------------------------------------------------------------

_NAN3: Final = (math.nan, math.nan, math.nan)


def enu_to_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """A world vector from ENU (x east, y north, z up) to NED (north, east, down):
    (x_ned, y_ned, z_ned) = (y_enu, x_enu, -z_enu). The same for positions and velocities."""
    return y, x, -z


def yaw_enu_to_ned(yaw: float) -> float:
    """A heading from ENU (rad from east, counter-clockwise) to NED (rad from north,
    clockwise): wrap(pi/2 - yaw_enu), in [-pi, pi]."""
    return wrap_angle(math.pi / 2.0 - yaw)


def timestamp_us(stamp_ns: int) -> int:
    """A PX4 ``timestamp`` (uint64 microseconds) from a ROS time in integer ns (floor)."""
    if stamp_ns < 0:
        raise CommandError(f"stamp {stamp_ns} ns: allowed >= 0 (PX4 timestamps are uint64)")
    return stamp_ns // 1000


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """The fields of ``px4_msgs/msg/TrajectorySetpoint`` (NED local frame): timestamp (us
    since system start), position (m), velocity (m/s), acceleration (m/s^2), jerk (m/s^3),
    yaw (rad, -pi..pi), yawspeed (rad/s); NaN = not controlled."""

    timestamp: int
    position: tuple[float, float, float] = _NAN3
    velocity: tuple[float, float, float] = _NAN3
    acceleration: tuple[float, float, float] = _NAN3
    jerk: tuple[float, float, float] = _NAN3
    yaw: float = math.nan
    yawspeed: float = math.nan


@dataclass(frozen=True, slots=True)
class OffboardControlMode:
    """The fields of ``px4_msgs/msg/OffboardControlMode``: which setpoint kind the external
    controller sends (here velocity only)."""

    timestamp: int
    position: bool = False
    velocity: bool = True
    acceleration: bool = False
    attitude: bool = False
    body_rate: bool = False
    thrust_and_torque: bool = False
    direct_actuator: bool = False


def px4_velocity_setpoint(vx: float, vy: float, vz: float, stamp_us: int,
                          yaw: float | None = None) -> TrajectorySetpoint:
    """A velocity-only TrajectorySetpoint from an ENU world velocity (vx, vy, vz) (m/s):
    velocity = :func:`enu_to_ned` (vx, vy, vz); position, acceleration and jerk NaN (not
    controlled); yaw NaN unless an ENU heading ``yaw`` (rad) is given
    (:func:`yaw_enu_to_ned`); yawspeed NaN. ``stamp_us``: :func:`timestamp_us`.

    Raises:
        CommandError: a velocity component is not finite (NaN would mean "not controlled").
    """
    v = enu_to_ned(_finite(vx, "vx"), _finite(vy, "vy"), _finite(vz, "vz"))
    return TrajectorySetpoint(timestamp=int(stamp_us), velocity=v,
                              yaw=math.nan if yaw is None else yaw_enu_to_ned(yaw))


def px4_offboard_mode(stamp_us: int) -> OffboardControlMode:
    """The OffboardControlMode that goes with :func:`px4_velocity_setpoint`: velocity True,
    every other kind False."""
    return OffboardControlMode(timestamp=int(stamp_us))


class OffboardHeartbeat:
    """When the next OffboardControlMode is due, so that it goes out at more than 2 Hz.

    Call :meth:`due` from a timer or the setpoint loop with the current time (int ns, one
    monotonic clock): it returns True, and counts the heartbeat as sent, at the first call
    and whenever ``period_s`` has passed since the last heartbeat. The gap between two
    heartbeats is then at most ``period_s`` plus the caller's own tick, so the caller's tick
    must be shorter than 0.5 s - ``period_s``. ``period_s`` in (0, 0.5): PX4 leaves offboard
    below 2 Hz; the default 0.1 s (10 Hz) is what PX4's ROS 2 offboard example streams.
    """

    MAX_PERIOD_S: Final = 0.5

    def __init__(self, period_s: float = 0.1) -> None:
        if not (math.isfinite(period_s) and 0.0 < period_s < self.MAX_PERIOD_S):
            raise CommandError(f"heartbeat period {period_s!r} s: allowed (0, 0.5) s (PX4 "
                               "leaves offboard when OffboardControlMode comes slower than "
                               "2 Hz)")
        self.period_ns = round(period_s * 1e9)
        self._last_ns: int | None = None

    @property
    def last_ns(self) -> int | None:
        """When the last heartbeat was due (ns), None before the first."""
        return self._last_ns

    def due(self, now_ns: int) -> bool:
        """True (and the heartbeat counts as sent at ``now_ns``) if one is due now."""
        if self._last_ns is None or now_ns - self._last_ns >= self.period_ns:
            self._last_ns = now_ns
            return True
        return False
