"""Vehicle platforms carrying the sensors, and the rule that keeps them in the domain.

Domain rule: after each step a position is projected onto the closed rectangle (a top-edge
sensor onto its edge y = ly, a right-edge one onto x = lx), and a velocity component that
pushes through a wall is set to zero, so odometry stays truthful. Velocity commands are
saturated per axis at v_max, as the paper's vehicles move "with a maximum speed in each
direction".
"""

from __future__ import annotations

import math

import numpy as np

from hazard_core.arraytypes import FloatArray
from hazard_core.scenario import Domain, SensorSpec


class Vehicle:
    """One platform: ``kinematic`` (velocity = saturated command, held over the step) or
    ``inertial`` (first-order lag with time constant tau and bounded acceleration)."""

    def __init__(self, spec: SensorSpec, domain: Domain) -> None:
        self.spec = spec
        self.v_max = spec.vehicle.v_max
        self.domain = domain
        self.position: FloatArray = np.array(spec.position, dtype=np.float64)
        self.velocity: FloatArray = np.zeros(2)

    def _saturate(self, command: FloatArray) -> FloatArray:
        c = np.clip(np.nan_to_num(command, nan=0.0, posinf=0.0, neginf=0.0),
                    -self.v_max, self.v_max)
        if self.spec.edge == "top":
            c[1] = 0.0
        elif self.spec.edge == "right":
            c[0] = 0.0
        return c

    def step(self, command: FloatArray, dt: float) -> None:
        """Advance by dt (s) under ``command`` (m/s, map frame), held constant over the step."""
        c = self._saturate(np.asarray(command, dtype=np.float64))
        veh = self.spec.vehicle
        if veh.model == "kinematic":
            v0 = v1 = c
        else:
            v0 = self.velocity
            target = c + (v0 - c) * math.exp(-dt / veh.time_constant)
            dv = np.clip(target - v0, -veh.max_accel * dt, veh.max_accel * dt)
            v1 = v0 + dv
        p = self.position + 0.5 * dt * (v0 + v1)
        lo = np.zeros(2)
        hi = np.array([self.domain.lx, self.domain.ly])
        clamped = np.clip(p, lo, hi)
        v1 = np.where(clamped != p, 0.0, v1)
        if self.spec.edge == "top":
            clamped[1] = self.domain.ly
        elif self.spec.edge == "right":
            clamped[0] = self.domain.lx
        self.position = clamped
        self.velocity = np.array(v1, dtype=np.float64)
