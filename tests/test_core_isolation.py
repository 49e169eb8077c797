"""hazard_core imports no ROS (style.md rule 1): in a fresh interpreter where every ROS import
fails, all of hazard_core imports and a short simulation runs."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

CORE_SRC = Path(__file__).resolve().parents[1] / "src" / "hazard_core"

CHILD = textwrap.dedent("""
    import importlib, importlib.abc, pkgutil, sys

    BLOCKED = ("rclpy", "rosidl", "rcl_interfaces", "builtin_interfaces", "ament_index_python",
               "launch", "launch_ros", "rosbag2_py", "hazard_msgs_py")
    attempts = []

    class BlockRos(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            top = name.split(".")[0]
            if top in BLOCKED or top.startswith("rosidl") or top.endswith("_msgs") \\
                    or top.endswith("_srvs"):
                attempts.append(name)
                raise ImportError(f"ROS import blocked in this test: {name}")
            return None

    sys.meta_path.insert(0, BlockRos())

    import hazard_core
    modules = sorted(m.name for m in pkgutil.walk_packages(hazard_core.__path__, "hazard_core."))
    for name in modules:
        importlib.import_module(name)

    from hazard_core.scenario import load_scenario
    from hazard_core.simulation import TrajectoryRecorder, simulate

    rec = TrajectoryRecorder()
    res = simulate(load_scenario("paper"), [rec], steps=5)
    assert len(rec.t) == 6 and res.plant.k == 5, (rec.t, res.plant.k)
    loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED or "_msgs" in m)
    print("modules", len(modules), ",".join(modules))
    print("attempts", attempts)
    print("loaded", loaded)
""")


def test_hazard_core_imports_and_runs_without_ros() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    env["PYTHONPATH"] = str(CORE_SRC)
    proc = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                          env=env, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines())
    assert lines["attempts"] == "[]"  # nothing even tried a ROS import (no silent fallback)
    assert lines["loaded"] == "[]"
    names = lines["modules"].split(" ", 1)[1].split(",")
    for expected in ("galerkin", "stepper", "observer", "guidance", "plant", "policy",
                     "simulation", "scenario", "vehicle", "mass", "expr"):
        assert f"hazard_core.{expected}" in names
