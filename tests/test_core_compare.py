"""The policy study (hazard_core.compare): its draw, statistics, CLI and executors.

The study runs here on tiny cases (a coarse mesh, 0.5 s or less, the paper-oracle
configurations, which need no estimator covariance); the N = 200 table is in the README.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from hazard_core import compare
from hazard_core.compare import (
    CONFIGS,
    DISTRIBUTIONS,
    START,
    Study,
    Task,
    bootstrap_ci,
    draw_scenario,
    paired_ratios,
    summarize,
)
from hazard_core.scenario import load_scenario, scenario_from_dict

TINY = ["--scenarios", "2", "--mesh", "6", "--t-end", "0.5", "--workers", "0", "--configs",
        "ternary/error,binary/error", "--oracle", "ternary/error", "--json"]
"""A tiny study, in this process (``--workers 0``); the executors' test replaces that."""


def run_main(argv: Sequence[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = compare.main(list(argv))
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def paper() -> Any:
    return load_scenario("paper")


@pytest.fixture
def no_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any simulation started fails the test: a bad input must stop the study before."""
    def boom(*_a: Any, **_k: Any) -> Any:
        raise AssertionError("a run started")
    monkeypatch.setattr(compare, "simulate", boom)
    monkeypatch.setattr(compare, "run_study", boom)


# --------------------------------------------------------------------------- the draw


def test_draw_is_reproducible_and_independent_of_n(paper: Any) -> None:
    a = draw_scenario(paper, 7, 3)
    assert a == draw_scenario(paper, 7, 3)
    assert a != draw_scenario(paper, 7, 4)
    assert a != draw_scenario(paper, 8, 3)
    small = [t.scenario for t in Study(scenarios=3, seed=7, configs=("ternary/error",),
                                       oracle="ternary/error").tasks(paper)]
    large = [t.scenario for t in Study(scenarios=5, seed=7, configs=("ternary/error",),
                                       oracle="ternary/error").tasks(paper)]
    assert small == large[:4]
    assert small[3] == a


def test_index_zero_is_the_paper_scenario(paper: Any) -> None:
    data = draw_scenario(paper, 5, 0)
    assert data["parameters"] == paper.to_dict()["parameters"]
    assert data["sensors"] == paper.to_dict()["sensors"]
    assert data["time"]["seed"] == 5 * 100003


def test_draw_follows_the_documented_distributions(paper: Any) -> None:
    n = 400
    draws = [draw_scenario(paper, 1, i, sensors_max=4) for i in range(1, n + 1)]
    for name, (law, lo, hi) in DISTRIBUTIONS.items():
        v = np.array([d["parameters"][name] for d in draws])
        assert np.all((v >= lo) & (v <= hi)), name
        x = np.log(v) if law == "loguniform" else v
        a, b = (math.log(lo), math.log(hi)) if law == "loguniform" else (lo, hi)
        u = (x - a) / (b - a)            # U(0, 1) if the law is right
        assert abs(u.mean() - 0.5) < 4 * math.sqrt(1 / 12 / n), name
        assert abs(u.var() - 1 / 12) < 0.015, name
        # the module docstring's table states the law and bounds
        text = f"log-uniform [{lo:g}, {hi:g}]" if law == "loguniform" else f"U({lo:g}, {hi:g})"
        row = next(line for line in (compare.__doc__ or "").splitlines()
                   if line.startswith(name + " "))
        assert text in row, (name, row)
    counts = np.array([len(d["sensors"]) for d in draws])
    assert set(counts) == {1, 2, 3, 4}
    starts = np.array([s["position"] for d in draws for s in d["sensors"].values()])
    assert np.all((starts >= START[0]) & (starts <= START[1]))
    first = paper.to_dict()["sensors"]["sensor_0"]
    for d in draws[:20]:
        for s in d["sensors"].values():
            assert {k: v for k, v in s.items() if k != "position"} == \
                {k: v for k, v in first.items() if k != "position"}
        scenario_from_dict(d)


def test_every_configuration_sets_what_its_name_says(paper: Any) -> None:
    for name in CONFIGS:
        scn = paper.with_overrides(compare.study_overrides(name))
        g = scn.sensors[0].guidance
        policy, _, info = name.partition("/")
        assert g.policy == policy
        assert scn.sensors[0].noise == 0.01 and g.dose == "positive"
        paper_oracle = name in ("binary/error", "ternary/error")
        assert scn.observer.kind == ("luenberger" if paper_oracle else "kalman"), name
        if info:
            assert g.information == info.split("-")[0]
            assert g.averse == ("hazard" if info.endswith("-hazard") else "information")


# --------------------------------------------------------------------------- statistics


def test_bootstrap_interval_of_the_median_covers_at_its_level() -> None:
    rng = np.random.default_rng(11)
    trials, hits, widths = 300, 0, []
    for _ in range(trials):
        x = rng.standard_normal(41)
        lo, hi = bootstrap_ci(x, rng, resamples=400)
        hits += lo <= 0.0 <= hi
        widths.append(hi - lo)
    # binomial(300, 0.95): 3 standard deviations is +-0.038
    assert 0.90 <= hits / trials <= 0.99
    # the median's asymptotic s.e. is sqrt(pi / 2 / n): the width is about 2 x 1.96 of it
    se = math.sqrt(math.pi / 2 / 41)
    assert 0.75 < float(np.median(widths)) / (2 * 1.96 * se) < 1.25


def test_bootstrap_interval_of_the_mean_matches_the_normal_interval() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal(200) * 2.0 + 5.0
    lo, hi = bootstrap_ci(x, np.random.default_rng(0), resamples=4000, stat=np.mean)
    half = 1.96 * x.std(ddof=1) / math.sqrt(x.size)
    assert lo == pytest.approx(x.mean() - half, abs=0.1 * half)
    assert hi == pytest.approx(x.mean() + half, abs=0.1 * half)


def test_bootstrap_is_seeded() -> None:
    x = np.arange(10.0)
    assert bootstrap_ci(x, np.random.default_rng(1)) == bootstrap_ci(x, np.random.default_rng(1))
    with pytest.raises(ValueError, match="empty"):
        bootstrap_ci([], np.random.default_rng(1))


def _run(i: int, **values: Any) -> dict[str, Any]:
    base = {"index": i, "config": "", "mean_l2": 1.0, "final_l2": 1.0, "dose": 0.5,
            "survival": 1.0, "first_averse": None, "sensors": 1, "reached_thresh": 0,
            "reached_max": 0}
    return {**base, **values}


def test_paired_ratio_is_per_scenario_then_the_median() -> None:
    oracle = {i: _run(i, mean_l2=v) for i, v in enumerate([1.0, 2.0, 10.0])}
    other = {i: _run(i, mean_l2=v) for i, v in enumerate([3.0, 1.0, 10.0])}
    ratios, skipped = paired_ratios(other, oracle, "mean_l2")
    assert ratios == [3.0, 0.5, 1.0] and skipped == 0
    doc = summarize({"ternary/error": oracle, "ternary/variance": other}, seed=0,
                    oracle="ternary/error", resamples=200)
    # median of the ratios (1), not the ratio of the medians (3 / 2)
    assert doc["ternary/variance"]["mean_l2_vs_oracle"]["median"] == 1.0
    assert doc["ternary/variance"]["mean_l2"]["median"] == 3.0
    assert doc["ternary/error"]["mean_l2_vs_oracle"]["median"] == 1.0
    zero = {i: _run(i, dose=v) for i, v in enumerate([0.0, 0.5, 0.25])}
    ratios, skipped = paired_ratios(other, zero, "dose")
    assert ratios == [1.0, 2.0] and skipped == 1


def test_survival_first_averse_and_exposure_figures() -> None:
    runs = {0: _run(0, survival=1.0, first_averse=2.0, reached_thresh=1),
            1: _run(1, survival=0.0, first_averse=1.0, reached_thresh=1, reached_max=1),
            2: _run(2, survival=0.5, sensors=2, reached_thresh=1, reached_max=1),
            3: _run(3, survival=1.0)}
    fig = summarize({"ternary/error": runs}, seed=0, oracle="ternary/error",
                    resamples=300)["ternary/error"]
    assert fig["survival"]["mean"] == pytest.approx(0.625)
    assert 0.0 <= fig["survival"]["ci95"][0] <= 0.625 <= fig["survival"]["ci95"][1] <= 1.0
    assert fig["first_averse"]["median"] == 1.5
    assert (fig["first_averse"]["n"], fig["first_averse"]["of"]) == (2, 4)
    assert fig["exposure"] == {"m_thresh": 3 / 5, "m_max": 2 / 5, "sensors": 5}


# --------------------------------------------------------------------------- the CLI


def test_json_schema_and_paired_ratios_from_the_runs() -> None:
    rc, out, err = run_main(TINY)
    assert rc == 0, err
    doc = json.loads(out)
    assert (doc["n"], doc["seed"], doc["runs_per_config"]) == (2, 0, 3)
    assert list(doc["configs"]) == ["ternary/error", "binary/error"]
    for fig in doc["configs"].values():
        for m in ("mean_l2", "final_l2", "dose", "mean_l2_vs_oracle", "final_l2_vs_oracle",
                  "dose_vs_oracle"):
            lo, hi = fig[m]["ci95"]
            assert lo <= fig[m]["median"] <= hi and fig[m]["n"] == 3, m
        assert set(fig["survival"]) == {"mean", "ci95", "n"}
        assert set(fig["first_averse"]) == {"median", "ci95", "n", "of"}
        assert set(fig["exposure"]) == {"m_thresh", "m_max", "sensors"}
    runs = doc["runs"]
    assert [r["index"] for r in runs["binary/error"]] == [0, 1, 2]
    for m in ("mean_l2", "final_l2", "dose"):
        ratios = [b[m] / o[m] for b, o in zip(runs["binary/error"], runs["ternary/error"],
                                               strict=True)]
        assert doc["configs"]["binary/error"][f"{m}_vs_oracle"]["median"] == \
            float(np.median(ratios))
        assert doc["configs"]["binary/error"][m]["median"] == \
            float(np.median([r[m] for r in runs["binary/error"]]))


def test_run_metrics_against_an_independent_recording(paper: Any) -> None:
    """mean_l2 is the trapezoid time-mean of the recorded L2 error; dose is m(T)/m_max."""
    from hazard_core.simulation import TrajectoryRecorder, simulate
    data = draw_scenario(paper, 0, 1, mesh=6, t_end=0.3)
    ov = compare.study_overrides("ternary/error")
    res = compare.run_task(Task(1, "ternary/error", data, ov))
    rec = TrajectoryRecorder(every=1)
    result = simulate(scenario_from_dict(data).with_overrides(ov), [rec])
    t, e = np.array(rec.t), np.array(rec.l2_error)
    assert res["mean_l2"] == pytest.approx(float(np.sum(np.diff(t) * (e[1:] + e[:-1]) / 2))
                                           / 0.3, rel=1e-12)
    assert res["final_l2"] == e[-1]
    assert res["dose"] == pytest.approx(rec.mass[-1][0] / paper.sensors[0].guidance.m_max)
    assert res["survival"] == float(result.guidance.meters[0].alive)


def test_plots_are_svg_naming_every_configuration(tmp_path: Any) -> None:
    ratios, plane = tmp_path / "r.svg", tmp_path / "p.svg"
    rc, _, err = run_main([*TINY, "--plot", str(ratios), "--plot-plane", str(plane)])
    assert rc == 0, err
    for path, names in ((ratios, ["binary/error"]), (plane, ["ternary/error", "binary/error"])):
        root = ET.fromstring(path.read_text())
        texts = " ".join(t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}text"))
        for name in names:
            assert name in texts
        assert root.find("{http://www.w3.org/2000/svg}circle") is not None


def test_unknown_configuration_exits_2_before_anything_runs(no_runs: None) -> None:
    rc, out, err = run_main(["--configs", "ternary/error,ternary/oracle"])
    assert (rc, out) == (2, "")
    assert err.count("\n") == 1
    assert "'ternary/oracle'" in err and "--configs" in err
    for name in CONFIGS:
        assert name in err


@pytest.mark.parametrize("argv, option", [
    (["--sensors-max", "5"], "--sensors-max"),
    (["--scenarios", "-1"], "--scenarios"),
    (["--workers", "-1"], "--workers"),
    (["--workers", "2", "--dask", "tcp://127.0.0.1:1"], "--workers"),
    (["--oracle", "nope"], "--oracle"),
    (["--mesh", "1"], "mesh.nx"),
    (["--t-end", "-1"], "time.t_end"),
])
def test_bad_options_exit_2_with_one_line(no_runs: None, argv: list[str], option: str) -> None:
    rc, out, err = run_main(argv)
    assert (rc, out) == (2, "")
    assert err.count("\n") == 1 and option in err, err


def test_unreachable_dask_exits_2_before_anything_runs(no_runs: None) -> None:
    rc, out, err = run_main([*TINY, "--workers", "1", "--dask", "tcp://127.0.0.1:1",
                             "--dask-timeout", "1"])
    assert (rc, out) == (2, "")
    assert err.count("\n") == 1 and "--dask" in err and "tcp://127.0.0.1:1" in err


def test_a_failed_run_names_scenario_and_configuration(
        monkeypatch: pytest.MonkeyPatch, paper: Any) -> None:
    def fail(*_a: Any, **_k: Any) -> Any:
        raise FloatingPointError("overflow")
    monkeypatch.setattr(compare, "simulate", fail)
    study = Study(scenarios=1, configs=("ternary/error",), oracle="ternary/error", mesh=6,
                  t_end=0.1)
    with pytest.raises(compare.RunError,
                       match=r"^scenario 0 \(paper\), configuration ternary/error: "
                             r"FloatingPointError: overflow$"):
        compare.run_study(study, study.tasks(paper))


def test_a_failed_run_exits_1_with_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*_a: Any, **_k: Any) -> Any:
        raise compare.RunError("scenario 1 (x), configuration static: ValueError: v")
    monkeypatch.setattr(compare, "run_study", fail)
    rc, out, err = run_main(TINY)
    assert (rc, out, err) == (1, "", "error: scenario 1 (x), configuration static: "
                                     "ValueError: v\n")


def test_study_dispatches_compare() -> None:
    from hazard_core import study
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert study.main(["compare", *TINY]) == 0
    assert json.loads(out.getvalue())["n"] == 2


def test_progress_bar_only_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True
    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    with contextlib.redirect_stdout(io.StringIO()):
        assert compare.main(TINY) == 0
    text = tty.getvalue()
    assert "6/6 runs" in text and text.endswith("\n")
    rc, _, err = run_main(TINY)   # a StringIO is no terminal
    assert rc == 0 and err == ""


def test_same_json_for_one_or_two_workers_and_a_dask_cluster(paper: Any) -> None:
    """Also with a Kalman configuration: its dense linear algebra runs with a single-threaded
    BLAS in the pool's workers and a multi-threaded one in this process (Dask in-process)."""
    distributed = pytest.importorskip("distributed")
    argv = [*TINY[:6], "--configs", "ternary/error,ternary/error-kalman", "--json"]
    rc1, one, _ = run_main([*argv, "--workers", "1"])
    rc2, two, _ = run_main([*argv, "--workers", "2"])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        rc3, dask, err = run_main([*argv, "--dask", cluster.scheduler_address])
    rc0, here, _ = run_main([*argv, "--workers", "0"])
    assert (rc0, rc1, rc2, rc3) == (0, 0, 0, 0), err
    assert one == two == dask == here
    study = Study(scenarios=2, configs=("ternary/error", "ternary/error-kalman"), mesh=6,
                  t_end=0.5)
    in_process = compare.run_study(study, study.tasks(paper))
    assert json.dumps(in_process) == one.strip()


def test_text_and_markdown_tables_have_a_row_per_configuration() -> None:
    rc, text, _ = run_main(TINY[:-1])
    assert rc == 0
    lines = text.splitlines()
    assert lines[0].startswith("policy study: 2 random scenarios + the paper's, seed 0")
    assert [ln.split()[0] for ln in lines[3:]] == ["ternary/error", "binary/error"]
    rc, md, _ = run_main([*TINY[:-1], "--markdown"])
    rows = [ln for ln in md.splitlines() if ln.startswith("| `")]
    assert rc == 0 and [r.split("`")[1] for r in rows] == ["ternary/error", "binary/error"]
    assert all(r.count("|") == 10 for r in rows)
