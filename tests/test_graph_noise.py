"""The node graph with sensor noise (issue 9, item 1): the lockstep graph still equals the
core run bit for bit, because the plant node runs the same core Plant, whose noise comes from
per-sensor generators seeded by ``time.seed``.

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_graph_noise.py
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from graph_helpers import Launcher, hazard_executable, ros_env
from hazard_core.scenario import load_scenario
from hazard_core.study import run_policy

pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings(r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning"),
]

PAPER = Path(__file__).resolve().parents[1] / "src/hazard_core/hazard_core/scenarios/paper.yaml"
DURATION = 1.5


def _noisy_paper(path: Path, noise: float, seed: int) -> Path:
    data = yaml.safe_load(PAPER.read_text())
    for sensor in data["sensors"].values():
        sensor["noise"] = noise
    data["time"]["seed"] = seed
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _equal(got: list[Any], want: list[Any], what: str) -> None:
    assert len(got) == len(want), f"{what}: {len(got)} samples, core has {len(want)}"
    np.testing.assert_array_equal(np.asarray(got, float), np.asarray(want, float), err_msg=what)


def test_noisy_lockstep_run_equals_the_core_bit_for_bit(domain_id: int, launcher: Launcher,
                                                       tmp_path: Path) -> None:
    path = _noisy_paper(tmp_path / "noisy.yaml", 0.2, 7)
    proc = launcher.start("hazard", [hazard_executable(), "run", str(path), "--policy",
                                     "ternary", "--duration", str(DURATION), "--json",
                                     "--domain-id", str(domain_id)], ros_env(domain_id))
    code = proc.wait(150.0)
    assert code == 0, f"hazard run exited {code}:\n{proc.stderr()[-3000:]}"
    got = json.loads(proc.stdout())["runs"]["ternary"]
    scn = load_scenario(path).with_overrides({"time.t_end": DURATION})
    want = run_policy(scn, "ternary")
    clean = run_policy(scn.with_overrides({"sensors.sensor_0.noise": 0.0}), "ternary")
    # not vacuous: the noise changes the run (mass and error), and the run has events
    assert want["mass"]["m"] != clean["mass"]["m"]
    assert want["l2_error"]["e"] != clean["l2_error"]["e"]
    _equal(got["mass"]["t"], want["mass"]["t"], "mass t")
    _equal(got["mass"]["m"], want["mass"]["m"], "mass")
    _equal(got["l2_error"]["e"], want["l2_error"]["e"], "l2_error")
    assert [e["mode"] for e in got["events"]] == [e["mode"] for e in want["events"]]
    _equal([e["t"] for e in got["events"]], [e["t"] for e in want["events"]], "event times")
    _equal([e["m"] for e in got["events"]], [e["m"] for e in want["events"]], "event masses")
