"""Load test of the node graph: many sensors on a fine grid in lockstep, and a long realtime soak.

Run from the repository root with the workspace built and sourced (``make build``, then
``source .venv/bin/activate && source install/setup.bash``)::

    python bench/load.py              # the issue's figures (about 10 min on an idle machine)
    python bench/load.py --quick      # 2 s of sim and a 10 min-of-sim soak (about 1 min)
    python bench/load.py --skip-record --soak-sim-s 7200 --soak-rate 20

* sensors16: ``hazard run SCENARIO --policy binary --sensors 16 --json`` in lockstep, where
  SCENARIO is the paper scenario with ``mesh.nx = mesh.ny = 60`` and ``time.t_end = --sim-s``
  (60 s: 6000 steps of dt = 0.01 s). "60 x 60 grid" is read with the project's mesh convention
  (``mesh.nx`` counts bilinear *elements*, as the paper's 21 does): 60 x 60 elements, 61 x 61
  nodes on each published field (3721 points, about 119 kB per PointCloud2), 59 x 59 = 3481
  states after the Dirichlet sides. ``--sensors 16`` keeps the paper's sensor and places 15
  copies on a circle (``hazard_bringup.cli.with_sensors``). Figures, from the run's ``timing``:
  ``missed_steps`` (steps whose health never reached the run monitor; ``hazard run`` exits 1
  in lockstep when there are any, and the count is then read from its error line),
  ``wall_s`` = ``run_s`` (start of the nodes to the health of the last step), ``startup_s``,
  ``stepping_s = run_s - startup_s``, ``mean_step_ms = stepping_s / steps``, ``cycle_ms``
  (median spacing of ``/clock`` at the monitor), ``sim_per_wall = sim_s / stepping_s``, and
  ``process_wall_s`` (launch of ``hazard run`` to its exit, teardown included). The node
  processes are sampled in ``/proc`` every ``--sample-s`` s as in ``bench/graph.py`` (found
  by cmdline and ``ROS_DOMAIN_ID`` in their environ): peak RSS is ``VmHWM``; CPU is
  ``utime + stime`` over the stepping window, as ms per step and as a share of one core.
* record: the same run once more with ``--record BAG`` (the recorder node subscribes to every
  topic of the graph, zstd chunks, the bag in a temporary directory under ``--bag-dir``,
  deleted afterwards unless ``--keep-bag``). Lost messages: every per-step topic (``/clock``,
  the three fields, ``/observer/l2_error``, ``/diagnostics`` and each sensor's measurement,
  odom and cmd_vel; odom at the default ``odom_every = 1``) must hold ``steps + 1`` messages
  (k = 0..steps); ``lost[topic] = steps + 1 - count`` (negative: extra messages). On
  ``/diagnostics`` only messages whose decoded sensor statuses
  (``hazard_msgs_py.codecs.decode_diagnostics``) are non-empty count, since nodes may add
  status-only messages, and their distinct stamps are counted too (a duplicate cannot hide a
  loss). Also the recorded run's own ``timing`` (recording costs CPU on the same 2 cores:
  ``record_slowdown = stepping_s(recorded) / stepping_s(plain)``), the bag's size and the
  recorder's CPU and RSS.
* soak: ``hazard run SOAK --mode realtime --rate --soak-rate --policy ternary --json``, where
  SOAK is the paper scenario on its own 21 x 21 mesh with ``time.dt = --soak-dt`` (0.1 s) and
  ``time.t_end = --soak-sim-s`` (3600 s: 36000 steps). At rate R the graph must step R / dt
  times per wall second; the default R = 12 is 120 steps/s, i.e. 1 h of sim in 5 min of wall,
  which needs about 0.5 core on an idle machine (``soak_cpu_cores`` says what it took). Each
  node's ``VmRSS`` is sampled every ``--soak-sample-s`` s. The stepping window [startup_s,
  run_s] is cut in tenths: the first tenth is warm-up (imports done, DDS buffers and Python's
  allocator pools filled), the median RSS of the second tenth is the baseline and the median
  of the last tenth the end value; ``growth = (end - baseline) / baseline`` per node, and
  ``soak_rss_growth`` is the worst of plant, observer and guidance (goal < 10 %). The run
  monitor inside ``hazard run`` is reported too (``monitor``) but not in the goal: it keeps
  the run record of every step by design. Also ``soak_rate`` (achieved sim seconds per wall
  second, ``timing.rate``) and ``soak_missed_steps`` (steps whose health never reached the
  monitor: realtime may drop cycles by design, so they are reported, not failed).

The machine has 2 cores and is shared: other jobs inflate every time (the 1-min load average
is recorded before and after each part, and a warning is printed above 0.5). The last output
line is a JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from graph import (  # bench/graph.py (the script's folder is on sys.path)
    BenchError,
    ProcSampler,
    ProcTrace,
    _read,
    child_env,
    hazard_command,
    progress,
    stop,
)
from report import rounded, table

NODE_RE = re.compile(r"hazard_(plant|observer|guidance|bag)/lib/")
MISSED_RE = re.compile(r"missed the health of (\d+) step")
NODES = ("plant", "observer", "guidance")
GOAL_GROWTH = 0.10


# --------------------------------------------------------------------------- /proc sampling


class RssSampler(ProcSampler):
    """bench/graph.py's sampler, which also keeps every ``VmRSS`` sample (kB) and knows the
    recorder (``hazard_bag``'s node) by name."""

    node_re = NODE_RE
    status_keys = (*ProcSampler.status_keys, "VmRSS")

    def __init__(self, domain: int, monitor_pid: int) -> None:
        super().__init__(domain, monitor_pid)
        self.rss: dict[int, list[tuple[float, int]]] = {}

    def _name(self, m: re.Match[str]) -> str:
        return "recorder" if m.group(1) == "bag" else m.group(1)

    def _record(self, trace: ProcTrace, now: float, status: dict[str, int]) -> None:
        if "VmRSS" in status:
            self.rss.setdefault(trace.pid, []).append((now, status["VmRSS"]))


def domain_in_use(domain: int) -> bool:
    """Whether a live process has this ROS_DOMAIN_ID (other engineers' runs share the box)."""
    marker = f"ROS_DOMAIN_ID={domain}".encode()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            env = _read(f"/proc/{entry}/environ")
            if env is not None and marker in env.split(b"\0"):
                return True
    return False


def free_domains(first: int | None, count: int) -> list[int]:
    if first is not None:
        return list(range(first, first + count))
    out: list[int] = []
    while len(out) < count:
        d = random.randint(100, 230)
        if d not in out and not domain_in_use(d):
            out.append(d)
    return out


# --------------------------------------------------------------------------- scenarios


def write_scenario(path: Path, overrides: dict[str, Any]) -> Path:
    from hazard_core.scenario import load_scenario

    data = load_scenario("paper").with_overrides(overrides).to_dict()
    data["name"] = path.stem
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def sensor_names(path: Path, sensors: int) -> list[str]:
    from hazard_bringup.cli import with_sensors
    from hazard_core.scenario import load_scenario

    return [s.name for s in with_sensors(load_scenario(str(path)), sensors).sensors]


# --------------------------------------------------------------------------- one run


def hazard_run(args_run: list[str], domain: int, policy: str, sample_s: float,
               timeout: float, label: str) -> dict[str, Any]:
    """One ``hazard run ... --json``, sampling /proc; its timing, the sampler and the exit."""
    cmd = [*hazard_command(), "run", *args_run, "--policy", policy, "--json",
           "--domain-id", str(domain)]
    t_launch = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(domain), stdin=subprocess.DEVNULL)
    sampler = RssSampler(domain, proc.pid)
    last_note = t_launch
    try:
        # The JSON line can outgrow a pipe buffer: keep draining with communicate (a retry
        # after its timeout loses no output), sampling in between.
        while True:
            sampler.sample()
            try:
                out, err = proc.communicate(timeout=sample_s)
                break
            except subprocess.TimeoutExpired:
                pass
            now = time.monotonic()
            if now - t_launch > timeout:
                raise BenchError(f"{label}: hazard run on domain {domain} did not finish in "
                                 f"{timeout:g} s")
            if now - last_note > 30:
                last_note = now
                progress(f"  {label}: {now - t_launch:.0f} s, 1-min load "
                         f"{os.getloadavg()[0]:.2f}")
    finally:
        stop(proc)
    wall = time.monotonic() - t_launch
    result: dict[str, Any] = {"returncode": proc.returncode, "process_wall_s": wall,
                              "sampler": sampler, "stderr": err, "timing": None}
    if proc.returncode == 0:
        doc = json.loads(out.strip().splitlines()[-1])
        result["timing"] = doc["timing"][policy]
        result["run"] = doc["runs"][policy]
    return result


def windows(res: dict[str, Any], sample_s: float) -> tuple[float, float] | None:
    """(start, end) of the stepping window in monotonic time, from the sampler's first sight
    of a node (``hazard run``'s t0 is just before it starts them) and the run's timing."""
    t0 = res["sampler"].started_at()
    timing = res["timing"]
    if t0 is None or timing is None:
        return None
    t0 -= sample_s / 2  # sampled every sample_s: first sight is late by about half of it
    return t0 + timing["startup_s"], t0 + timing["run_s"]


def node_rows(res: dict[str, Any], sample_s: float) -> dict[str, dict[str, float]]:
    """Per process: peak RSS, and CPU over the stepping window (ms/step, share of a core)."""
    sampler: RssSampler = res["sampler"]
    span = windows(res, sample_s)
    steps = res["timing"]["steps"] if res["timing"] else 0
    nodes: dict[str, dict[str, float]] = {}
    for tr in sampler.traces.values():
        row: dict[str, float] = {"peak_rss_mb": tr.hwm_kb / 1024.0}
        if span is not None and steps:
            a, b = span
            c0, c1 = tr.at(a)[0], tr.at(b)[0]
            row["cpu_ms_per_step"] = 1e3 * (c1 - c0) / steps
            row["cpu_share"] = (c1 - c0) / (b - a) if b > a else math.nan
        nodes[tr.name] = row
    return nodes


def rss_growth(res: dict[str, Any], sample_s: float,
               warmup: float = 0.1) -> dict[str, dict[str, float]]:
    """Per process: baseline (median VmRSS of the tenth after warm-up), end (median of the
    last tenth) and growth = (end - baseline) / baseline, over the stepping window."""
    span = windows(res, sample_s)
    sampler: RssSampler = res["sampler"]
    out: dict[str, dict[str, float]] = {}
    if span is None:
        return out
    a, b = span
    length = b - a
    for pid, tr in sampler.traces.items():
        pts = sampler.rss.get(pid, [])

        def med(lo: float, hi: float, pts: list[tuple[float, int]] = pts) -> float:
            vals = [kb for t, kb in pts if a + lo * length <= t <= a + hi * length]
            return statistics.median(vals) / 1024.0 if vals else math.nan

        base, end = med(warmup, 2 * warmup), med(1 - warmup, 1.0)
        inside = [kb for t, kb in pts if a <= t <= b]
        out[tr.name] = {
            "start_mb": med(0.0, warmup),
            "baseline_mb": base,
            "end_mb": end,
            "growth": (end - base) / base if base > 0 else math.nan,
            "max_mb": max(inside) / 1024.0 if inside else math.nan,
            "samples": float(len(inside)),
        }
    return out


def missed_from(res: dict[str, Any]) -> int | None:
    """Missed steps: the timing's count, or the one in ``hazard run``'s error line."""
    if res["timing"] is not None:
        return int(res["timing"]["missed_steps"])
    m = MISSED_RE.search(res["stderr"])
    return int(m.group(1)) if m else None


def check(res: dict[str, Any], label: str) -> None:
    """A failed run is an error unless it failed only by missing steps (that is a figure)."""
    if res["returncode"] != 0 and missed_from(res) is None:
        raise BenchError(f"{label}: hazard run exited with {res['returncode']}:\n"
                         f"{res['stderr'].strip()[-3000:]}")


def timing_figures(res: dict[str, Any], sim_s: float) -> dict[str, Any]:
    t = res["timing"]
    fig: dict[str, Any] = {"missed_steps": missed_from(res),
                           "process_wall_s": res["process_wall_s"],
                           "ok": res["returncode"] == 0}
    if t is not None:
        stepping = t["run_s"] - t["startup_s"]
        fig.update({"wall_s": t["run_s"], "startup_s": t["startup_s"], "stepping_s": stepping,
                    "steps": t["steps"], "cycle_ms": t["cycle_ms"],
                    "mean_step_ms": 1e3 * stepping / t["steps"],
                    "sim_per_wall": sim_s / stepping if stepping > 0 else math.nan,
                    "rate": t["rate"]})
    return fig


# --------------------------------------------------------------------------- bag


def lost_messages(bag_dir: Path, names: Sequence[str], steps: int) -> dict[str, Any]:
    """Expected minus recorded messages per topic (0 everywhere: nothing lost)."""
    from hazard_bag.reader import open_bag
    from hazard_msgs_py.codecs import decode_diagnostics, ns_from_stamp
    from hazard_msgs_py.names import Topics

    bag = open_bag(bag_dir)
    expected = steps + 1
    counts: dict[str, int] = {}
    for topic in Topics.graph(names):
        info = bag.topics.get(topic)
        counts[topic] = info.count if info is not None else 0
    diag, stamps = 0, set()
    for _m, msg in bag.decoded([Topics.DIAGNOSTICS]):
        if decode_diagnostics(msg):
            diag += 1
            stamps.add(ns_from_stamp(msg.header.stamp))
    counts[Topics.DIAGNOSTICS] = diag
    lost = {t: expected - c for t, c in counts.items()}
    size = sum(f.stat().st_size for f in bag_dir.rglob("*") if f.is_file())
    return {"expected_per_topic": expected, "counts": counts, "lost": lost,
            "lost_total": sum(v for v in lost.values() if v > 0),
            "extra_total": sum(-v for v in lost.values() if v < 0),
            "diagnostics_distinct_stamps": len(stamps),
            "bag_mb": size / 1e6, "damage": bag.damage}


def summarize_lost(lost: dict[str, int]) -> dict[str, int]:
    """The per-sensor topics folded into ``/<sensor>/...`` (summed over sensors)."""
    out: dict[str, int] = {}
    for topic, v in lost.items():
        parts = topic.split("/")
        key = f"/*/{parts[2]}" if parts[1].startswith("sensor") and len(parts) == 3 else topic
        out[key] = out.get(key, 0) + v
    return out


# --------------------------------------------------------------------------- report


def fmt(v: Any, spec: str, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:{spec}}{unit}"


def node_table(nodes: dict[str, dict[str, float]], title: str) -> str:
    nan = float("nan")
    lines = [title, f"{'process':>9} {'peak RSS MB':>11} {'CPU ms/step':>11} {'CPU share':>9}"]
    for n in ("plant", "observer", "guidance", "recorder", "monitor"):
        if n in nodes:
            row = nodes[n]
            lines.append(f"{n:>9} {row['peak_rss_mb']:11.0f} "
                         f"{row.get('cpu_ms_per_step', nan):11.3f} "
                         f"{row.get('cpu_share', nan):9.2f}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="a quick check: --sim-s 2 and --soak-sim-s 600 unless given")
    ap.add_argument("--sim-s", type=float, help="sim seconds of the lockstep runs (default 60)")
    ap.add_argument("--sensors", type=int, default=16, help="sensors of the lockstep runs")
    ap.add_argument("--grid", type=int, default=60, help="elements per axis (mesh.nx = ny)")
    ap.add_argument("--soak-sim-s", type=float,
                    help="sim seconds of the realtime soak (default 3600)")
    ap.add_argument("--soak-rate", type=float, default=12.0,
                    help="realtime rate factor of the soak (sim s per wall s)")
    ap.add_argument("--soak-dt", type=float, default=0.1, help="time.dt of the soak (s)")
    ap.add_argument("--soak-grid", type=int, default=21, help="elements per axis of the soak")
    ap.add_argument("--sample-s", type=float, default=0.5,
                    help="/proc sampling period of the lockstep runs (s)")
    ap.add_argument("--soak-sample-s", type=float, default=2.0,
                    help="/proc sampling period of the soak (s)")
    ap.add_argument("--skip-plain", action="store_true", help="skip the unrecorded run")
    ap.add_argument("--skip-record", action="store_true", help="skip the recorded run")
    ap.add_argument("--skip-soak", action="store_true", help="skip the soak")
    ap.add_argument("--bag-dir", default=tempfile.gettempdir(),
                    help="where the recorded run's bag goes (default the temp dir)")
    ap.add_argument("--keep-bag", action="store_true", help="keep the bag (path on stderr)")
    ap.add_argument("--domain-id", type=int,
                    help="first ROS domain; the bench uses it and the next 2 (default: random "
                         "unused ones in 100..230)")
    ap.add_argument("--run-timeout", type=float, default=3600.0, help="s allowed per run")
    args = ap.parse_args(argv)
    sim_s = args.sim_s if args.sim_s is not None else (2.0 if args.quick else 60.0)
    soak_s = args.soak_sim_s if args.soak_sim_s is not None else (600.0 if args.quick
                                                                   else 3600.0)
    for name, v in (("--sim-s", sim_s), ("--soak-sim-s", soak_s), ("--soak-rate", args.soak_rate),
                    ("--soak-dt", args.soak_dt), ("--sample-s", args.sample_s),
                    ("--soak-sample-s", args.soak_sample_s)):
        if not (v > 0 and math.isfinite(v)):
            ap.error(f"{name} {v}: allowed > 0")
    if args.sensors < 1 or args.grid < 2 or args.soak_grid < 2:
        ap.error("--sensors >= 1, --grid >= 2 and --soak-grid >= 2")
    if args.domain_id is not None and not 0 <= args.domain_id <= 230:
        ap.error(f"--domain-id {args.domain_id}: allowed 0..230")
    domains = free_domains(args.domain_id, 3)

    t_start = time.perf_counter()
    loads: dict[str, float] = {"before": os.getloadavg()[0]}
    work = Path(tempfile.mkdtemp(prefix="bench-load-"))
    bag_root = Path(tempfile.mkdtemp(prefix="bench-load-bag-", dir=args.bag_dir))
    fig: dict[str, Any] = {}
    parts: dict[str, Any] = {}
    try:
        scn16 = write_scenario(work / f"load_{args.grid}x{args.grid}.yaml", {
            "mesh.nx": args.grid, "mesh.ny": args.grid, "time.t_end": sim_s})
        names = sensor_names(scn16, args.sensors)
        run16 = [str(scn16), "--sensors", str(args.sensors)]
        label16 = f"{args.sensors} sensors, {args.grid}x{args.grid}, {sim_s:g} s lockstep"
        if not args.skip_plain:
            progress(f"[sensors16] {label16} (domain {domains[0]}) ...")
            res = hazard_run(run16, domains[0], "binary", args.sample_s, args.run_timeout,
                             "sensors16")
            check(res, "sensors16")
            parts["plain"] = {**timing_figures(res, sim_s), "nodes": node_rows(res, args.sample_s)}
            loads["after_plain"] = os.getloadavg()[0]
            progress(f"  done: run {fmt(parts['plain'].get('wall_s'), '.1f')} s, missed "
                     f"{parts['plain']['missed_steps']}")
        if not args.skip_record:
            bag = bag_root / "sensors16"
            progress(f"[record] {label16}, recorded (domain {domains[1]}) -> {bag} ...")
            res = hazard_run([*run16, "--record", str(bag)], domains[1], "binary",
                             args.sample_s, args.run_timeout, "record")
            check(res, "record")
            rec = {**timing_figures(res, sim_s), "nodes": node_rows(res, args.sample_s)}
            loads["after_record"] = os.getloadavg()[0]
            progress("  reading the bag ...")
            steps = round(sim_s / 0.01) if res["timing"] is None else res["timing"]["steps"]
            rec.update(lost_messages(bag, names, steps))
            parts["record"] = rec
            progress(f"  done: run {fmt(rec.get('wall_s'), '.1f')} s, lost {rec['lost_total']}, "
                     f"bag {rec['bag_mb']:.0f} MB")
        if not args.skip_soak:
            soak = write_scenario(work / "soak.yaml", {
                "mesh.nx": args.soak_grid, "mesh.ny": args.soak_grid, "time.dt": args.soak_dt,
                "time.t_end": soak_s})
            progress(f"[soak] {soak_s:g} s of sim, dt {args.soak_dt:g} s, "
                     f"{args.soak_grid}x{args.soak_grid}, realtime x{args.soak_rate:g} "
                     f"(~{soak_s / args.soak_rate:.0f} s; domain {domains[2]}) ...")
            res = hazard_run([str(soak), "--mode", "realtime", "--rate", str(args.soak_rate)],
                             domains[2], "ternary", args.soak_sample_s, args.run_timeout,
                             "soak")
            check(res, "soak")
            nodes = node_rows(res, args.soak_sample_s)
            growth = rss_growth(res, args.soak_sample_s)
            for n, g in growth.items():
                nodes.setdefault(n, {}).update({f"rss_{k}": v for k, v in g.items()})
            s = {**timing_figures(res, soak_s), "nodes": nodes}
            s["cpu_cores"] = sum(r.get("cpu_share", 0.0) for r in nodes.values())
            parts["soak"] = s
            loads["after_soak"] = os.getloadavg()[0]
            progress(f"  done: rate {fmt(s.get('rate'), '.2f')}, missed {s['missed_steps']}")
    except BenchError as exc:
        print(f"bench/load.py: error: {exc}", file=sys.stderr)
        return 1
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if args.keep_bag:
            progress(f"bag kept in {bag_root}")
        else:
            shutil.rmtree(bag_root, ignore_errors=True)

    # ---------------------------------------------------------------- figures
    plain, rec, soak_p = parts.get("plain"), parts.get("record"), parts.get("soak")
    main16 = plain or rec
    if main16 is not None:
        fig.update({
            "sensors16_missed_steps": main16["missed_steps"],
            "sensors16_wall_s": main16.get("wall_s"),
            "sensors16_stepping_s": main16.get("stepping_s"),
            "sensors16_startup_s": main16.get("startup_s"),
            "sensors16_cycle_ms": main16.get("cycle_ms"),
            "sensors16_mean_step_ms": main16.get("mean_step_ms"),
            "sensors16_sim_per_wall": main16.get("sim_per_wall"),
            "sensors16_process_wall_s": main16["process_wall_s"],
            "sensors16_peak_rss_mb": {n: r["peak_rss_mb"] for n, r in main16["nodes"].items()},
            "sensors16_cpu_ms_per_step": {n: r.get("cpu_ms_per_step")
                                          for n, r in main16["nodes"].items()},
            "sensors16_from": "plain" if plain else "record",
        })
        fig["sensors16_ok"] = main16["missed_steps"] == 0
    if rec is not None:
        fig.update({
            "record_missed_steps": rec["missed_steps"],
            "record_wall_s": rec.get("wall_s"),
            "record_stepping_s": rec.get("stepping_s"),
            "record_mean_step_ms": rec.get("mean_step_ms"),
            "record_slowdown": (rec["stepping_s"] / plain["stepping_s"]
                                if plain and "stepping_s" in plain and "stepping_s" in rec
                                else None),
            "lost_messages_total": rec["lost_total"],
            "extra_messages_total": rec["extra_total"],
            "lost_messages": summarize_lost(rec["lost"]),
            "lost_messages_per_topic": rec["lost"],
            "expected_per_topic": rec["expected_per_topic"],
            "diagnostics_distinct_stamps": rec["diagnostics_distinct_stamps"],
            "bag_mb": rec["bag_mb"],
            "bag_damage": rec["damage"],
            "record_peak_rss_mb": {n: r["peak_rss_mb"] for n, r in rec["nodes"].items()},
            "record_cpu_ms_per_step": {n: r.get("cpu_ms_per_step")
                                       for n, r in rec["nodes"].items()},
        })
        fig["no_lost_messages_ok"] = (rec["lost_total"] == 0 and rec["extra_total"] == 0
                                      and rec["diagnostics_distinct_stamps"]
                                      == rec["expected_per_topic"])
    if soak_p is not None:
        growth = {n: soak_p["nodes"][n].get("rss_growth", math.nan) for n in NODES
                  if n in soak_p["nodes"]}
        finite = {n: g for n, g in growth.items() if math.isfinite(g)}
        worst = max(finite, key=lambda n: finite[n]) if finite else None
        fig.update({
            "soak_rss_growth": finite[worst] if worst else None,
            "soak_rss_growth_node": worst,
            "soak_rss_growth_per_node": {n: soak_p["nodes"][n].get("rss_growth")
                                         for n in soak_p["nodes"]},
            "soak_rss_baseline_mb": {n: soak_p["nodes"][n].get("rss_baseline_mb")
                                     for n in soak_p["nodes"]},
            "soak_rss_end_mb": {n: soak_p["nodes"][n].get("rss_end_mb")
                                for n in soak_p["nodes"]},
            "soak_peak_rss_mb": {n: soak_p["nodes"][n]["peak_rss_mb"] for n in soak_p["nodes"]},
            "soak_sim_hours": soak_s / 3600.0,
            "soak_rate_factor": args.soak_rate,
            "soak_rate": soak_p.get("rate"),
            "soak_missed_steps": soak_p["missed_steps"],
            "soak_steps": soak_p.get("steps"),
            "soak_wall_s": soak_p.get("wall_s"),
            "soak_dt": args.soak_dt,
            "soak_grid": args.soak_grid,
            "soak_cpu_cores": soak_p["cpu_cores"],
            "soak_cpu_share": {n: r.get("cpu_share") for n, r in soak_p["nodes"].items()},
        })
        fig["soak_rss_ok"] = bool(worst is not None and finite[worst] < GOAL_GROWTH
                                  and len(finite) == len(NODES))
    loads["after"] = os.getloadavg()[0]
    fig["env"] = {"cpus": os.cpu_count(), "domains": domains, "sim_s": sim_s,
                  "sensors": args.sensors, "grid": args.grid,
                  "loadavg_1min": loads, "quick": args.quick}
    fig["wall_s"] = time.perf_counter() - t_start

    # ---------------------------------------------------------------- table
    def yes(flag: str) -> str:
        return "yes" if fig.get(flag) else "NO"

    rows: list[tuple[str, str, str, str]] = []
    if main16 is not None:
        tag = "" if plain else " (recorded run)"
        rows += [
            (f"{args.sensors} sensors, {args.grid}x{args.grid}: missed steps{tag}",
             fmt(main16["missed_steps"], "d"), "0", yes("sensors16_ok")),
            ("  run_s (start to last step)", fmt(main16.get("wall_s"), ".1f", " s"), "", ""),
            ("  start-up to first step", fmt(main16.get("startup_s"), ".2f", " s"), "", ""),
            ("  mean step, stepping_s / steps", fmt(main16.get("mean_step_ms"), ".2f", " ms"),
             "", ""),
            ("  cycle, median", fmt(main16.get("cycle_ms"), ".2f", " ms"), "", ""),
            ("  sim s per wall s", fmt(main16.get("sim_per_wall"), ".2f"), "", ""),
            ("  hazard run process wall", fmt(main16["process_wall_s"], ".1f", " s"), "", ""),
        ]
    if rec is not None:
        rows += [
            ("recorded run: missed steps", fmt(rec["missed_steps"], "d"), "0",
             "yes" if rec["missed_steps"] == 0 else "NO"),
            ("  lost messages, all topics", fmt(rec["lost_total"], "d"), "0",
             yes("no_lost_messages_ok")),
            *((f"    {t}", fmt(v, "d"), "", "") for t, v in fig["lost_messages"].items()),
            ("  /diagnostics distinct stamps", fmt(rec["diagnostics_distinct_stamps"], "d"),
             fmt(rec["expected_per_topic"], "d"), ""),
            ("  run_s (start to last step)", fmt(rec.get("wall_s"), ".1f", " s"), "", ""),
            ("  mean step", fmt(rec.get("mean_step_ms"), ".2f", " ms"), "", ""),
            ("  slowdown from recording", fmt(fig["record_slowdown"], ".2f", "x"), "", ""),
            ("  bag size (zstd)", fmt(rec["bag_mb"], ".0f", " MB"), "", ""),
        ]
    if soak_p is not None:
        rows += [
            (f"soak: worst node RSS growth ({fig['soak_rss_growth_node']})",
             fmt(fig["soak_rss_growth"], ".2%"), "< 10 %", yes("soak_rss_ok")),
            *((f"    {n}", fmt(soak_p["nodes"][n].get("rss_growth"), ".2%"), "", "")
              for n in (*NODES, "monitor") if n in soak_p["nodes"]),
            ("  sim time, rate factor", f"{soak_s / 3600:.2f} h at x{args.soak_rate:g}", "", ""),
            ("  achieved rate", fmt(soak_p.get("rate"), ".3f"), "", ""),
            ("  missed steps (realtime may drop)",
             f"{fmt(soak_p['missed_steps'], 'd')} of {fmt(soak_p.get('steps'), 'd')}", "", ""),
            ("  run_s", fmt(soak_p.get("wall_s"), ".0f", " s"), "", ""),
            ("  CPU of the graph", fmt(soak_p["cpu_cores"], ".2f", " cores"), "", ""),
        ]
    print(f"load benchmark: {os.cpu_count()} cpus; 1-min load "
          + ", ".join(f"{k} {v:.2f}" for k, v in loads.items()) + "\n")
    print(table(rows))
    for key, title in (("plain", "lockstep run, per process (CPU over the stepping window):"),
                       ("record", "recorded run, per process:")):
        if key in parts:
            print("\n" + node_table(parts[key]["nodes"], title))
    if soak_p is not None:
        print("\nsoak, per process (VmRSS MB: first tenth, baseline = second tenth, end = "
              "last tenth):")
        print(f"{'process':>9} {'start':>7} {'baseline':>8} {'end':>7} {'max':>7} "
              f"{'growth':>7} {'CPU share':>9}")
        for n in (*NODES, "monitor"):
            r = soak_p["nodes"].get(n)
            if r is None:
                continue
            print(f"{n:>9} {fmt(r.get('rss_start_mb'), '7.1f')} "
                  f"{fmt(r.get('rss_baseline_mb'), '8.1f')} {fmt(r.get('rss_end_mb'), '7.1f')} "
                  f"{fmt(r.get('rss_max_mb'), '7.1f')} {fmt(r.get('rss_growth'), '7.2%')} "
                  f"{fmt(r.get('cpu_share'), '9.2f')}")
    if max(loads.values()) > 0.5:
        print(f"\nwarning: the 1-min load average reached {max(loads.values()):.2f}; other "
              "processes share the 2 cores, so the times are inflated")
    print(f"\ntotal {fig['wall_s']:.1f} s")
    print(json.dumps(rounded(fig)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
