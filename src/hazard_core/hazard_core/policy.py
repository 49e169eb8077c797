"""Mixed guidance policies: modes (Tables I and II), directions (eqs. (10)-(11)), speed (13).

Everything here is a pure function of the mass, the gradient of the information measure and
the settings; the stateful part (the averse latch, event times) is :class:`ModeMachine`.

``policy: static | lawnmower`` are baselines whose path ignores the mode (the path logic is
:mod:`hazard_core.baselines`). Their mode machine still runs, on Table II's ternary bands, so a
baseline reports the same dose milestones (neutral at m_thresh - eps, averse at m_thresh + eps,
inoperative at m_max) as the ternary policy and a study compares first-averse times like for
like; only ``inoperative`` changes what a baseline does (it stops).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from enum import StrEnum

from hazard_core.mass import MassCurve, MassSegment
from hazard_core.scenario import GuidanceSpec


class Mode(StrEnum):
    """Guidance mode of one sensor."""

    SENSITIVE = "sensitive"
    NEUTRAL = "neutral"
    AVERSE = "averse"
    INOPERATIVE = "inoperative"


def binary_mode(m: float, m_thresh: float) -> Mode:
    """Table I: sensitive while m < m_thresh, averse from m >= m_thresh on.

    Table I is memoryless; the boundary case m = m_thresh counts as averse, as eq. (9) counts
    m = m_max as inoperative.
    """
    return Mode.SENSITIVE if m < m_thresh else Mode.AVERSE


def ternary_mode(m: float, previous: Mode, m_thresh: float, eps: float) -> Mode:
    """Table II with the averse latch: m_thresh - m > eps sensitive, m - m_thresh > eps averse,
    |m_thresh - m| <= eps neutral (both band edges are neutral). Once averse, always averse."""
    if previous is Mode.AVERSE or m - m_thresh > eps:
        return Mode.AVERSE
    if m_thresh - m > eps:
        return Mode.SENSITIVE
    return Mode.NEUTRAL


@dataclass(frozen=True)
class Event:
    """A mode change of one sensor at a located time t (s) with the mass m there."""

    t: float
    mode: Mode
    m: float


class ModeMachine:
    """The mode of one sensor, advanced step by step with event times located inside steps.

    ``binary`` follows Table I; ``ternary`` and the baselines (``static``, ``lawnmower``, whose
    modes are reported only: see the module docstring) follow Table II.
    """

    def __init__(self, spec: GuidanceSpec) -> None:
        self.spec = spec
        self.mode = Mode.SENSITIVE
        if spec.policy == "binary":
            self.levels: tuple[float, ...] = (spec.m_thresh,)
        else:
            self.levels = (spec.m_thresh - spec.eps, spec.m_thresh + spec.eps)

    def decide(self, m: float, previous: Mode) -> Mode:
        if previous is Mode.INOPERATIVE:
            return Mode.INOPERATIVE
        if self.spec.policy == "binary":
            return binary_mode(m, self.spec.m_thresh)
        return ternary_mode(m, previous, self.spec.m_thresh, self.spec.eps)

    def start(self, m: float) -> Mode:
        self.mode = self.decide(m, Mode.SENSITIVE)
        return self.mode

    def advance(self, seg: MassSegment | MassCurve, until: float | None = None) -> list[Event]:
        """Walk the mass curve of one step; ``until`` (offset) cuts it (the sensor died)."""
        end = seg.dt if until is None else until
        taus = sorted({t for lv in self.levels for t in seg.crossings(lv) if t <= end})
        events: list[Event] = []
        bounds = [0.0, *taus, end]
        for a, b in itertools.pairwise(bounds):
            if b <= a:
                continue
            new = self.decide(seg.at(0.5 * (a + b)), self.mode)
            if new is not self.mode:
                level = min(self.levels, key=lambda lv: abs(seg.at(a) - lv))
                events.append(Event(seg.t0 + a, new, level))
                self.mode = new
        if until is None:
            new = self.decide(seg.m1, self.mode)
            if new is not self.mode:
                events.append(Event(seg.t0 + seg.dt, new, seg.m1))
                self.mode = new
        return events

    def kill(self, t: float, m: float) -> Event:
        self.mode = Mode.INOPERATIVE
        return Event(t, Mode.INOPERATIVE, m)


def speed(m: float, m_max: float, v_max: float, alive: bool = True) -> float:
    """Eq. (13): v = 1_m (1 - m/m_max) v_max, kept in [0, v_max] (m can be < 0 if readings
    are negative, which would otherwise ask for more than v_max)."""
    if not alive:
        return 0.0
    return min(max(1.0 - m / m_max, 0.0), 1.0) * v_max


def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


def direction(gx: float, gy: float, law: str) -> tuple[float, float]:
    """Direction of a vector: per-axis signs (the paper's 2D simplification) or the unit vector
    of eq. (11). A zero (or non-finite) vector gives (0, 0), never NaN."""
    if not (math.isfinite(gx) and math.isfinite(gy)):
        return 0.0, 0.0
    if law == "sign":
        return _sign(gx), _sign(gy)
    norm = math.hypot(gx, gy)
    if not norm > 0.0:
        return 0.0, 0.0
    return gx / norm, gy / norm


def velocity_command(mode: Mode, grad: tuple[float, float], m: float, spec: GuidanceSpec,
                     v_max: float, edge: str = "interior") -> tuple[float, float]:
    """The commanded velocity (m/s, map frame) of eqs. (12)/(14) for one sensor.

    * sensitive: +N v(t) (up ``grad``, the gradient of the information measure: the error in
      the paper, :mod:`hazard_core.guidance` for the others); averse: -N v(t) (down it; with
      ``averse: hazard`` the guidance passes the estimate's gradient instead);
    * neutral, ``level_set``: along the unit tangent (-e_y, e_x) of the level set (for both
      direction laws: sign components would leave the level set); ``slow``:
      +N v(t) times ``neutral_speed_factor``;
    * inoperative: zero.

    N follows ``spec.direction``. Top-edge sensors move along x by e_x only and right-edge ones
    along y by e_y only (the x_T and y_R laws of Section III); on an edge there is no level set
    to follow (Section IV: 1D), so their neutral mode always slows down.
    """
    gx, gy = grad
    if mode is Mode.INOPERATIVE:
        return 0.0, 0.0
    v = speed(m, spec.m_max, v_max)
    if edge == "top":
        gy = 0.0
    elif edge == "right":
        gx = 0.0
    if mode is Mode.SENSITIVE:
        dx, dy = direction(gx, gy, spec.direction)
        return dx * v, dy * v
    if mode is Mode.AVERSE:
        dx, dy = direction(gx, gy, spec.direction)
        return -dx * v, -dy * v
    if spec.neutral == "level_set" and edge == "interior":
        # The unit tangent whatever the direction law: per-axis signs of the tangent would
        # have a component along the gradient and leave the level set.
        dx, dy = direction(-gy, gx, "unit")
        return dx * v, dy * v
    dx, dy = direction(gx, gy, spec.direction)
    f = spec.neutral_speed_factor
    return dx * v * f, dy * v * f
