"""Truth-free guidance through the node graph (issue 10, point 3): the guidance on a Kalman
filter's variance needs only the estimator's outputs (observer/variance), and the lockstep
graph equals the in-process core run exactly, as it does for the error-field guidance."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from hazard_core.scenario import load_scenario
from hazard_core.study import run_policy

pytestmark = pytest.mark.ros


def test_variance_guidance_in_the_graph_equals_the_core(tmp_path: Path, domain_id: int,
                                                         launcher: Any) -> None:
    from graph_helpers import hazard_executable, ros_env

    scn = load_scenario("paper").with_overrides({
        "time.t_end": 2.0, "guidance.information": "variance", "observer.kind": "kalman"})
    path = tmp_path / "variance.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    want = run_policy(scn, "binary")
    assert want["events"], "the run must reach a mode change to compare event times"
    proc = launcher.start("hazard", [hazard_executable(), "run", str(path), "--policy",
                                     "binary", "--json", "--domain-id", str(domain_id),
                                     "--log-dir", str(tmp_path / "logs")], ros_env(domain_id))
    assert proc.wait(150) == 0, proc.stderr()[-3000:]
    got = json.loads(proc.stdout())["runs"]["binary"]
    np.testing.assert_allclose(got["mass"]["m"], want["mass"]["m"], rtol=0, atol=1e-9)
    assert [e["mode"] for e in got["events"]] == [e["mode"] for e in want["events"]]
    assert [e["t"] for e in got["events"]] == pytest.approx([e["t"] for e in want["events"]],
                                                           abs=1e-9)
    log = (tmp_path / "logs" / "binary" / "guidance.log").read_text()
    assert "on /observer/variance" in log and "/observer/error" not in log.split("on ")[-1]


def test_the_gain_measures_are_refused_in_the_graph_in_one_line(domain_id: int,
                                                                launcher: Any) -> None:
    from graph_helpers import p

    proc = launcher.node("guidance", domain_id, [*p("scenario", "paper"),
                                                 *p("guidance.information", "gain")])
    assert proc.wait(60) == 2
    lines = [ln for ln in proc.stderr().splitlines() if ln.strip()]
    assert len(lines) == 1 and "'gain'" in lines[0] and "variance" in lines[0], lines
