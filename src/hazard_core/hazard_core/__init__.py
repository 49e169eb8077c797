"""hazard_core: the ROS-free numerical core of hazard-guidance.

The process (a 2D advection-diffusion PDE, paper eq. (1) and Section VI), its Galerkin
discretization, the Luenberger observer of eq. (5)-(6), the accumulated-mass health of
eqs. (8)-(9) and the mixed guidance of Tables I-II and eqs. (10)-(14). Nothing here imports ROS;
the nodes in hazard_plant, hazard_observer and hazard_guidance are thin adapters over it.
"""

from __future__ import annotations

from hazard_core.errors import HazardCoreError, ScenarioError
from hazard_core.scenario import Scenario, load_scenario

__all__ = ["HazardCoreError", "Scenario", "ScenarioError", "load_scenario"]
__version__ = "0.1.0"
