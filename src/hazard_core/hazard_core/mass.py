"""Accumulated mass (eq. (8)), the indicator of eq. (9) and event times inside a step.

The mass is integrated with the trapezoidal rule on the readings at the step times, i.e. with
the reading linear in time between steps. Consistent with that, inside a step the mass is the
quadratic ``m(t0 + tau) = m0 + z0 tau + (z1 - z0) tau^2 / (2 dt)``, and an event (a threshold or
m_max crossed) is located at the exact root of that quadratic, not rounded to the step.

What a negative reading contributes (``guidance.dose``):

* ``signed`` (default, the paper reproduction): m = int Z dt as eq. (8) is written. The plain
  Galerkin field undershoots below zero near a plume (design.md 5), so a reading can be negative
  and the mass can fall, even below zero. This is the integral the paper's event times refer to.
* ``positive``: m = int max(Z, 0) dt. Z is a concentration (eq. (3)), so a negative value is a
  discretization artefact, not negative exposure, and the dose never falls. The integrand is the
  positive part of the same piecewise-linear reading, so a step whose readings change sign is
  split at the zero crossing tau_c = dt z0 / (z0 - z1) into two exact pieces (a
  :class:`MassCurve`), and event roots stay the exact roots of each piece.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MassSegment:
    """The mass over one step [t0, t0 + dt]: readings z0, z1 at its ends, m0 at its start."""

    t0: float
    dt: float
    m0: float
    z0: float
    z1: float

    @property
    def m1(self) -> float:
        return self.m0 + 0.5 * self.dt * (self.z0 + self.z1)

    def at(self, tau: float) -> float:
        """m(t0 + tau) for tau in [0, dt]."""
        return self.m0 + self.z0 * tau + (self.z1 - self.z0) * tau * tau / (2.0 * self.dt)

    def crossings(self, level: float) -> list[float]:
        """Offsets tau in (0, dt] where m(t0 + tau) = level, ascending."""
        if self.z0 * self.z1 >= 0.0:  # readings of one sign: m is monotone on the step
            lo, hi = sorted((self.m0, self.m1))
            if not lo <= level <= hi:
                return []
        a = (self.z1 - self.z0) / (2.0 * self.dt)
        b = self.z0
        c = self.m0 - level
        roots: list[float]
        if abs(a) * self.dt <= 1e-14 * max(abs(b), 1e-300):
            roots = [-c / b] if b != 0.0 else []
        else:
            disc = b * b - 4.0 * a * c
            if disc < 0.0:
                return []
            sq = math.sqrt(disc)
            q = -0.5 * (b + math.copysign(sq, b)) if b != 0.0 else -0.5 * sq
            roots = []
            if q != 0.0:
                roots.append(c / q)
            if a != 0.0:
                roots.append(q / a)
        tol = 1e-12 * self.dt
        return sorted({min(max(r, 0.0), self.dt) for r in roots if tol < r <= self.dt + tol})

    def reading(self, tau: float) -> float:
        """The linear reading z(t0 + tau) = z0 + (z1 - z0) tau / dt."""
        return self.z0 + (self.z1 - self.z0) * tau / self.dt

    def piece(self, a: float, b: float) -> MassSegment:
        """The same curve restricted to [t0 + a, t0 + b], 0 <= a < b <= dt."""
        z_a = self.z0 if a == 0.0 else self.reading(a)
        z_b = self.z1 if b == self.dt else self.reading(b)
        return MassSegment(self.t0 + a, b - a, self.m0 if a == 0.0 else self.at(a), z_a, z_b)

    def clipped(self) -> MassSegment | MassCurve:
        """The mass of the positive part max(z, 0) of this step's linear reading.

        Readings of one sign give one segment (itself, or a flat one when both are <= 0). A sign
        change gives a :class:`MassCurve` of two pieces split at tau_c = dt z0 / (z0 - z1): the
        linear reading down to 0 then a flat piece (z0 > 0 > z1), or flat then rising. Each
        piece is again a linear reading, so its roots stay exact.
        """
        z0, z1 = self.z0, self.z1
        if z0 >= 0.0 and z1 >= 0.0:
            return self
        if z0 <= 0.0 and z1 <= 0.0:
            return MassSegment(self.t0, self.dt, self.m0, 0.0, 0.0)
        tau = self.dt * z0 / (z0 - z1)  # in (0, dt): z0, z1 of strictly opposite signs
        if z0 > 0.0:
            first = MassSegment(self.t0, tau, self.m0, z0, 0.0)
            second = MassSegment(self.t0 + tau, self.dt - tau, first.m1, 0.0, 0.0)
        else:
            first = MassSegment(self.t0, tau, self.m0, 0.0, 0.0)
            second = MassSegment(self.t0 + tau, self.dt - tau, self.m0, 0.0, z1)
        return MassCurve((first, second))

    @staticmethod
    def mean(segments: list[MassSegment]) -> MassSegment:
        """The mean of several sensors' segments over the same step (collective mass)."""
        n = len(segments)
        s0 = segments[0]
        return MassSegment(s0.t0, s0.dt, sum(s.m0 for s in segments) / n,
                           sum(s.z0 for s in segments) / n, sum(s.z1 for s in segments) / n)


@dataclass(frozen=True)
class MassCurve:
    """The mass over one step made of consecutive :class:`MassSegment` pieces (the positive
    dose of a step whose reading changes sign). Same interface as a segment: offsets tau are
    from the step's start t0, over [0, dt]."""

    pieces: tuple[MassSegment, ...]

    @property
    def t0(self) -> float:
        return self.pieces[0].t0

    @property
    def dt(self) -> float:
        last = self.pieces[-1]
        return last.t0 + last.dt - self.t0

    @property
    def m0(self) -> float:
        return self.pieces[0].m0

    @property
    def m1(self) -> float:
        return self.pieces[-1].m1

    def _offsets(self) -> list[float]:
        t0 = self.t0
        return [p.t0 - t0 for p in self.pieces]

    def at(self, tau: float) -> float:
        """m(t0 + tau) for tau in [0, dt]."""
        offs = self._offsets()
        i = max(j for j, o in enumerate(offs) if o <= tau or j == 0)
        return self.pieces[i].at(min(max(tau - offs[i], 0.0), self.pieces[i].dt))

    def crossings(self, level: float) -> list[float]:
        """Offsets tau in (0, dt] where m(t0 + tau) = level, ascending (each piece's exact
        roots; a root on a piece boundary is counted once)."""
        out: list[float] = []
        for off, p in zip(self._offsets(), self.pieces, strict=True):
            for r in p.crossings(level):
                tau = off + r
                if not out or tau - out[-1] > 1e-12 * self.dt:
                    out.append(tau)
        return out

    @staticmethod
    def mean(curves: list[MassSegment | MassCurve]) -> MassSegment | MassCurve:
        """The mean of several sensors' mass curves over the same step (collective mass).

        All plain segments: exactly :meth:`MassSegment.mean`. Otherwise the step is cut at
        every piece boundary of every curve; on each cut every reading is linear, so the mean
        there is again a segment."""
        if all(isinstance(c, MassSegment) for c in curves):
            return MassSegment.mean([c for c in curves if isinstance(c, MassSegment)])
        dt = curves[0].dt
        cuts = sorted({0.0, dt, *(o for c in curves if isinstance(c, MassCurve)
                                  for o in c._offsets())})
        pieces = []
        for a, b in itertools.pairwise(cuts):
            if b <= a:
                continue
            parts = [_restrict(c, a, b) for c in curves]
            pieces.append(MassSegment.mean(parts))
        return MassCurve(tuple(pieces)) if len(pieces) > 1 else pieces[0]


def _restrict(curve: MassSegment | MassCurve, a: float, b: float) -> MassSegment:
    """The piece of ``curve`` over the offsets [a, b], which lie inside one of its pieces."""
    if isinstance(curve, MassSegment):
        return curve.piece(a, b)
    mid = 0.5 * (a + b)
    for off, p in zip(curve._offsets(), curve.pieces, strict=True):
        if off <= mid <= off + p.dt:
            return p.piece(min(max(a - off, 0.0), p.dt), min(b - off, p.dt))
    raise ValueError(f"offsets [{a}, {b}] are outside the step")  # unreachable for a cut


class ExposureMeter:
    """A sensor's accumulated mass m(t) = int_0^t Z dt (eq. (8)) and indicator (eq. (9)).

    Feed it every reading with :meth:`update`. Once m reaches m_max the sensor is inoperative
    (1_m = 0): :attr:`death_time` is the located crossing time and the mass stays at m_max. The
    reading that carries m over m_max is the sensor's last one.

    ``positive=False`` (``guidance.dose: signed``) integrates the reading as it is, so negative
    readings lower m (m may go below 0); ``positive=True`` (``dose: positive``) integrates
    max(Z, 0) exactly (see the module docstring), so m never falls. :attr:`last_z` is always
    the raw reading, as the next step's trapezoid (and its zero crossing) needs it.
    """

    def __init__(self, m_max: float, m0: float = 0.0, *, positive: bool = False) -> None:
        if not m_max > 0.0:
            raise ValueError(f"m_max = {m_max!r}: allowed > 0")
        self.m_max = float(m_max)
        self.positive = bool(positive)
        self.m = float(m0)
        self.alive = self.m < self.m_max
        self.death_time: float | None = None if self.alive else 0.0
        self.last_t: float | None = None
        self.last_z = 0.0
        self.segment: MassSegment | MassCurve | None = None

    def update(self, t: float, z: float) -> MassSegment | MassCurve | None:
        """Add the reading z at time t (s). Returns the step's mass curve (None for the first
        reading or when already inoperative): a :class:`MassSegment`, or with ``positive`` a
        :class:`MassCurve` for a step whose reading changes sign."""
        if not self.alive:
            self.segment = None
            return None
        if self.last_t is None:
            self.last_t, self.last_z = t, z
            self.segment = None
            return None
        raw = MassSegment(self.last_t, t - self.last_t, self.m, self.last_z, z)
        seg = raw.clipped() if self.positive else raw
        self.last_t, self.last_z = t, z
        self.segment = seg
        m1 = seg.m1
        if m1 >= self.m_max:
            hits = seg.crossings(self.m_max)
            tau = hits[0] if hits else seg.dt
            self.death_time = seg.t0 + tau
            self.alive = False
            self.m = self.m_max
        else:
            self.m = m1
        return seg

    def kill(self, t: float) -> None:
        """Mark inoperative at t without a located crossing (e.g. the sensor reported none)."""
        if self.alive:
            self.alive = False
            self.death_time = t

    @property
    def indicator(self) -> int:
        """1_m(t) of eq. (9)."""
        return 1 if self.alive else 0
