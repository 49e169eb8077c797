"""Accumulated mass (eq. (8)), the indicator of eq. (9) and event times inside a step.

The mass is integrated with the trapezoidal rule on the readings at the step times, i.e. with
the reading linear in time between steps. Consistent with that, inside a step the mass is the
quadratic ``m(t0 + tau) = m0 + z0 tau + (z1 - z0) tau^2 / (2 dt)``, and an event (a threshold or
m_max crossed) is located at the exact root of that quadratic, not rounded to the step.
"""

from __future__ import annotations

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

    @staticmethod
    def mean(segments: list[MassSegment]) -> MassSegment:
        """The mean of several sensors' segments over the same step (collective mass)."""
        n = len(segments)
        s0 = segments[0]
        return MassSegment(s0.t0, s0.dt, sum(s.m0 for s in segments) / n,
                           sum(s.z0 for s in segments) / n, sum(s.z1 for s in segments) / n)


class ExposureMeter:
    """A sensor's accumulated mass m(t) = int_0^t Z dt (eq. (8)) and indicator (eq. (9)).

    Feed it every reading with :meth:`update`. Once m reaches m_max the sensor is inoperative
    (1_m = 0): :attr:`death_time` is the located crossing time and the mass stays at m_max. The
    reading that carries m over m_max is the sensor's last one.
    """

    def __init__(self, m_max: float, m0: float = 0.0) -> None:
        if not m_max > 0.0:
            raise ValueError(f"m_max = {m_max!r}: allowed > 0")
        self.m_max = float(m_max)
        self.m = float(m0)
        self.alive = self.m < self.m_max
        self.death_time: float | None = None if self.alive else 0.0
        self.last_t: float | None = None
        self.last_z = 0.0
        self.segment: MassSegment | None = None

    def update(self, t: float, z: float) -> MassSegment | None:
        """Add the reading z at time t (s). Returns the step's segment (None for the first
        reading or when already inoperative)."""
        if not self.alive:
            self.segment = None
            return None
        if self.last_t is None:
            self.last_t, self.last_z = t, z
            self.segment = None
            return None
        seg = MassSegment(self.last_t, t - self.last_t, self.m, self.last_z, z)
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
