"""``hazard run --composed`` (issue 12, point 3): the three nodes in one process on one
executor give the same result as three processes, the in-process core's to 1e-9."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hazard_core.scenario import load_scenario
from hazard_core.study import run_policy

pytestmark = pytest.mark.ros


def test_the_composed_graph_gives_the_core_result(tmp_path: Path, domain_id: int,
                                                 launcher: Any) -> None:
    from graph_helpers import hazard_executable, ros_env

    proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--policy", "binary",
                                     "--duration", "1.5", "--json", "--composed",
                                     "--domain-id", str(domain_id), "--log-dir",
                                     str(tmp_path)], ros_env(domain_id))
    assert proc.wait(150) == 0, proc.stderr()[-3000:]
    got = json.loads(proc.stdout())["runs"]["binary"]
    want = run_policy(load_scenario("paper").with_overrides({"time.t_end": 1.5}), "binary")
    assert [e["mode"] for e in want["events"]] == ["averse"]  # the comparison is not vacuous
    np.testing.assert_allclose(got["mass"]["m"], want["mass"]["m"], rtol=0, atol=1e-9)
    assert [e["t"] for e in got["events"]] == pytest.approx([e["t"] for e in want["events"]],
                                                           abs=1e-9)
    np.testing.assert_allclose(got["l2_error"]["e"], want["l2_error"]["e"], rtol=0, atol=1e-9)
    # one process, holding all three nodes
    logs = sorted(p.name for p in (tmp_path / "binary").iterdir())
    assert logs == ["graph.log"], logs
    text = (tmp_path / "binary" / "graph.log").read_text()
    for node in ("plant", "observer", "guidance"):
        assert f"[{node}]: {node}:" in text, text[-2000:]
