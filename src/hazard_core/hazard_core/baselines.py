"""Baseline paths that use no information measure: ``policy: static`` and ``lawnmower``.

They are what an information-driven guidance must beat (issue 9, item 5): ``static`` keeps the
sensor where it starts; ``lawnmower`` sweeps the domain boustrophedon at v_max. Both accumulate
mass and die at m_max like the guided policies (the guidance runs their meters and mode
machines; :mod:`hazard_core.policy` says how their modes are reported).

Lawnmower path (interior sensor). The lanes run along x at the heights

    y_j = (j + 1/2) ly / n,   j = 0 .. n - 1,   n = ceil(ly / spacing),

so neighbouring lanes are ly / n <= spacing apart and each wall is ly / (2 n) <= spacing / 2
from its nearest lane: every point of the domain is within spacing / 2 of a lane, and each lane
runs from wall to wall. From its start the sensor moves along y to its nearest lane, sweeps
that lane towards the farther x-wall, steps to the next lane (towards the side with more
lanes), sweeps back, and so on; at the last lane it turns round in y and sweeps the lanes again
in reverse order, for ever. A top-edge sensor (which lives on y = ly) sweeps its edge from end
to end along x, a right-edge sensor its edge along y: that is their whole domain (Section IV).

Commands are per-axis velocities of at most v_max (m/s). The approach to a lane or a wall is
deadbeat, v = clip(d / dt, +-v_max) for a distance d left, so a kinematic vehicle lands on it
exactly and never pushes through a wall (the domain rule of :mod:`hazard_core.vehicle` never
has to cut a command). An inertial vehicle (time constant tau) gets the gain 1 / (2 tau) instead
of 1 / dt, starts a sweep once within 5 % of the spacing of its lane, and its y error is
corrected while it sweeps.

Default spacing 0.2 m (``guidance.lawnmower_spacing``): twice the default process
correlation length of the estimator (0.1 m), so no point is farther than one correlation length
from the path, i.e. every point is informed by some reading; on the paper's unit square it makes
5 lanes, one full sweep of 5 m of lane plus 0.8 m of turns, ~15.5 s at the paper's
v_max = 0.3736 m/s, so the 10 s run covers about two thirds of the domain. A finer spacing covers
less in the horizon; a coarser one leaves gaps wider than a correlation length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from hazard_core.errors import ScenarioError
from hazard_core.scenario import Domain


def _clip(v: float, v_max: float) -> float:
    return min(max(v, -v_max), v_max)


@dataclass
class LawnmowerState:
    """Where the sweep is: the target lane index, the lane step (+1 / -1) and the sweep
    direction along the lane (+1 / -1). Plain values, so it round-trips through JSON."""

    lane: int
    lane_step: int
    sweep: int

    def to_dict(self) -> dict[str, int]:
        return {"lane": self.lane, "lane_step": self.lane_step, "sweep": self.sweep}


class Lawnmower:
    """The boustrophedon sweep of one sensor (module docstring); :meth:`command` per step."""

    def __init__(self, domain: Domain, start: tuple[float, float], spacing: float,
                 v_max: float, dt: float, edge: str = "interior", *,
                 time_constant: float = 0.0,
                 key: str = "guidance.lawnmower_spacing") -> None:
        if not (math.isfinite(spacing) and spacing > 0.0):
            raise ScenarioError(key, spacing, "a finite spacing > 0 (m)")
        if not (v_max > 0.0 and dt > 0.0):
            raise ValueError(f"v_max = {v_max!r} and dt = {dt!r} must be > 0")
        if edge not in ("interior", "top", "right"):
            raise ValueError(f"edge {edge!r}: allowed interior, top, right")
        self.domain, self.spacing, self.v_max, self.dt, self.edge = domain, spacing, v_max, dt, edge
        x0, y0 = start
        lx, ly = domain.lx, domain.ly
        # lanes: along x for an interior sensor; a boundary sensor's single "lane" is its edge
        self.n_lanes = max(1, math.ceil(ly / spacing - 1e-12)) if edge == "interior" else 1
        self.tol = 1e-9 * max(lx, ly)
        # a kinematic vehicle lands on its lane exactly; an inertial one (time constant > 0)
        # approaches it with the gain 1 / (2 tau), and sweeps once within 5 % of the spacing
        self.gain = 1.0 / max(dt, 2.0 * time_constant)
        self.lane_tol = self.tol if time_constant <= 0.0 else 0.05 * min(spacing,
                                                                         ly / self.n_lanes)
        if edge == "right":  # sweeps along y, between y = 0 and ly
            sweep = 1 if ly - y0 >= y0 else -1
            self.state = LawnmowerState(0, 1, sweep)
            return
        sweep = 1 if lx - x0 >= x0 else -1
        if edge == "top":
            self.state = LawnmowerState(0, 1, sweep)
            return
        h = ly / self.n_lanes
        lane = min(max(int(y0 / h), 0), self.n_lanes - 1)
        above = self.n_lanes - 1 - lane
        step = 1 if above >= lane else -1
        if self.n_lanes == 1:
            step = 1
        self.state = LawnmowerState(lane, step, sweep)

    def lane_y(self, j: int) -> float:
        """Height (m) of lane j of an interior sensor."""
        return (j + 0.5) * self.domain.ly / self.n_lanes

    def _approach(self, d: float) -> float:
        return _clip(d * self.gain, self.v_max)

    def _next_lane(self) -> None:
        st = self.state
        if self.n_lanes > 1:
            nxt = st.lane + st.lane_step
            if not 0 <= nxt < self.n_lanes:
                st.lane_step = -st.lane_step
                nxt = st.lane + st.lane_step
            st.lane = nxt
        st.sweep = -st.sweep

    def command(self, x: float, y: float) -> tuple[float, float]:
        """The velocity command (m/s, map frame) at the sensor's pose (x, y) (m).

        Advances the sweep's state when a wall (end of lane) has been reached."""
        st, lx, ly = self.state, self.domain.lx, self.domain.ly
        if self.edge in ("top", "right"):
            pos, end = (x, lx) if self.edge == "top" else (y, ly)
            target = end if st.sweep > 0 else 0.0
            if abs(target - pos) <= self.tol:
                st.sweep = -st.sweep
                target = end if st.sweep > 0 else 0.0
            v = self._approach(target - pos)
            return (v, 0.0) if self.edge == "top" else (0.0, v)
        target_x = lx if st.sweep > 0 else 0.0
        dy = self.lane_y(st.lane) - y
        if abs(dy) <= self.lane_tol and abs(target_x - x) <= self.tol:
            self._next_lane()  # end of the lane: turn to the next one
            target_x = lx if st.sweep > 0 else 0.0
            dy = self.lane_y(st.lane) - y
        vy = self._approach(dy)
        vx = self._approach(target_x - x) if abs(dy) <= self.lane_tol else 0.0
        return vx, vy

    def restore(self, state: Any) -> None:
        """Resume from :meth:`LawnmowerState.to_dict` (raises ValueError if it does not fit)."""
        try:
            lane, step, sweep = int(state["lane"]), int(state["lane_step"]), int(state["sweep"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"lawnmower state lacks or mistypes {exc}") from None
        if not (0 <= lane < self.n_lanes and step in (-1, 1) and sweep in (-1, 1)):
            raise ValueError(f"lawnmower state {state!r} does not fit {self.n_lanes} lane(s)")
        self.state = LawnmowerState(lane, step, sweep)
