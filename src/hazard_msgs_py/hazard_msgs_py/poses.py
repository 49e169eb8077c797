"""A vehicle's pose history from its own odometry, asked for the pose at a given time.

With external vehicles (plant setting ``vehicles: external``) the plant does not move the
sensors: it samples its simulated field where each vehicle's odometry says the vehicle was at
the step's time. :class:`PoseHistory` keeps a bounded, stamp-ordered history of one vehicle's
planar poses (x, y, yaw) and answers :meth:`PoseHistory.at`. Pure Python: no rclpy, no
message packages (the plant node decodes ``nav_msgs/Odometry`` at the boundary,
:func:`hazard_msgs_py.validate.check_odom`).

Rules (t, stamps: integer ns on the vehicle's clock; poses in ``map``, m and rad):

* **Frame.** Samples come in the odometry frame (``odom_frame``) and are turned into ``map``
  on arrival by a fixed :class:`FrameOffset` (dx, dy, dyaw), the pose of the odometry frame
  in ``map``: ``p_map = R(dyaw) p_odom + (dx, dy)``, ``yaw_map = yaw_odom + dyaw``. A rigid
  transform commutes with linear interpolation, so interpolating in either frame is the same.
* **Inside the history** (oldest <= t <= newest): a sample stamped exactly t is returned as it
  is; otherwise x and y are linearly interpolated between the two samples around t,
  ``p = p0 + w (p1 - p0)`` with ``w = (t - t0) / (t1 - t0)``, and yaw along the shorter arc,
  ``yaw = wrap(yaw0 + w wrap(yaw1 - yaw0))``, wrap to [-pi, pi] (:func:`wrap_angle`).
* **After the newest sample** (t > newest): the newest pose is held while it is no older than
  the timeout, ``t - newest <= timeout_ns``; beyond that the answer is None (stale). Holding,
  not dead reckoning: a real vehicle's odometry always trails the present by its latency, and a
  held pose is one the vehicle reported, never one predicted past a wall.
* **Before the oldest sample** (t < oldest: no odometry yet, or t older than the kept
  history): None. A pose is never invented backwards.
* **Out of order** samples are filed at their place by stamp (a late one still serves later
  questions about its time). A **duplicate** stamp is refused (:meth:`PoseHistory.add` returns
  False): the first sample stands, as for every other input of the contract.
* **Bounded:** at most ``capacity`` samples; a new one evicts the oldest, and a sample older
  than every kept one when the history is full is refused (False).

Cost: ``add`` and ``at`` are a bisection on a list of at most ``capacity`` stamps.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from hazard_msgs_py.exceptions import HazardMsgsError

__all__ = ["DEFAULT_CAPACITY", "FrameOffset", "Pose2D", "PoseError", "PoseHistory",
           "wrap_angle", "yaw_from_quaternion"]

DEFAULT_CAPACITY: Final = 512
"""Samples a history keeps by default: 10 s of odometry at 50 Hz, far more than the timeout
and a realtime plant's lag (at most ``MAX_CATCH_UP`` steps) need."""


class PoseError(HazardMsgsError, ValueError):
    """A pose, stamp, offset or history setting that cannot be used (names it and what is
    allowed)."""


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped to [-pi, pi] (``math.remainder`` by 2 pi: exact)."""
    return math.remainder(angle, math.tau)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The heading (rad, [-pi, pi]) of a rotation given as a quaternion (x, y, z, w): the yaw
    of its ZYX Euler angles, ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))``. Scale-free (a
    non-unit quaternion gives the yaw of its normalized form) except for the all-zero one,
    which gives 0."""
    n2 = x * x + y * y + z * z + w * w
    if n2 == 0.0:
        return 0.0
    return math.atan2(2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z))


def _finite(value: float, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PoseError(f"{what} = {value!r}: allowed a finite number") from None
    if not math.isfinite(v):
        raise PoseError(f"{what} = {v!r}: allowed a finite number")
    return v


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose in ``map``: x, y (m) and yaw (rad, [-pi, pi], from the x axis)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True, slots=True)
class FrameOffset:
    """The fixed pose of the odometry frame in ``map``: origin (dx, dy) m, rotation dyaw rad.

    :meth:`to_map` turns an odometry-frame pose into a map pose. The identity (0, 0, 0) is
    the default: odometry already in ``map``.
    """

    dx: float = 0.0
    dy: float = 0.0
    dyaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("dx", "dy", "dyaw"):
            object.__setattr__(self, name, _finite(getattr(self, name), f"odom_offset {name}"))

    @classmethod
    def from_sequence(cls, values: Sequence[float], what: str = "odom_offset") -> FrameOffset:
        """From ``[dx, dy, dyaw]`` (m, m, rad), e.g. the plant's ``odom_offset`` parameter.

        Raises:
            PoseError: not three finite numbers (names ``what`` and the value).
        """
        vals = list(values)
        if len(vals) != 3 or any(isinstance(v, bool) for v in vals):
            raise PoseError(f"parameter '{what}' = {vals!r}: allowed [dx, dy, dyaw], three "
                            "finite numbers (m, m, rad)")
        try:
            return cls(*vals)
        except PoseError:
            raise PoseError(f"parameter '{what}' = {vals!r}: allowed [dx, dy, dyaw], three "
                            "finite numbers (m, m, rad)") from None

    @property
    def is_identity(self) -> bool:
        return self.dx == 0.0 and self.dy == 0.0 and self.dyaw == 0.0

    def to_map(self, x: float, y: float, yaw: float) -> Pose2D:
        """The map pose of the odometry-frame pose (x, y, yaw) (m, m, rad)."""
        if self.is_identity:
            return Pose2D(x, y, wrap_angle(yaw))
        c, s = math.cos(self.dyaw), math.sin(self.dyaw)
        return Pose2D(self.dx + c * x - s * y, self.dy + s * x + c * y,
                      wrap_angle(yaw + self.dyaw))


class PoseHistory:
    """One vehicle's recent poses by stamp (see the module docstring for the rules).

    Args:
        timeout_ns: how long (ns, >= 0) the newest pose is held after its stamp.
        offset: the odometry frame's pose in ``map`` (default: odometry is in ``map``).
        capacity: the most samples kept (>= 2).

    Raises:
        PoseError: a negative timeout or a capacity below 2.
    """

    def __init__(self, timeout_ns: int, offset: FrameOffset | None = None,
                 capacity: int = DEFAULT_CAPACITY) -> None:
        if isinstance(timeout_ns, bool) or not isinstance(timeout_ns, int) or timeout_ns < 0:
            raise PoseError(f"timeout_ns = {timeout_ns!r}: allowed an integer >= 0")
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 2:
            raise PoseError(f"capacity = {capacity!r}: allowed an integer >= 2")
        self.timeout_ns = timeout_ns
        self.offset = offset if offset is not None else FrameOffset()
        self.capacity = capacity
        self._stamps: list[int] = []
        self._poses: list[Pose2D] = []

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def oldest_ns(self) -> int | None:
        """The oldest kept stamp (ns), None when empty."""
        return self._stamps[0] if self._stamps else None

    @property
    def newest_ns(self) -> int | None:
        """The newest stamp (ns), None when empty."""
        return self._stamps[-1] if self._stamps else None

    def add(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """File the odometry-frame pose (x, y m, yaw rad) stamped ``stamp_ns`` (int ns >= 0),
        turned into ``map`` by :attr:`offset`. Returns False, keeping the history as it was,
        for a duplicate stamp or a sample older than all of a full history.

        Raises:
            PoseError: a stamp that is not an integer >= 0, or a non-finite value.
        """
        if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, int) or stamp_ns < 0:
            raise PoseError(f"stamp_ns = {stamp_ns!r}: allowed an integer >= 0 (ns)")
        pose = self.offset.to_map(_finite(x, "x"), _finite(y, "y"), _finite(yaw, "yaw"))
        stamps = self._stamps
        if stamps and stamp_ns > stamps[-1]:  # the usual case: in order
            i = len(stamps)
        else:
            i = bisect.bisect_left(stamps, stamp_ns)
            if i < len(stamps) and stamps[i] == stamp_ns:
                return False
        if len(stamps) >= self.capacity:
            if i == 0:
                return False
            del stamps[0]
            del self._poses[0]
            i -= 1
        stamps.insert(i, stamp_ns)
        self._poses.insert(i, pose)
        return True

    def age_ns(self, t_ns: int) -> int | None:
        """How old the newest sample is at ``t_ns`` (``t_ns - newest``, negative when it is
        later than t); None when empty."""
        return None if not self._stamps else t_ns - self._stamps[-1]

    def at(self, t_ns: int) -> Pose2D | None:
        """The map pose at ``t_ns``: interpolated inside the history, the newest held for up
        to the timeout after it, None when stale, before the oldest sample, or empty."""
        stamps = self._stamps
        if not stamps or t_ns < stamps[0]:
            return None
        if t_ns >= stamps[-1]:
            return self._poses[-1] if t_ns - stamps[-1] <= self.timeout_ns else None
        i = bisect.bisect_left(stamps, t_ns)
        if stamps[i] == t_ns:
            return self._poses[i]
        t0, t1 = stamps[i - 1], stamps[i]
        p0, p1 = self._poses[i - 1], self._poses[i]
        w = (t_ns - t0) / (t1 - t0)
        return Pose2D(p0.x + w * (p1.x - p0.x), p0.y + w * (p1.y - p0.y),
                      wrap_angle(p0.yaw + w * wrap_angle(p1.yaw - p0.yaw)))
