"""The plant, the observer and the guidance composed in one process, on one executor.

``hazard run --composed`` starts this instead of three processes: the ROS 2 way to cut the
latency of a cycle (Fast DDS delivers between the nodes of one participant without the network
stack, and one executor wakes for all three). Each node keeps its name, parameters and
lifecycle; its own parameters come node-scoped (``-p plant:mode:=lockstep``), common ones
unscoped (``-p scenario:=paper``)::

    install/hazard_bringup/lib/hazard_bringup/composed --ros-args -p scenario:=paper \\
        -p observer:use_sim_time:=true -p guidance:use_sim_time:=true

Exit codes as each node's own (runtime.run): 0, 1 a failed run, 2 a bad parameter.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from rclpy.node import Node

from hazard_msgs_py.runtime import run


def _graph() -> list[Node]:
    from hazard_guidance.guidance_node import GuidanceNode
    from hazard_observer.observer_node import ObserverNode
    from hazard_plant.plant_node import PlantNode

    return [PlantNode(), ObserverNode(), GuidanceNode()]


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run(_graph, "graph", args, last_words=True))


if __name__ == "__main__":
    main()
