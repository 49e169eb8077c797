"""Scenario input is bounded and every bad scenario is one line (issue 11).

Each case of the issue's "Scenario files" list goes through the three ways in: the study CLI
(``python -m hazard_core.study``), ``hazard run`` (which validates before it starts a node, so
no ROS graph is needed) and the nodes' parameter path (``hazard_msgs_py.params.resolve``):
each gives exit 2 and one line on stderr naming the key, or a ScenarioError naming it. A
non-finite state is a failed run: exit 1, one line, naming the step. A property-based test
(hypothesis, derandomized) damages the paper's scenario file (truncation, byte flips, alias
bombs, deep nesting, huge numbers, huge expressions): each load gives a valid scenario (which
then runs) or one ScenarioError line, within a measured bound on time and peak memory.

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_hardening_scenario.py
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import PEAK_KB_SNIPPET, peak_rss_kb, reset_peak_rss, set_key
from hazard_core import footprint
from hazard_core.errors import MAX_VALUE_CHARS, HazardCoreError, NonFiniteStateError, ScenarioError
from hazard_core.scenario import (
    MAX_FILE_BYTES,
    entries,
    flatten,
    load_scenario,
    scenario_from_dict,
    scenario_path,
)
from hazard_core.simulation import simulate
from hazard_core.stepper import Integrator
from hazard_msgs_py.params import SCENARIO_SPECS, resolve

PAPER_TEXT = scenario_path("paper").read_text()
CLI_TIMEOUT = 120.0


def _paper() -> dict[str, Any]:
    return yaml.safe_load(PAPER_TEXT)


def alias_bomb(levels: int = 9, width: int = 9, key: str = "description") -> str:
    """The classic "billion laughs": ``width ** levels`` strings from ~400 bytes, at a key of
    the scenario (the expanded value is what used to be deep-copied and printed)."""
    lines = [f"{key}:", "- &a0 [" + ",".join(["lol"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"- &a{i} [" + ",".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _yaml(data: dict[str, Any]) -> str:
    return yaml.safe_dump(data, sort_keys=False)


# Each case: (file name, the file's text, the key the one line must name). dt: 10 is the
# paper's t_end, so dt = t_end passes the scenario (one step) and the study's sampling refuses.
CASES: list[tuple[str, Callable[[], str], str]] = [
    ("t_end_int", lambda: _yaml(set_key(_paper(), "time.t_end", 10**400)), "time.t_end"),
    ("sum_1000", lambda: _yaml(set_key(_paper(), "pde.reaction", "+".join(["x"] * 1000))),
     "pde.reaction"),
    ("minus_1e5", lambda: _yaml(set_key(_paper(), "pde.reaction", "-" * 10**5 + "1")),
     "pde.reaction"),
    ("dt_003", lambda: _yaml(set_key(_paper(), "time.dt", 0.03)), "time.dt"),
    ("dt_t_end", lambda: _yaml(set_key(_paper(), "time.dt", 10.0)), "time.dt"),
    ("empty", lambda: "", "scenario"),
    ("comments_only", lambda: "# nothing here\n", "scenario"),
    ("alias_bomb", alias_bomb, "scenario"),
    ("deep_nesting", lambda: "name: " + "[" * 5000 + "]" * 5000 + "\n", "scenario"),
    ("pole", lambda: _yaml(set_key(_paper(), "pde.source_f", "1/(t-0.37)")), "pde.source_f"),
    ("mesh_2000", lambda: _yaml(set_key(set_key(_paper(), "mesh.nx", 2000), "mesh.ny", 2000)),
     "mesh.nx"),
    ("too_big", lambda: "description: '" + "x" * (MAX_FILE_BYTES + 1) + "'\n", "scenario"),
]


def _one_line(proc: subprocess.CompletedProcess[str]) -> str:
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{proc.stderr[-3000:]}"
    return lines[0]


def _run(args: list[str], timeout: float = CLI_TIMEOUT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout, check=False,
                          env={**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})


def _hazard() -> str:
    from graph_helpers import hazard_executable

    return hazard_executable()


@pytest.mark.parametrize(("name", "text", "key"), CASES, ids=[c[0] for c in CASES])
def test_study_cli_gives_one_line_and_exit_2(tmp_path: Path, name: str,
                                             text: Callable[[], str], key: str) -> None:
    path = _write(tmp_path, f"{name}.yaml", text())
    proc = _run([sys.executable, "-m", "hazard_core.study", str(path), "--policy", "binary"])
    line = _one_line(proc)
    assert proc.returncode == 2, f"exit {proc.returncode}: {line}"
    assert line.startswith("error: scenario key ") and f"'{key}'" in line, line
    assert len(line) < 2 * MAX_VALUE_CHARS + 600, f"{len(line)} characters: {line[:300]}"


HAZARD_RUN_CASES = [c for c in CASES if c[0] in ("t_end_int", "sum_1000", "dt_003", "dt_t_end",
                                                  "empty", "alias_bomb", "pole", "mesh_2000")]


@pytest.mark.ros
@pytest.mark.parametrize(("name", "text", "key"), HAZARD_RUN_CASES,
                         ids=[c[0] for c in HAZARD_RUN_CASES])
def test_hazard_run_gives_one_line_and_exit_2(tmp_path: Path, name: str,
                                              text: Callable[[], str], key: str) -> None:
    path = _write(tmp_path, f"{name}.yaml", text())
    proc = _run([_hazard(), "run", str(path), "--policy", "binary", "--domain-id", "231"])
    line = _one_line(proc)
    assert proc.returncode == 2, f"exit {proc.returncode}: {line}"
    assert line.startswith("hazard run: error: scenario key ") and f"'{key}'" in line, line


RESOLVE_CASES: list[tuple[dict[str, Any], str]] = [
    ({"time.t_end": 10**400}, "time.t_end"),
    ({"pde.reaction": "+".join(["x"] * 1000)}, "pde.reaction"),
    ({"pde.reaction": "-" * 10**5 + "1"}, "pde.reaction"),
    ({"time.dt": 0.03}, "time.dt"),
    ({"pde.source_f": "1/(t-0.37)"}, "pde.source_f"),
    ({"mesh.nx": 2000, "mesh.ny": 2000}, "mesh.nx"),
    ({"observer.kappa_interior": 10**400}, "observer.kappa_interior"),
    ({"sensors.sensor_0.position": [10**400, 0.5]}, "sensors.sensor_0.position"),
]


@pytest.mark.parametrize(("overrides", "key"), RESOLVE_CASES,
                         ids=[next(iter(o)) for o, _ in RESOLVE_CASES])
def test_node_parameters_give_a_scenario_error_naming_the_key(overrides: dict[str, Any],
                                                              key: str) -> None:
    # (the guidance node builds no integrator: a 2000 x 2000 mesh fits its share)
    for node in ("plant", "observer") if key == "mesh.nx" else ("plant", "observer", "guidance"):
        with pytest.raises(ScenarioError) as info:
            resolve(node, overrides)
        assert info.value.key == key, str(info.value)
        assert "\n" not in str(info.value)


def test_node_parameters_with_a_damaged_scenario_file(tmp_path: Path) -> None:
    for name, text, _ in CASES:
        if name in ("alias_bomb", "empty", "deep_nesting", "too_big"):
            path = _write(tmp_path, f"{name}.yaml", text())
            with pytest.raises(ScenarioError) as info:
                resolve("observer", {"scenario": str(path)})
            assert info.value.key == "scenario" and str(path) in str(info.value)


def test_a_node_refuses_beyond_its_max_memory() -> None:
    need = footprint.estimate(load_scenario("paper")).node("plant")
    with pytest.raises(ScenarioError, match=r"'mesh.nx'.*the plant node would need"):
        resolve("plant", {"max_memory": need - 1})
    scn, settings_ = resolve("plant", {"max_memory": need})
    assert settings_["max_memory"] == need and scn.mesh.nx == 21


# --------------------------------------------------------------------------- bounded input


def _measure_load(path: Path) -> dict[str, float]:
    """Load ``path`` in a fresh process: exit code, seconds and peak RSS growth (kB) of the
    load alone (imports done first), and the first line of its error."""
    code = textwrap.dedent(f"""
        import json, sys, time
        from hazard_core.errors import ScenarioError
        from hazard_core.scenario import load_scenario
        load_scenario("paper")  # imports and caches warm
        open("/proc/self/clear_refs", "w").write("5")  # peak RSS from here on
        rss0 = {PEAK_KB_SNIPPET}
        t0 = time.perf_counter()
        try:
            load_scenario({str(path)!r})
            err = ""
        except ScenarioError as exc:
            err = str(exc)
        dt = time.perf_counter() - t0
        rss1 = {PEAK_KB_SNIPPET}
        print(json.dumps({{"s": dt, "rss_kb": rss1 - rss0, "err": err}}))
    """)
    proc = _run([sys.executable, "-c", code], timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import json

    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


@pytest.mark.parametrize("key", ["description", "name", "rationale", "pde", "colour"])
def test_alias_bomb_fails_fast_with_bounded_memory(tmp_path: Path, key: str) -> None:
    text = alias_bomb(key=key)
    assert len(text.encode()) < 600
    got = _measure_load(_write(tmp_path, "bomb.yaml", text))
    assert got["err"].startswith("scenario key 'scenario'"), got
    assert "aliases expanded" in got["err"], got
    assert got["s"] < 0.5, f"the alias bomb took {got['s']:.2f} s"
    assert got["rss_kb"] < 20_000, f"the alias bomb grew the peak RSS by {got['rss_kb']} kB"


def test_error_messages_show_at_most_200_characters_of_a_value() -> None:
    shared = ["lol"] * 10
    for _ in range(8):  # 10^8 leaves, shared: cheap to build, huge to copy or print
        shared = [shared] * 10
    for bad in ({"name": shared}, {"colour": shared}, {"mesh": {"nx": shared}},
                {"sensors": {"s": {"position": shared}}}, {"pde": {"reaction": "x" * 5000}},
                {"parameters": {"-" + "k" * 5000: 1.0}}):
        with pytest.raises(ScenarioError) as info:
            scenario_from_dict(bad)
        text = str(info.value)
        shown = re.search(r" = (.*) is invalid: ", text)
        assert shown is not None, text
        assert len(shown.group(1)) <= MAX_VALUE_CHARS, text
        assert len(text) < 1000, text


def test_recursive_alias_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "loop.yaml", "name: &a [*a]\n")
    with pytest.raises(ScenarioError, match="recursive alias"):
        load_scenario(path)


def test_a_few_anchors_are_fine(tmp_path: Path) -> None:
    text = PAPER_TEXT.replace("sensors:\n  sensor_0:\n", "sensors:\n  sensor_0: &s\n")
    text = text.replace("rationale:", "  sensor_1: *s\nrationale:", 1)
    scn = load_scenario(_write(tmp_path, "anchors.yaml", text))
    a, b = scn.sensors
    assert (a.name, b.name) == ("sensor_0", "sensor_1")
    assert a.position == b.position == load_scenario("paper").sensors[0].position


# --------------------------------------------------------------------------- the rules


def test_t_end_must_be_a_whole_number_of_steps() -> None:
    paper = load_scenario("paper")
    assert paper.with_overrides({"time.t_end": 1.6}).time.steps == 160  # 160.00000000000003
    with pytest.raises(ScenarioError, match="whole number of steps") as info:
        paper.with_overrides({"time.dt": 0.03})
    assert info.value.key == "time.dt"
    assert paper.with_overrides({"time.dt": 10.0}).time.steps == 1  # valid, one step
    with pytest.raises(ScenarioError) as info:
        paper.with_overrides({"time.t_end": 1e9, "time.dt": 1.0})
    assert info.value.key == "time.t_end" and "'time.dt'" in str(info.value)


def test_every_step_time_of_a_signal_is_checked() -> None:
    # 0.37 s is not on the 101-point grid of [0, 10] the old check sampled; step 37 is.
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper").with_overrides({"pde.source_f": "1/(t-0.37)"})
    assert info.value.key == "pde.source_f"
    assert "t = 0.37 s, step 37" in str(info.value)
    data = set_key(_paper(), "boundary.top", {"type": "robin", "f": "log(t - 1.23)"})
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert info.value.key == "boundary.top.f" and "step 0" in str(info.value)
    # 1/(t - 0.375) is finite at every step time t = k/100: accepted, and it runs.
    scn = load_scenario("paper").with_overrides({"pde.source_f": "1/(t-0.375)",
                                                 "time.t_end": 0.5})
    simulate(scn)


def test_a_state_that_overflows_stops_at_its_first_step() -> None:
    scn = load_scenario("paper").with_overrides({"observer.kappa_interior": 1e300})
    with pytest.raises(NonFiniteStateError) as info:
        simulate(scn)
    assert isinstance(info.value, HazardCoreError)
    assert info.value.step == 1 and "step 1 (t = 0.01 s)" in str(info.value)


def test_integrator_names_the_first_non_finite_step() -> None:
    n = 5
    M = sp.identity(n, format="csr")
    A = sp.identity(n, format="csr")
    integ = Integrator(M, A, 0.1, "backward_euler", label="estimate")
    integ.reset(np.ones(n), np.zeros(n))
    loads = [np.zeros(n), np.zeros(n), np.full(n, 1e300), np.zeros(n)]
    with pytest.raises(NonFiniteStateError) as info:
        for g in loads:
            integ.advance(g)
    assert info.value.step == 3 and info.value.what == "estimate"
    assert integ.steps == 2 and np.all(np.isfinite(integ.u))  # left at the last good step
    # u = (1 / 1.1)^2 after two steps of (M + dt A) u' = M u
    np.testing.assert_allclose(integ.u, np.full(n, 1 / 1.1**2), rtol=1e-15)


def test_study_exits_1_with_one_line_on_a_non_finite_state(tmp_path: Path) -> None:
    path = _write(tmp_path, "kappa.yaml", _yaml(set_key(_paper(), "observer.kappa_interior",
                                                          1e300)))
    proc = _run([sys.executable, "-m", "hazard_core.study", str(path), "--policy", "binary",
                 "--json"])
    line = _one_line(proc)
    assert proc.returncode == 1 and "non-finite" in line and "step 1" in line, line
    assert proc.stdout == "", "no result may be printed"


def test_unwritable_plot_is_refused_before_the_run(tmp_path: Path) -> None:
    for target in (tmp_path / "missing" / "x.svg", tmp_path):
        proc = _run([sys.executable, "-m", "hazard_core.study", "paper", "--plot", str(target)])
        line = _one_line(proc)
        assert proc.returncode == 2 and "--plot" in line, line


@pytest.mark.ros
def test_hazard_run_refuses_an_unwritable_plot_and_a_bad_budget(tmp_path: Path) -> None:
    proc = _run([_hazard(), "run", "paper", "--plot", str(tmp_path / "no" / "x.svg")])
    assert proc.returncode == 2 and "--plot" in _one_line(proc)
    proc = _run([_hazard(), "run", "paper", "--max-memory", "lots"])
    assert proc.returncode == 2 and "--max-memory" in _one_line(proc)
    proc = _run([_hazard(), "run", "paper", "--max-memory", "10M"])
    line = _one_line(proc)
    assert proc.returncode == 2 and "'mesh.nx'" in line and "node graph" in line, line


def test_max_memory_option_of_the_study() -> None:
    need = footprint.estimate(load_scenario("paper")).simulation
    proc = _run([sys.executable, "-m", "hazard_core.study", "paper", "--max-memory",
                 str(need - 1)])
    line = _one_line(proc)
    assert proc.returncode == 2 and "'mesh.nx'" in line and "the simulation" in line, line
    for bad in ("0", "-5G", "8X", "1e30G"):
        proc = _run([sys.executable, "-m", "hazard_core.study", "paper", f"--max-memory={bad}"])
        assert proc.returncode == 2 and "--max-memory" in _one_line(proc), bad


def test_footprint_is_an_upper_bound_of_the_measured_peak() -> None:
    # An independent measurement: the peak RSS of a fresh process that builds and runs the
    # paper PDE on 120 x 120 elements (14,161 unknowns) for 3 steps.
    code = textwrap.dedent(f"""
        from hazard_core.scenario import load_scenario
        from hazard_core.simulation import simulate
        scn = load_scenario("paper").with_overrides(
            {{"mesh.nx": 120, "mesh.ny": 120, "time.t_end": 0.03}})
        simulate(scn)
        print({PEAK_KB_SNIPPET} * 1024)
    """)
    proc = _run([sys.executable, "-c", code], timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    measured = int(proc.stdout.split()[-1])
    scn = load_scenario("paper").with_overrides({"mesh.nx": 120, "mesh.ny": 120})
    predicted = footprint.estimate(scn).simulation
    assert measured <= predicted <= 2 * measured, (measured, predicted)


def test_parse_size() -> None:
    assert footprint.parse_size("8G") == 8 * 2**30
    assert footprint.parse_size("512MiB") == 512 * 2**20
    assert footprint.parse_size("1.5k") == 1536
    assert footprint.parse_size("1000000") == 10**6
    for bad in ("", "G", "-1", "8X", "0"):
        with pytest.raises(ValueError, match="allowed"):
            footprint.parse_size(bad)


def test_machine_ram_reads_meminfo(tmp_path: Path) -> None:
    info = _write(tmp_path, "meminfo", "MemTotal:       24683588 kB\nMemFree: 1 kB\n")
    assert footprint.machine_ram(info) == 24683588 * 1024
    assert footprint.machine_ram(tmp_path / "none") == 4 * 2**30


# --------------------------------------------------------------------------- declared once


def test_every_entry_is_declared_once_and_read_from_its_declaration() -> None:
    defaults = flatten(scenario_from_dict({}).to_dict())
    specs = {s.pattern: s for s in SCENARIO_SPECS}
    for pattern, e in entries():
        assert pattern in specs, pattern
        assert specs[pattern].description == e.description
        assert specs[pattern].default == e.default
        if "*" in pattern:
            continue
        want = float(e.default) if e.kind in ("number", "expr") else e.default
        assert defaults[pattern] == want, pattern
    # and nothing the parser fills in is undeclared
    declared = {p for p, _ in entries()}
    for key in defaults:
        if key.startswith(("sensors.", "boundary.")):
            parts = key.split(".")
            parts[1] = "*"
            key = ".".join(parts)
        assert key in declared or key.startswith("rationale"), key


def test_declared_ranges_are_the_validated_ones() -> None:
    # Just outside each declared numeric bound is rejected naming the key; on a closed
    # bound, accepted.
    base = _paper()
    for pattern, e in entries():
        if e.kind not in ("number", "integer") or "*" in pattern or e.lo is None:
            continue
        if pattern.startswith("guidance.") or pattern.startswith("time."):
            continue  # cross-checked with other entries (Table II band, whole steps)
        below = e.lo - 1 if e.kind == "integer" else (e.lo if e.lo_open else e.lo - 1e-9)
        with pytest.raises(ScenarioError) as info:
            scenario_from_dict(set_key(base, pattern, below))
        assert info.value.key == pattern


# --------------------------------------------------------------------------- property-based

DAMAGE = settings(derandomize=True, database=None, deadline=None, max_examples=120,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
RSS_BOUND_KB = 300_000
"""Peak RSS growth allowed over all damaged files of one test (kB): an expansion would take
gigabytes, a run of the 21 x 21 paper mesh takes a few MB."""


def _numbers(text: str) -> list[re.Match[str]]:
    return list(re.finditer(r"(?<![\w.])\d+\.?\d*(?![\w.])", text))


@st.composite
def damaged(draw: st.DrawFn) -> bytes:
    """The paper scenario's text, damaged one way."""
    text = PAPER_TEXT
    raw = text.encode()
    kind = draw(st.sampled_from(("truncate", "flip", "bomb", "nest", "number", "expression")))
    if kind == "truncate":
        return raw[: draw(st.integers(0, len(raw)))]
    if kind == "flip":
        out = bytearray(raw)
        for _ in range(draw(st.integers(1, 6))):
            out[draw(st.integers(0, len(out) - 1))] = draw(st.integers(0, 255))
        return bytes(out)
    if kind == "bomb":
        key = draw(st.sampled_from(["description", "name", "rationale", "pde", "sensors"]))
        return alias_bomb(draw(st.integers(2, 12)), draw(st.integers(2, 12)), key).encode()
    if kind == "nest":
        depth = draw(st.integers(20, 3000))
        opener, closer = draw(st.sampled_from([("[", "]"), ("{a: ", "}")]))
        key = draw(st.sampled_from(["description", "mesh", "guidance", "colour"]))
        return (text + f"\n{key}: " + opener * depth + "1" + closer * depth + "\n").encode()
    if kind == "number":
        matches = _numbers(text)
        m = matches[draw(st.integers(0, len(matches) - 1))]
        big = draw(st.sampled_from(["1" + "0" * draw(st.integers(300, 6000)), "1e999",
                                    "-1e999", ".nan", "1e-320"]))
        return (text[: m.start()] + big + text[m.end():]).encode()
    key = draw(st.sampled_from(["reaction", "source_f", "initial", "advection_x"]))
    n = draw(st.integers(50, 20000))
    expr = draw(st.sampled_from(["+".join(["x"] * n), "-" * n + "1", "(" * n + "1" + ")" * n,
                                 "*".join(["1.0001"] * n), "x**" * n + "1"]))
    data = _paper()
    data["pde"][key] = expr
    return _yaml(data).encode()


@DAMAGE
@given(damaged())
def test_a_damaged_scenario_file_loads_or_is_one_error_line(tmp_path_factory: Any,
                                                            raw: bytes) -> None:
    path = tmp_path_factory.mktemp("damaged") / "s.yaml"
    path.write_bytes(raw)
    reset_peak_rss()
    rss0 = peak_rss_kb()
    try:
        scn = load_scenario(path)
    except ScenarioError as exc:
        text = str(exc)
        assert "\n" not in text and len(text) < 1500, text[:3000]
        assert re.match(r"scenario key '[^']+' = ", text), text
    else:  # a valid scenario: it must run (a few steps, within the memory budget)
        short = scn.with_overrides({"time.t_end": 3 * scn.time.dt})
        if footprint.estimate(short).simulation < 2 * 2**30:
            with contextlib.suppress(NonFiniteStateError):  # a clear error of its own
                simulate(short)
    grown = peak_rss_kb() - rss0
    assert grown < RSS_BOUND_KB, f"peak RSS grew by {grown} kB"


@pytest.mark.slow
@settings(derandomize=True, database=None, deadline=None, max_examples=6,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(raw=damaged())
def test_a_damaged_scenario_file_through_the_study_cli(tmp_path: Path, raw: bytes) -> None:
    path = tmp_path / "s.yaml"
    path.write_bytes(raw)
    code = textwrap.dedent(f"""
        import resource, subprocess, sys
        proc = subprocess.run([sys.executable, "-m", "hazard_core.study", {str(path)!r},
                               "--policy", "binary", "--json"], capture_output=True, text=True)
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        sys.stderr.write(proc.stderr)
        print(proc.returncode, peak)
    """)
    proc = _run([sys.executable, "-c", code], timeout=300)
    rc, peak_kb = (int(v) for v in proc.stdout.split()[-2:])
    if rc == 0:
        assert proc.stderr.strip() == ""
    else:
        line = _one_line(proc)
        assert (rc, line.startswith("error: ")) in ((2, True), (1, True)), (rc, line)
    assert peak_kb < 1_000_000, f"peak RSS {peak_kb} kB"
