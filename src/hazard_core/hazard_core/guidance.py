"""Guidance of all sensors: accumulated mass, mode machine, and velocity commands.

Per step and sensor: the reading updates the sensor's :class:`ExposureMeter` (eq. (8), with
``guidance.dose`` signed or positive); the mode machine walks the step's mass curve and records
located events (Tables I/II, Def. 3, eq. (9)); the gradient of an information measure q at the
sensor's pose gives the direction (eqs. (10)-(12), (14)) and eq. (13) the speed. With
``mass_coupling: collective`` the modes follow the sensors' mean mass (the collective
accumulated measurements of [14]); speed and death stay per sensor.

The information measure q (``guidance.information``) replaces the error e of Tables I-II:
information-sensitive climbs grad q, neutral follows its level set (or slows down, per
``guidance.neutral``), averse descends it.

* ``error``: q = e = u - u_hat, the paper's rule. It needs the true field u, which only a
  simulated plant has: it is the oracle, not a guidance a vehicle can run.
* ``variance``: q = sigma^2(x) = phi(x)^T P phi(x), the estimate's error variance (the
  estimator's own prediction of e^2). Climbing it sends the sensor where the estimate is least
  certain, where a reading removes the most uncertainty at that point.
* ``gain``: q = h P M P h^T / (h P h^T + R), h = phi(x)^T, R = noise^2: how much a reading at x
  would lower the integrated variance tr(M P) (the A-optimal criterion). Unlike sigma^2 it
  counts what a reading there teaches about the points around it (through P's correlations),
  and it saturates where the reading noise dominates. R is floored at the Kalman filter's own
  floor :data:`hazard_core.kalman.R_FLOOR` (1e-6 u^2, a std of 1e-3 u), so the measure is the
  reduction the filter's update would really make, and the ratio stays finite where
  h P h^T -> 0 (at a Dirichlet wall) with a noise of 0.
* ``weighted`` (ours): q = gain(x) (1 + u_hat+(x) / s(x)), u_hat+ = max(u_hat, 0) and
  s(x) = sqrt(sigma^2(x) + R), the standard deviation of the reading predicted at x (the
  innovation's). In a linear Kalman filter P does not depend on the readings, so ``variance``
  and ``gain`` are blind to the data: they steer the same way whatever the plume does. The
  error the estimator makes comes from the source it does not model, and it lives where the
  plume is; u_hat+ points there. The weight is 1 + the signal-to-noise ratio of a reading at x:
  the gain counts as it is where nothing is seen (u_hat ~ 0) and more where the estimate sees
  plume above its own uncertainty, so the sensor prefers informative places inside the plume;
  an averse sensor descends the same q, out of the plume too. Scale-free and local: no new
  parameter, s > 0 always (R >= the floor above). Measured against the others at equal
  estimator (Kalman, reduced covariance, reading noise 0.01, positive dose, the paper's mesh
  and 10 s; the paper scenario and 15 random plumes: source centre U(0.2, 0.9) x U(0.1, 0.8),
  width U(0.08, 0.25), amplitude U(15, 45), decay U(0.1, 0.6), start U(0.1, 0.9)^2): the
  time-mean L2 error paired against the oracle (``error`` guidance, same estimator) had a
  median of 0.934 (95 % bootstrap 0.90-1.00), against gain 0.990, variance 1.020, static 1.014
  and lawnmower 1.048; its median dose m(T) / m_max was 0.43 (oracle 0.38, gain 0.30, variance
  0.26, lawnmower 0.19, static 0.11). So it is the most accurate and neither baseline
  dominates it, but it pays in dose. A small sample; the policy study (``hazard_core.compare``)
  is the judge.

``guidance.averse: hazard`` makes an averse sensor descend grad u_hat, the estimated
concentration, instead of grad q: aversion to the hazard itself, which lowers the dose.

The gradient of q for ``variance``, ``gain``, ``weighted`` (and of u_hat for ``hazard`` with
them) is averaged over the sensor's footprint, a disc of radius rho around the pose
(:func:`footprint_gradient`), never taken at the point. sigma^2 has a local maximum at every mesh
node (phi^T P phi is a convex combination of correlated nodal variances, smaller between the
nodes), so the pointwise gradient points at the nearest node from every side and the sign law
parks the sensor on it (38 % of the runs of the issue's reference experiment). The disc average
is the gradient of q smoothed at the scale of a cell: with rho = 1.13 h (h the larger cell side)
the disc's transfer function 2 J1(k rho) / (k rho) nearly vanishes (< 0.8 %) at the node-scale
wavenumbers k = 2 pi / h and 2 pi sqrt(2) / h, so only the large-scale trend of q is followed.
With ``information: error`` the gradient stays the paper's (``guidance.gradient``: element or
smoothed), bit for bit.

``policy: static | lawnmower`` are baselines (:mod:`hazard_core.baselines`): their commands
ignore q and the mode, but their meters, modes (reported on Table II's bands) and events run
like everyone's, and they stop at m_max.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hazard_core.arraytypes import FloatArray
from hazard_core.baselines import Lawnmower
from hazard_core.covariance import CovarianceView
from hazard_core.galerkin import TensorMesh
from hazard_core.kalman import R_FLOOR
from hazard_core.mass import ExposureMeter, MassCurve, MassSegment
from hazard_core.policy import Event, Mode, ModeMachine, velocity_command
from hazard_core.scenario import Scenario, SensorSpec

FOOTPRINT_RADIUS_CELLS = 1.13
"""Default footprint radius in cells: the first rho / h where the disc average's transfer
function 2 J1(k rho) / (k rho) is below 0.8 % at both node-scale wavenumbers (module docstring)."""
FOOTPRINT_POINTS = 16
"""Points on the footprint's circle (trapezoid rule in angle)."""
TRUTH_FREE = ("variance", "gain", "weighted")
BASELINES = ("static", "lawnmower")

_ANGLES = 2.0 * math.pi * (np.arange(FOOTPRINT_POINTS) + 0.5) / FOOTPRINT_POINTS
_COS: list[float] = np.cos(_ANGLES).tolist()
_SIN: list[float] = np.sin(_ANGLES).tolist()


def footprint_gradient(value: Callable[[float, float], float], x: float, y: float,
                       radius: float, lx: float, ly: float) -> tuple[float, float]:
    """The gradient of a scalar field q averaged over the disc of ``radius`` (m) at (x, y).

    By the divergence theorem the mean of grad q over a disc D of radius rho is
    (1 / (pi rho^2)) times the boundary integral of q n ds, i.e. (1 / (pi rho)) int_0^2pi
    q(x + rho n(theta)) n(theta) dtheta: only values of q are needed, so it holds across the
    element edges where q has a kink and its pointwise gradient jumps. The angle integral is the
    trapezoid rule on :data:`FOOTPRINT_POINTS` points (offset by half a step, so no point lies
    on a mesh line through a node-centred sensor). A circle point outside [0, lx] x [0, ly]
    takes the value at its projection onto the rectangle (q extended constantly along the
    wall's normal), so the average is defined at a wall too. ``value(x, y)`` is q at a point
    of the domain. A non-finite q anywhere, or radius 0, gives (0, 0) (then the command is
    zero): never NaN. Units: q's per m.
    """
    if not radius > 0.0:
        return 0.0, 0.0
    gx = gy = 0.0
    for c, s in zip(_COS, _SIN, strict=True):
        px = min(max(x + radius * c, 0.0), lx)
        py = min(max(y + radius * s, 0.0), ly)
        q = value(px, py)
        gx += q * c
        gy += q * s
    scale = 2.0 / (FOOTPRINT_POINTS * radius)  # (1 / (pi rho)) * (2 pi / n)
    gx, gy = gx * scale, gy * scale
    if not (math.isfinite(gx) and math.isfinite(gy)):
        return 0.0, 0.0
    return gx, gy


@dataclass(frozen=True)
class SensorHealth:
    """Health of one sensor after a step (masses in reading units x s)."""

    name: str
    mode: Mode
    mass: float
    m_thresh: float
    m_max: float

    @property
    def life_left(self) -> float:
        return max(0.0, 1.0 - self.mass / self.m_max)


@dataclass(frozen=True)
class GuidanceOutput:
    """Commands (N, 2) m/s (map frame), health per sensor and the events of this step."""

    k: int
    t: float
    commands: FloatArray
    health: tuple[SensorHealth, ...]
    events: tuple[tuple[str, Event], ...]
    gradients: FloatArray


def _key(scenario: Scenario, spec: SensorSpec, name: str) -> str:
    """The dotted key a sensor's guidance entry ``name`` came from (its own or the global)."""
    own = scenario.source.get("sensors", {}).get(spec.name, {}).get("guidance", {})
    return f"sensors.{spec.name}.guidance.{name}" if name in own else f"guidance.{name}"


class Guidance:
    """Mixed guidance for every sensor of a scenario (module docstring).

    ``footprint`` (m) is the radius of the disc the truth-free measures' gradients are averaged
    over; None: :data:`FOOTPRINT_RADIUS_CELLS` cells; 0: the pointwise gradient (the failure
    mode the average avoids, kept for comparison).
    Raises ScenarioError (naming the key) for a combination it cannot run:
    ``gradient: smoothed`` with a truth-free measure (the footprint average replaces it).
    """

    def __init__(self, scenario: Scenario, mesh: TensorMesh | None = None, *,
                 footprint: float | None = None) -> None:
        self.scenario = scenario
        dom, msh = scenario.domain, scenario.mesh
        dirichlet = frozenset(s for s, b in scenario.boundary.items() if b.kind == "dirichlet")
        self.mesh = mesh or TensorMesh(dom.lx, dom.ly, msh.nx, msh.ny, dirichlet)
        sensors = scenario.sensors
        self.meters = [ExposureMeter(s.guidance.m_max, positive=s.guidance.dose == "positive")
                       for s in sensors]
        self.machines = [ModeMachine(s.guidance) for s in sensors]
        self.events: dict[str, list[Event]] = {s.name: [] for s in sensors}
        self.collective = scenario.guidance.mass_coupling == "collective"
        self.k = -1
        self.footprint = (FOOTPRINT_RADIUS_CELLS * max(self.mesh.hx, self.mesh.hy)
                          if footprint is None else float(footprint))
        if not (math.isfinite(self.footprint) and self.footprint >= 0.0):
            raise ValueError(f"footprint = {footprint!r} m: allowed a finite radius >= 0")
        self.noise_var = [max(s.noise**2, R_FLOOR) for s in sensors]
        self.lawnmowers: dict[int, Lawnmower] = {}
        for i, spec in enumerate(sensors):
            g = spec.guidance
            if g.policy in BASELINES:
                if g.policy == "lawnmower":
                    tau = spec.vehicle.time_constant if spec.vehicle.model == "inertial" else 0.0
                    self.lawnmowers[i] = Lawnmower(
                        dom, spec.position, g.lawnmower_spacing, spec.vehicle.v_max,
                        scenario.time.dt, spec.edge, time_constant=tau,
                        key=_key(scenario, spec, "lawnmower_spacing"))
                continue
        guided = [s for s in sensors if s.guidance.policy not in BASELINES]
        self.needs_error = any(s.guidance.information == "error" for s in guided)
        self.needs_covariance = any(s.guidance.information in TRUTH_FREE for s in guided)
        self.needs_estimate = any(s.guidance.information == "weighted"
                                  or s.guidance.averse == "hazard" for s in guided)

    def operative(self) -> list[bool]:
        return [m.alive for m in self.meters]

    def state(self) -> dict[str, Any]:
        """Everything a restarted guidance needs to resume where this one is: the last step,
        each sensor's exposure (mass, last reading, death) and mode (the averse latch), the
        events so far, and a lawnmower's place in its sweep (``path``). Plain JSON types;
        floats round-trip exactly through JSON."""
        sensors: dict[str, Any] = {}
        for i, (spec, meter, machine) in enumerate(zip(self.scenario.sensors, self.meters,
                                                       self.machines, strict=True)):
            st: dict[str, Any] = {
                "m": meter.m, "alive": meter.alive, "death_time": meter.death_time,
                "last_t": meter.last_t, "last_z": meter.last_z, "mode": machine.mode.value,
                "events": [[e.t, e.mode.value, e.m] for e in self.events[spec.name]],
            }
            if i in self.lawnmowers:
                st["path"] = self.lawnmowers[i].state.to_dict()
            sensors[spec.name] = st
        return {"k": self.k, "sensors": sensors}

    def restore(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state` of a guidance of the same scenario.

        A sensor's exposure is physical: it is never reset. The next :meth:`update` continues
        the mass integral from the last reading kept here (trapezoid), across any gap.
        The mass must be finite and at most m_max; with ``dose: signed`` it may be negative
        (negative readings lower it legitimately), with ``dose: positive`` it must be >= 0.
        Raises ValueError if ``state`` does not fit this scenario (names, values).
        """
        try:
            k = int(state["k"])
            sensors = state["sensors"]
            if set(sensors) != {s.name for s in self.scenario.sensors}:
                raise ValueError(f"sensors {sorted(sensors)} are not the scenario's "
                                 f"{sorted(s.name for s in self.scenario.sensors)}")
            for i, (spec, meter, machine) in enumerate(zip(self.scenario.sensors, self.meters,
                                                           self.machines, strict=True)):
                st = sensors[spec.name]
                m = float(st["m"])
                lo = 0.0 if meter.positive else -math.inf
                if not (math.isfinite(m) and lo <= m <= meter.m_max):
                    allowed = "[0, m_max]" if meter.positive else "(-inf, m_max] (signed dose)"
                    raise ValueError(f"sensor {spec.name}: mass {m!r} not in {allowed}")
                meter.m, meter.alive = m, bool(st["alive"])
                meter.death_time = None if st["death_time"] is None else float(st["death_time"])
                meter.last_t = None if st["last_t"] is None else float(st["last_t"])
                meter.last_z = float(st["last_z"])
                machine.mode = Mode(st["mode"])
                self.events[spec.name] = [Event(float(t), Mode(mode), float(em))
                                          for t, mode, em in st["events"]]
                if i in self.lawnmowers:
                    self.lawnmowers[i].restore(st["path"])
        except (KeyError, TypeError) as exc:
            raise ValueError(f"guidance state lacks or mistypes {exc}") from None
        self.k = k

    def _gradient(self, i: int, mode: Mode, x: float, y: float, error: FloatArray | None,
                  estimate: FloatArray | None,
                  covariance: CovarianceView | None) -> tuple[float, float]:
        """The gradient that steers guided sensor i in ``mode`` at (x, y) (module docstring)."""
        g = self.scenario.sensors[i].guidance
        mesh = self.mesh
        info = g.information
        hazard = mode is Mode.AVERSE and g.averse == "hazard"
        if info == "error":
            field = estimate if hazard else error
            assert field is not None  # update() checked what this sensor needs
            return (mesh.smoothed_gradient_at(field, x, y) if g.gradient == "smoothed"
                    else mesh.gradient_at(field, x, y))
        if self.footprint == 0.0:
            return self._pointwise_gradient(i, hazard, x, y, estimate, covariance)
        value: Callable[[float, float], float]
        if hazard:
            est = estimate
            assert est is not None

            def value(px: float, py: float) -> float:
                return mesh.value_at(est, px, py)
        else:
            cov = covariance
            assert cov is not None
            if info == "variance":
                value = cov.variance_at
            elif info == "gain":
                r = self.noise_var[i]

                def value(px: float, py: float) -> float:
                    return cov.gain_at(px, py, r)
            else:  # weighted: gain (1 + u_hat+ / sqrt(sigma^2 + R))
                u_hat = estimate
                assert u_hat is not None
                r_w = self.noise_var[i]

                def value(px: float, py: float) -> float:
                    u = mesh.value_at(u_hat, px, py)
                    gain = cov.gain_at(px, py, r_w)
                    if u <= 0.0:
                        return gain
                    return gain * (1.0 + u / math.sqrt(cov.variance_at(px, py) + r_w))
        return footprint_gradient(value, x, y, self.footprint, mesh.lx, mesh.ly)

    def _pointwise_gradient(self, i: int, hazard: bool, x: float, y: float,
                            estimate: FloatArray | None,
                            covariance: CovarianceView | None) -> tuple[float, float]:
        """The truth-free gradients at the point (``footprint = 0``), element rule."""
        info = self.scenario.sensors[i].guidance.information
        if hazard:
            assert estimate is not None
            return self.mesh.gradient_at(estimate, x, y)
        assert covariance is not None
        r = self.noise_var[i]
        if info == "variance":
            g = covariance.variance_gradient_at(x, y)
            gx, gy = float(g[0]), float(g[1])
        else:
            g = covariance.gain_gradient_at(x, y, r)
            gx, gy = float(g[0]), float(g[1])
            if info == "weighted":  # grad (gain w) = w grad gain + gain grad w
                assert estimate is not None
                u = self.mesh.value_at(estimate, x, y)
                if u > 0.0:  # w = 1 + u / s, s = sqrt(sigma^2 + R)
                    sd = math.sqrt(covariance.variance_at(x, y) + r)
                    ux, uy = self.mesh.gradient_at(estimate, x, y)
                    vg = covariance.variance_gradient_at(x, y)
                    wx = ux / sd - u * float(vg[0]) / (2.0 * sd**3)
                    wy = uy / sd - u * float(vg[1]) / (2.0 * sd**3)
                    gain, w = covariance.gain_at(x, y, r), 1.0 + u / sd
                    gx, gy = w * gx + gain * wx, w * gy + gain * wy
        return (gx, gy) if math.isfinite(gx) and math.isfinite(gy) else (0.0, 0.0)

    def update(self, k: int, positions: FloatArray, values: FloatArray,
               error: FloatArray | None, *, estimate: FloatArray | None = None,
               covariance: CovarianceView | None = None) -> GuidanceOutput:
        """Step k: readings (N,) at poses (N, 2) m, with what the sensors' measures need: the
        error field e = u - u_hat (full nodal (nx+1, ny+1); ``information: error``), the
        estimate u_hat (full nodal; ``weighted`` and ``averse: hazard``) and the estimate's
        covariance (``variance``, ``gain``, ``weighted``). Raises ValueError naming what is
        missing. Baselines need none of them."""
        if k <= self.k:
            raise ValueError(f"guidance step {k} is not after the last step {self.k}")
        if ((self.needs_error and error is None) or (self.needs_estimate and estimate is None)
                or (self.needs_covariance and covariance is None)):
            for need, given, what in ((self.needs_error, error, "the error field "
                                       "(information error)"),
                                      (self.needs_estimate, estimate, "the estimate "
                                       "(information weighted or averse hazard)"),
                                      (self.needs_covariance, covariance, "a covariance "
                                       "(information variance, gain or weighted)")):
                if need and given is None:
                    raise ValueError(f"guidance step {k} needs {what}")
        t = k * self.scenario.time.dt
        first = self.k < 0
        self.k = k
        sensors = self.scenario.sensors
        new_events: list[tuple[str, Event]] = []
        segs: list[MassSegment | MassCurve | None] = []
        died: list[bool] = []
        for meter, v in zip(self.meters, np.asarray(values, dtype=np.float64).tolist(),
                            strict=True):  # plain floats, the values float() gives
            was_alive = meter.alive
            if was_alive and not math.isfinite(v):
                meter.kill(t)
                segs.append(None)
            else:
                segs.append(meter.update(t, v) if was_alive else None)
            died.append(was_alive and not meter.alive)
        mode_segs: list[MassSegment | MassCurve | None]
        if self.collective and any(s is not None for s in segs):
            ref = next(s for s in segs if s is not None)
            filled: list[MassSegment | MassCurve] = [
                s if s is not None else MassSegment(ref.t0, ref.dt, m.m, 0.0, 0.0)
                for s, m in zip(segs, self.meters, strict=True)]
            mode_segs = [MassCurve.mean(filled)] * len(segs)
        else:
            mode_segs = segs
        for i, (spec, meter, machine) in enumerate(zip(sensors, self.meters, self.machines,
                                                        strict=True)):
            if machine.mode is Mode.INOPERATIVE:
                continue
            seg = mode_segs[i]
            if first:
                machine.start(meter.m)
            elif seg is not None:
                until = None
                own = segs[i]
                if died[i] and own is not None and meter.death_time is not None:
                    until = meter.death_time - own.t0
                for ev in machine.advance(seg, until):
                    new_events.append((spec.name, ev))
            if died[i]:
                dt_ = meter.death_time if meter.death_time is not None else t
                new_events.append((spec.name, machine.kill(dt_, meter.m)))
        for name, ev in new_events:
            self.events[name].append(ev)
        commands: list[tuple[float, float]] = []
        grads: list[tuple[float, float]] = []
        for i, ((x, y), spec, meter, machine) in enumerate(zip(
                np.asarray(positions, dtype=np.float64).tolist(), sensors, self.meters,
                self.machines, strict=True)):
            policy = spec.guidance.policy
            if policy in BASELINES:
                grads.append((0.0, 0.0))
                if machine.mode is not Mode.INOPERATIVE and policy == "lawnmower":
                    cx, cy = self.lawnmowers[i].command(x, y)
                    commands.append((float(cx), float(cy)))
                else:
                    commands.append((0.0, 0.0))
                continue
            g = self._gradient(i, machine.mode, x, y, error, estimate, covariance)
            grads.append(g)
            commands.append(velocity_command(machine.mode, g, meter.m, spec.guidance,
                                             spec.vehicle.v_max, spec.edge))
        health = tuple([SensorHealth(s.name, mc.mode, mt.m, s.guidance.m_thresh, s.guidance.m_max)
                        for s, mt, mc in zip(sensors, self.meters, self.machines, strict=True)])
        return GuidanceOutput(k, t, np.array(commands, dtype=np.float64).reshape(-1, 2),
                              health, tuple(new_events),
                              np.array(grads, dtype=np.float64).reshape(-1, 2))
