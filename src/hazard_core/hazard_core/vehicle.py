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

    def step(self, command: FloatArray, dt: float) -> None:
        """Advance by dt (s) under ``command`` (m/s, map frame), held constant over the step.

        Plain floats: this runs every step for every vehicle.
        """
        vm = self.v_max
        cx, cy = float(command[0]), float(command[1])
        cx = 0.0 if not math.isfinite(cx) else min(max(cx, -vm), vm)
        cy = 0.0 if not math.isfinite(cy) else min(max(cy, -vm), vm)
        edge = self.spec.edge
        if edge == "top":
            cy = 0.0
        elif edge == "right":
            cx = 0.0
        veh = self.spec.vehicle
        if veh.model == "kinematic":
            v0x, v0y, v1x, v1y = cx, cy, cx, cy
        else:
            v0x, v0y = float(self.velocity[0]), float(self.velocity[1])
            decay = math.exp(-dt / veh.time_constant)
            dv_max = veh.max_accel * dt
            v1x = v0x + min(max((cx + (v0x - cx) * decay) - v0x, -dv_max), dv_max)
            v1y = v0y + min(max((cy + (v0y - cy) * decay) - v0y, -dv_max), dv_max)
        px = float(self.position[0]) + 0.5 * dt * (v0x + v1x)
        py = float(self.position[1]) + 0.5 * dt * (v0y + v1y)
        lx, ly = self.domain.lx, self.domain.ly
        qx, qy = min(max(px, 0.0), lx), min(max(py, 0.0), ly)
        if qx != px:
            v1x = 0.0
        if qy != py:
            v1y = 0.0
        if edge == "top":
            qy = ly
        elif edge == "right":
            qx = lx
        self.position = np.array([qx, qy])
        self.velocity = np.array([v1x, v1y])
