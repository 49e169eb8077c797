"""``hazard bag export`` and ``hazard report``: round trips and the report's content.

References: a synthetic bag written with the contract's encoders (known values, two sensors,
a non-square grid), and the paper study recorded through the node graph once per session
(``hazard run paper --record``), whose exported series are compared with the messages
decoded independently (``bag.decoded`` + ``hazard_msgs_py.codecs``) bit for bit and with the
in-process core (``hazard_core.simulation``) to 1e-9.

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_bag_export_report.py
"""

from __future__ import annotations

import math
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bag_fixtures import (
    SyntheticRun,
    decode_topic,
    png_size,
    read_csv,
    record_paper_bags,
    truncated_copy,
    write_foreign_mcap,
    write_synthetic_bag,
)
from graph_helpers import hazard_executable
from hazard_bag.errors import ForeignBagError
from hazard_bag.export import default_out, export
from hazard_bag.reader import open_bag
from hazard_bag.report import FIGURES, write_report
from hazard_bag.series import bag_scenario, load_run
from hazard_core.simulation import TrajectoryRecorder, simulate
from hazard_core.study import PAPER_EVENTS, event_time
from hazard_msgs_py import codecs
from hazard_msgs_py.names import Topics

pytestmark = pytest.mark.ros  # needs rclpy (serialization); the session fixture starts nodes

TOL = 1e-9
FIELD_CSV = {Topics.PLANT_FIELD: "field_plant.csv", Topics.OBSERVER_ESTIMATE:
             "field_estimate.csv", Topics.OBSERVER_ERROR: "field_error.csv"}
FIELD_KEY = {Topics.PLANT_FIELD: "plant", Topics.OBSERVER_ESTIMATE: "estimate",
             Topics.OBSERVER_ERROR: "error"}


@pytest.fixture(scope="session")
def paper_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The paper study (both policies, 10 s) recorded through the node graph, once."""
    return record_paper_bags(tmp_path_factory.mktemp("paper_bags"))


@pytest.fixture
def synthetic(tmp_path: Path, rng: np.random.Generator) -> SyntheticRun:
    return write_synthetic_bag(tmp_path / "bags" / "syn", rng)


def floats(rows: Sequence[Sequence[str]], col: int) -> np.ndarray:
    return np.array([float(r[col]) for r in rows])


def assert_exact(got: Any, want: Any, what: str) -> None:
    """Equal float64 arrays (NaN where NaN), no tolerance."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, f"{what}: shape {got.shape}, expected {want.shape}"
    np.testing.assert_array_equal(got, want, err_msg=what, strict=True)


def hazard(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([hazard_executable(), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def md_table(text: str, heading: str) -> list[list[str]]:
    """Body rows of the first Markdown table after ``## heading`` in ``text``."""
    lines = text.split(f"## {heading}", 1)[1].splitlines()[1:]
    end = next((i for i, ln in enumerate(lines) if ln.startswith("## ")), len(lines))
    rows = [ln for ln in lines[:end] if ln.startswith("|")]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in rows[2:]]


# ---------------------------------------------------------------------------------------------
# Synthetic bag: exact round trips of known values
# ---------------------------------------------------------------------------------------------


def test_csv_export_round_trips_known_values_exactly(synthetic: SyntheticRun,
                                                     tmp_path: Path) -> None:
    out = tmp_path / "csv"
    paths = export(open_bag(synthetic.directory), "csv", out)
    names = {p.name for p in paths}
    assert {"mass.csv", "events.csv", "positions.csv", "commands.csv", "readings.csv",
            "l2_error.csv", *FIELD_CSV.values(), "scenario.yaml"} == names
    assert all(p.parent == out for p in paths)
    n, sensors = len(synthetic.t), synthetic.sensors

    head, rows = read_csv(out / "mass.csv")
    assert head == ["t_s", "sensor", "mass", "mode"]
    assert len(rows) == synthetic.counts[Topics.DIAGNOSTICS] * len(sensors)
    for i, s in enumerate(sensors):
        mine = rows[i * n:(i + 1) * n]
        assert [r[1] for r in mine] == [s] * n
        assert_exact(floats(mine, 0), synthetic.t, f"{s} mass t")
        assert_exact(floats(mine, 2), synthetic.mass[s], f"{s} mass")
        assert [r[3] for r in mine] == synthetic.mode[s]

    head, rows = read_csv(out / "events.csv")
    assert head == ["t_s", "sensor", "mode", "mass"]
    want_events = [(s, *ev) for s in sensors for ev in synthetic.events[s]]
    assert [(r[1], float(r[0]), r[2], float(r[3])) for r in rows] == want_events

    head, rows = read_csv(out / "positions.csv")
    assert head == ["t_s", "sensor", "x_m", "y_m", "vx_mps", "vy_mps"]
    assert len(rows) == sum(synthetic.counts[Topics.odom(s)] for s in sensors)
    for i, s in enumerate(sensors):
        mine = rows[i * n:(i + 1) * n]
        assert_exact(np.column_stack([floats(mine, c) for c in range(2, 6)]),
                     synthetic.pose[s], f"{s} pose")

    head, rows = read_csv(out / "commands.csv")
    assert head == ["t_s", "sensor", "vx_mps", "vy_mps"]
    for i, s in enumerate(sensors):
        mine = rows[i * n:(i + 1) * n]
        assert_exact(np.column_stack([floats(mine, 2), floats(mine, 3)]), synthetic.cmd[s],
                     f"{s} cmd")

    head, rows = read_csv(out / "readings.csv")
    assert head == ["t_s", "sensor", "reading"]
    assert rows[n - 1][2] == "nan"  # s0's last reading: none (inoperative)
    for i, s in enumerate(sensors):
        assert_exact(floats(rows[i * n:(i + 1) * n], 2), synthetic.reading[s], f"{s} reading")

    head, rows = read_csv(out / "l2_error.csv")
    assert head == ["t_s", "error", "estimate_norm", "truth_norm"]
    assert_exact(np.column_stack([floats(rows, c) for c in (1, 2, 3)]), synthetic.l2, "l2")

    nx, ny = len(synthetic.x_nodes), len(synthetic.y_nodes)
    for topic, name in FIELD_CSV.items():
        head, rows = read_csv(out / name)
        assert head == ["t_s", "i", "j", "x_m", "y_m", "value"]
        assert len(rows) == synthetic.counts[topic] * nx * ny
        table = np.array([[float(c) for c in r] for r in rows])
        ix, iy = table[:, 1].astype(int), table[:, 2].astype(int)
        k = np.repeat(np.arange(n), nx * ny)
        assert_exact(table[:, 0], np.asarray(synthetic.t)[k], f"{name} t")
        assert_exact(table[:, 3], synthetic.x_nodes[ix], f"{name} x = x_nodes[i]")
        assert_exact(table[:, 4], synthetic.y_nodes[iy], f"{name} y = y_nodes[j]")
        assert_exact(table[:, 5], synthetic.fields[topic][k, ix, iy], f"{name} value")
        assert (iy[:nx] == 0).all() and (ix[:nx] == np.arange(nx)).all()  # rows: t, j, i


def test_npz_export_round_trips_known_values_exactly(synthetic: SyntheticRun,
                                                     tmp_path: Path) -> None:
    (path,) = export(open_bag(synthetic.directory), "npz", tmp_path / "npz")
    assert path == tmp_path / "npz" / "syn.npz"
    with np.load(path) as z:  # no allow_pickle: every array is numeric or str
        assert str(z["policy"]) == "binary"
        assert "sensors:" in str(z["scenario_yaml"])
        assert str(z["damage"]) == ""
        assert list(z["sensors"]) == synthetic.sensors
        assert_exact(z["l2/t"], synthetic.t, "l2/t")
        assert_exact(np.column_stack([z["l2/error"], z["l2/estimate_norm"],
                                      z["l2/truth_norm"]]), synthetic.l2, "l2")
        for s in synthetic.sensors:
            assert_exact(z[f"{s}/t"], synthetic.t, f"{s}/t")
            assert_exact(z[f"{s}/mass"], synthetic.mass[s], f"{s}/mass")
            assert z[f"{s}/mode"].dtype.kind == "U"
            assert z[f"{s}/mode"].tolist() == synthetic.mode[s]
            assert float(z[f"{s}/m_thresh"]) == 2.5 and float(z[f"{s}/m_max"]) == 5.0
            assert list(zip(z[f"{s}/events/t"].tolist(), z[f"{s}/events/mode"].tolist(),
                            z[f"{s}/events/m"].tolist(), strict=True)) == synthetic.events[s]
            assert_exact(np.column_stack([z[f"{s}/{c}"] for c in ("x", "y", "vx", "vy")]),
                         synthetic.pose[s], f"{s} pose")
            assert_exact(np.column_stack([z[f"{s}/cmd_vx"], z[f"{s}/cmd_vy"]]),
                         synthetic.cmd[s], f"{s} cmd")
            assert_exact(z[f"{s}/reading"], synthetic.reading[s], f"{s}/reading")
        for topic, key in FIELD_KEY.items():
            values = z[f"fields/{key}/values"]
            assert values.shape == (len(synthetic.t), 3, 5)  # (T, ny, nx)
            assert_exact(values, np.swapaxes(synthetic.fields[topic], 1, 2), key)
            assert_exact(z[f"fields/{key}/x_nodes"], synthetic.x_nodes, f"{key} x")
            assert_exact(z[f"fields/{key}/y_nodes"], synthetic.y_nodes, f"{key} y")
            assert_exact(z[f"fields/{key}/t"], synthetic.t, f"{key} t")


def test_export_default_directories_and_bad_format(synthetic: SyntheticRun) -> None:
    bag = open_bag(synthetic.directory)
    assert default_out(bag) == synthetic.directory / "export"
    paths = export(bag, "npz")
    assert paths == [synthetic.directory / "export" / "syn.npz"]
    bare = open_bag(bag.file)  # the .mcap itself: beside it
    assert default_out(bare) == bag.file.with_name(f"{bag.file.stem}_export")
    assert export(bare, "npz") == [default_out(bare) / f"{bag.file.stem}.npz"]
    with pytest.raises(ValueError, match="'xlsx': allowed csv, npz"):
        export(bag, "xlsx")


def test_report_of_one_bag_and_of_the_same_policy_twice(synthetic: SyntheticRun,
                                                        tmp_path: Path) -> None:
    bag = open_bag(synthetic.directory)
    one = write_report([bag])  # default: beside the bag
    assert one.directory == synthetic.directory.parent
    assert [p.name for p in one.files] == [*FIGURES, "report.md"]
    assert str(one).splitlines() == [str(p) for p in one.files]
    two = write_report([bag, bag], tmp_path / "twice")
    rows = md_table(two.markdown.read_text(), "Event times against the paper")
    assert [r[0] for r in rows] == ["binary (syn) #1"] * 2 + ["binary (syn) #2"] * 2
    assert {r[1] for r in rows} == {"sensitive -> averse", "m_max reached (inoperative)"}
    for p in two.figures:
        width, height = png_size(p)
        assert width >= 600 and height >= 200 and p.stat().st_size > 5000


# ---------------------------------------------------------------------------------------------
# A recorded run: independent decoding and the core
# ---------------------------------------------------------------------------------------------


def test_csv_export_of_a_recorded_run_equals_its_messages_and_the_core(
        paper_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = open_bag(paper_bags["binary"])
    out = tmp_path / "csv"
    export(bag, "csv", out)
    s = "sensor_0"
    counts = {t: info.count for t, info in bag.topics.items()}

    health = [h for hs in decode_topic(bag, Topics.DIAGNOSTICS, codecs.decode_diagnostics)
              for h in hs]
    _, mass = read_csv(out / "mass.csv")
    assert len(mass) == counts[Topics.DIAGNOSTICS] == len(health) == 1001
    assert_exact(floats(mass, 2), [h.mass for h in health], "mass")
    assert [r[3] for r in mass] == [h.mode for h in health]

    odom = decode_topic(bag, Topics.odom(s), codecs.decode_odom)
    _, pos = read_csv(out / "positions.csv")
    assert len(pos) == counts[Topics.odom(s)] == len(odom)
    assert_exact(floats(pos, 0), [o.stamp_ns / 1e9 for o in odom], "pose t")
    assert_exact(np.column_stack([floats(pos, c) for c in range(2, 6)]),
                 [(o.x, o.y, o.vx, o.vy) for o in odom], "pose")

    cmd = decode_topic(bag, Topics.cmd_vel(s), codecs.decode_cmd_vel)
    _, cmds = read_csv(out / "commands.csv")
    assert len(cmds) == counts[Topics.cmd_vel(s)] == len(cmd)
    assert_exact(np.column_stack([floats(cmds, 2), floats(cmds, 3)]),
                 [(c.vx, c.vy) for c in cmd], "cmd")

    meas = decode_topic(bag, Topics.measurement(s), codecs.decode_measurement)
    _, reads = read_csv(out / "readings.csv")
    assert len(reads) == counts[Topics.measurement(s)] == len(meas)
    assert_exact(floats(reads, 2), [m.value for m in meas], "readings")
    assert math.isnan(float(reads[-1][2]))  # dead at 5.46 s: no reading

    l2 = decode_topic(bag, Topics.OBSERVER_L2_ERROR, codecs.decode_l2)
    _, l2_rows = read_csv(out / "l2_error.csv")
    assert len(l2_rows) == counts[Topics.OBSERVER_L2_ERROR] == len(l2)
    assert_exact(np.column_stack([floats(l2_rows, c) for c in range(4)]),
                 [(e.stamp_ns / 1e9, e.error, e.estimate_norm, e.truth_norm) for e in l2], "l2")

    errors = decode_topic(bag, Topics.OBSERVER_ERROR, codecs.decode_field)
    table = np.loadtxt(out / "field_error.csv", delimiter=",", skiprows=1)
    nx, ny = len(errors[0].x_nodes), len(errors[0].y_nodes)
    assert table.shape == (counts[Topics.OBSERVER_ERROR] * nx * ny, 6)
    want = np.array([(f.stamp_ns / 1e9, i, j, f.x_nodes[i], f.y_nodes[j], f.values[i, j])
                     for f in errors[::97] for j in range(ny) for i in range(nx)])
    picked = table.reshape(len(errors), ny * nx, 6)[::97].reshape(-1, 6)
    assert_exact(picked, want, "field_error rows (every 97th stamp)")

    # The same run in-process (the graph is the core to 1e-9, test_graph.py).
    scn = bag_scenario(bag)
    assert scn is not None
    rec = TrajectoryRecorder(every=1)
    result = simulate(scn, [rec])
    np.testing.assert_allclose(floats(mass, 2), [m[0] for m in rec.mass], rtol=0, atol=TOL)
    np.testing.assert_allclose(floats(l2_rows, 1), rec.l2_error, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.column_stack([floats(pos, 2), floats(pos, 3)]),
                               [p[0] for p in rec.position], rtol=0, atol=TOL)
    assert [r[3] for r in mass] == [m[0] for m in rec.modes]
    _, events = read_csv(out / "events.csv")
    core = result.events[s]
    assert [r[2] for r in events] == [e.mode.value for e in core] == ["averse", "inoperative"]
    np.testing.assert_allclose(floats(events, 0), [e.t for e in core], rtol=0, atol=TOL)


def test_npz_export_of_a_recorded_run_equals_its_messages(paper_bags: dict[str, Path],
                                                          tmp_path: Path) -> None:
    bag = open_bag(paper_bags["ternary"])
    (path,) = export(bag, "npz", tmp_path)
    with np.load(path) as z:
        assert str(z["scenario_yaml"]) == bag.custom["hazard_guidance.scenario"]
        for topic, key in FIELD_KEY.items():
            decoded = decode_topic(bag, topic, codecs.decode_field)
            assert z[f"fields/{key}/values"].shape == (bag.topics[topic].count, 22, 22)
            assert_exact(z[f"fields/{key}/values"], [f.values.T for f in decoded], key)
            assert_exact(z[f"fields/{key}/t"], [f.stamp_ns / 1e9 for f in decoded], key)
        health = [h for hs in decode_topic(bag, Topics.DIAGNOSTICS,
                                           codecs.decode_diagnostics) for h in hs]
        assert_exact(z["sensor_0/mass"], [h.mass for h in health], "mass")
        assert z["sensor_0/mode"].tolist() == [h.mode for h in health]
        assert z["sensor_0/events/mode"].tolist() == ["neutral", "averse"]


# ---------------------------------------------------------------------------------------------
# The report of a recorded run
# ---------------------------------------------------------------------------------------------


def test_report_draws_the_figures_and_tables_the_bags_own_events(
        paper_bags: dict[str, Path], tmp_path: Path) -> None:
    bags = [open_bag(paper_bags["binary"]), open_bag(paper_bags["ternary"])]
    report = write_report(bags, tmp_path / "report")
    print(f"report of a 10 s binary + ternary pair: {report.seconds:.2f} s")
    assert [p.name for p in report.files] == [*FIGURES, "report.md"]
    for p in report.figures:
        width, height = png_size(p)
        assert width >= 800 and height >= 250, f"{p.name}: {width} x {height}"
        assert p.stat().st_size > 15_000, f"{p.name}: {p.stat().st_size} bytes"
    text = report.markdown.read_text()
    for name in FIGURES:
        assert f"]({name})" in text
    for b in bags:
        assert f"`{b.directory}`" in text and f"| {b.message_count} |" in text
    rows = {(r[0], r[1]): r[2:] for r in md_table(text, "Event times against the paper")}
    assert len(rows) == len(PAPER_EVENTS)
    names = {"averse": "sensitive -> averse", "inoperative": "m_max reached (inoperative)"}
    run = load_run(bags[0])
    for mode, name in names.items():
        ours = event_time(run.sensors["sensor_0"].events, mode)
        paper = PAPER_EVENTS[("binary", mode)]
        assert ours is not None and paper is not None
        assert rows[("binary", name)] == [f"{paper:.2f}", f"{ours:.2f}", f"{ours - paper:+.2f}"]
    assert rows[("binary", "sensitive -> averse")] == ["1.24", "1.23", "-0.01"]
    assert rows[("ternary", "sensitive -> neutral")][:2] == ["0.68", "0.64"]
    never = rows[("ternary", "m_max reached (inoperative)")]
    assert never[0] == "never" and never[1].startswith("never (m(10 s) = ") and never[2] == "ok"
    l2 = {r[0]: r[1:] for r in md_table(text, "L2(Ω) error norm")}
    for t, cell in zip((1.0, 2.0, 5.0, 10.0), l2["binary"], strict=True):
        k = int(np.argmin(np.abs(run.l2_t - t)))
        assert cell == f"{run.l2_error[k]:.4f}"
    assert "damaged" not in text


def test_truncated_bag_still_exports_and_reports_what_was_recovered(
        paper_bags: dict[str, Path], tmp_path: Path) -> None:
    src = next(paper_bags["binary"].glob("*.mcap"))
    cut = truncated_copy(src, tmp_path / "cut.mcap", 0.6)
    bag = open_bag(cut)
    assert bag.damage and bag.recovered and 0 < bag.recovered < 9009
    cli = hazard("report", str(cut), "--out", str(tmp_path / "report"))
    paths = export(bag, "csv", tmp_path / "csv")
    note = tmp_path / "csv" / "damaged.txt"
    assert note in paths and f"{bag.recovered} messages were recovered" in note.read_text()
    _, mass = read_csv(tmp_path / "csv" / "mass.csv")
    assert len(mass) == bag.topics[Topics.DIAGNOSTICS].count > 0
    out, err = cli.communicate(timeout=60)
    assert cli.returncode == 0, err
    assert str(tmp_path / "report" / "report.md") in out.splitlines()
    text = (tmp_path / "report" / "report.md").read_text()
    assert f"`{cut}` was damaged" in text
    assert f"{bag.recovered} messages were recovered" in text
    rows = {(r[0], r[1]): r[2:] for r in md_table(text, "Event times against the paper")}
    assert rows[("binary", "sensitive -> averse")][1] == "1.23"  # before the cut
    assert rows[("binary", "m_max reached (inoperative)")][1].startswith("not reached by")


# ---------------------------------------------------------------------------------------------
# Bags that are not hazard bags
# ---------------------------------------------------------------------------------------------


def test_foreign_bags_are_refused_by_name(tmp_path: Path) -> None:
    ros2 = write_foreign_mcap(tmp_path / "other_tool.mcap", "ros2")
    other = write_foreign_mcap(tmp_path / "not_ros.mcap", "protobuf")
    with pytest.raises(ForeignBagError, match="not a hazard-guidance bag"):
        export(open_bag(ros2), "csv", tmp_path / "x")
    with pytest.raises(ForeignBagError, match="not a hazard-guidance bag"):
        write_report([open_bag(ros2)], tmp_path / "x")
    assert not (tmp_path / "x").exists()
    cases = {(path, verb): hazard(*cmd)
             for path in (ros2, other)
             for verb, cmd in (("report", ("report", str(path))),
                               ("export", ("bag", "export", str(path), "--to", "csv")))}
    for (path, verb), proc in cases.items():
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 1, f"hazard {verb} {path.name}: exit {proc.returncode}\n{err}"
        assert str(path) in err and "error:" in err and "Traceback" not in err
        assert ("not a hazard-guidance bag" if path == ros2 else "profile 'protobuf'") in err
        assert out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not_ros.mcap", "other_tool.mcap"]
