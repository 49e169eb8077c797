"""Benchmark of the node graph: the lockstep cycle of the paper study against rclpy's floor.

Run from the repository root with the workspace built and sourced (``make build``, then
``source .venv/bin/activate && source install/setup.bash``)::

    python bench/graph.py                 # table + one JSON line (the last line of the output)
    python bench/graph.py --runs 3 --domain-id 150

* graph: ``--runs`` times ``hazard run paper --policy ternary --json`` (plant, observer and
  guidance as three processes, lockstep, plus the run monitor inside ``hazard run``), each on
  its own ROS domain. From each run's ``timing``: ``cycle_ms`` (median wall time between
  consecutive ``/clock`` ticks at the monitor), ``startup_s`` (start of the nodes to the first
  ``/clock``), ``run_s`` and ``steps``. While a run goes, ``/proc`` is sampled every
  ``--sample-s`` s: the node processes are those whose cmdline names hazard_plant,
  hazard_observer or hazard_guidance and whose environ has the run's ``ROS_DOMAIN_ID``; their
  peak RSS is ``VmHWM`` and their CPU time ``utime + stime``, taken over the stepping window
  [startup_s, run_s] to give CPU ms per step.
* pingpong: ``bench/pingpong.py`` as two processes (ping and pong) exchanging
  ``geometry_msgs/TwistStamped`` with the commands' QoS; one round of about
  ``--exchanges / --runs`` timed round trips (after ``--warmup``) before each graph run, so both
  figures see the same machine. A lockstep cycle is three hops (plant -> observer -> guidance
  -> plant), i.e. 1.5 round trips, plus the three nodes' work. One more round with rclpy's
  experimental C++ ``EventsExecutor`` (``--no-events`` skips it) shows what the executor costs.
* mean step: ``(run_s - startup_s) / steps``, the cycle the run really averaged. The monitor's
  median ``cycle_ms`` can collapse to the monitor's own per-message time when it falls behind
  and drains a backlog; runs where it is under half the mean step are flagged (``*``).

Figures are medians over the runs (the cycle) and over all exchanges (the round trip). The
machine has 2 cores: other jobs inflate every figure, so the 1-min load average is recorded
before and after. The last output line is a JSON object with every figure, goal flag and the
raw per-run lists.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from report import rounded, table  # bench/report.py (the script's folder is on sys.path)

HERE = Path(__file__).resolve().parent
PINGPONG = HERE / "pingpong.py"
NODE_RE = re.compile(r"hazard_(plant|observer|guidance)")
CLK_TCK = os.sysconf("SC_CLK_TCK")

GOALS = {  # figure -> (goal, unit, flag); every goal is an upper bound
    "cycle_ms": (1.5, "ms", "cycle_ok"),
    "mean_step_ms": (1.5, "ms", "mean_step_ok"),
    "cycle_to_pingpong": (3.0, "", "cycle_to_pingpong_ok"),
    "startup_s": (3.0, "s", "startup_ok"),
    "node_rss_mb": (200.0, "MB", "node_rss_ok"),
}


class BenchError(RuntimeError):
    """A child (hazard run, ping or pong) failed or did not finish in time."""


# --------------------------------------------------------------------------- /proc sampling


@dataclass
class ProcTrace:
    """One process seen during a run: samples of (monotonic s, CPU s, voluntary and
    nonvoluntary context switches) and its peak RSS."""

    name: str
    pid: int
    first_seen: float
    samples: list[tuple[float, float, int, int]] = field(default_factory=list)
    hwm_kb: int = 0

    def at(self, t: float) -> tuple[float, float, float]:
        """(CPU s, voluntary cs, nonvoluntary cs) up to monotonic time ``t``, linear between
        samples. Voluntary: the process blocked (waited for a message); nonvoluntary: it was
        preempted while runnable (other load on the cores)."""
        pts = self.samples
        if not pts:
            return (0.0, 0.0, 0.0)
        if t <= pts[0][0]:
            return pts[0][1:]
        for p0, p1 in itertools.pairwise(pts):
            if t <= p1[0]:
                w = (t - p0[0]) / (p1[0] - p0[0]) if p1[0] > p0[0] else 1.0
                return tuple(a + w * (b - a) for a, b in zip(p0[1:], p1[1:], strict=True))
        return pts[-1][1:]


def _read(path: str) -> bytes | None:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError:
        return None


class ProcSampler:
    """Finds the node processes of one ROS domain in /proc and samples them.

    Subclasses may recognise more processes (:attr:`node_re`, :meth:`_name`) and keep more
    of each ``/proc/<pid>/status`` sample (:meth:`_record`)."""

    node_re = NODE_RE
    status_keys: tuple[str, ...] = ("VmHWM", "voluntary_ctxt_switches",
                                    "nonvoluntary_ctxt_switches")

    def __init__(self, domain: int, monitor_pid: int) -> None:
        self.marker = f"ROS_DOMAIN_ID={domain}".encode()
        self.monitor_pid = monitor_pid
        self.traces: dict[int, ProcTrace] = {}
        self._ignored: set[int] = set()

    def _classify(self, pid: int) -> str | None:
        if pid == self.monitor_pid:
            return "monitor"
        cmd = _read(f"/proc/{pid}/cmdline")
        if cmd is None:
            return None
        text = cmd.replace(b"\0", b" ").decode(errors="replace")
        m = self.node_re.search(text)
        if m is None:
            if "hazard" not in text:  # a fresh fork still shows its parent's cmdline
                self._ignored.add(pid)
            return None
        env = _read(f"/proc/{pid}/environ")
        if env is None or self.marker not in env.split(b"\0"):
            self._ignored.add(pid)
            return None
        return self._name(m)

    def _name(self, m: re.Match[str]) -> str:
        """The process's name in the figures, from its :attr:`node_re` match."""
        return m.group(1)

    def _record(self, trace: ProcTrace, now: float, status: dict[str, int]) -> None:
        """Keep more of a sample (``status``: the :attr:`status_keys` found, kB or counts)."""

    def sample(self) -> None:
        now = time.monotonic()
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            pid = int(entry)
            if pid in self._ignored:
                continue
            trace = self.traces.get(pid)
            if trace is None:
                name = self._classify(pid)
                if name is None:
                    continue
                trace = self.traces[pid] = ProcTrace(name, pid, now)
            self._sample(trace, now)

    def _sample(self, trace: ProcTrace, now: float) -> None:
        stat = _read(f"/proc/{trace.pid}/stat")
        status = _read(f"/proc/{trace.pid}/status")
        if stat is None or status is None:
            return  # exited
        fields = stat[stat.rindex(b")") + 2:].split()
        cpu = (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime, proc(5) 14, 15
        found: dict[str, int] = {}
        for line in status.decode(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key in self.status_keys:
                found[key] = int(value.split()[0])
        trace.hwm_kb = max(trace.hwm_kb, found.get("VmHWM", 0))
        trace.samples.append((now, cpu, found.get("voluntary_ctxt_switches", 0),
                              found.get("nonvoluntary_ctxt_switches", 0)))
        self._record(trace, now, found)

    def started_at(self) -> float | None:
        """When the first node was seen (``hazard run``'s t0 is just before it starts them)."""
        nodes = [t.first_seen for t in self.traces.values() if t.name != "monitor"]
        return min(nodes) if nodes else None


# --------------------------------------------------------------------------- children


def child_env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1")


def stop(proc: subprocess.Popen[str], timeout: float = 5.0) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, waiting in between (``proc`` only, by its pid)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout)


def hazard_command() -> list[str]:
    exe = shutil.which("hazard")
    return [exe] if exe else [sys.executable, "-m", "hazard_bringup.cli"]


def graph_run(domain: int, sample_s: float, timeout: float,
              composed: bool = False) -> dict[str, Any]:
    """One ``hazard run paper --policy ternary --json`` (``--composed``: the three nodes in one
    process): its timing plus the /proc traces."""
    cmd = [*hazard_command(), "run", "paper", "--policy", "ternary", "--json",
           "--domain-id", str(domain), *(["--composed"] if composed else [])]
    t_launch = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(domain), stdin=subprocess.DEVNULL)
    sampler = ProcSampler(domain, proc.pid)
    try:
        while proc.poll() is None:
            sampler.sample()
            if time.monotonic() - t_launch > timeout:
                raise BenchError(f"hazard run on domain {domain} did not finish in {timeout:g} s")
            time.sleep(sample_s)
        out, err = proc.communicate(timeout=10)
    finally:
        stop(proc)
    if proc.returncode != 0:
        raise BenchError(f"hazard run exited with {proc.returncode}:\n{err.strip()}")
    timing = json.loads(out.strip().splitlines()[-1])["timing"]["ternary"]
    t0 = sampler.started_at()
    nodes: dict[str, dict[str, float]] = {}
    for tr in sampler.traces.values():
        row: dict[str, float] = {"peak_rss_mb": tr.hwm_kb / 1024.0}
        if t0 is not None:
            # Sampled every sample_s, so t0 is late by about half an interval.
            a = t0 - sample_s / 2 + timing["startup_s"]
            b = t0 - sample_s / 2 + timing["run_s"]
            (c0, v0, n0), (c1, v1, n1) = tr.at(a), tr.at(b)
            row["cpu_ms_per_step"] = 1e3 * (c1 - c0) / timing["steps"]
            row["cpu_share"] = (c1 - c0) / (b - a) if b > a else float("nan")
            row["vcsw_per_step"] = (v1 - v0) / timing["steps"]
            row["nvcsw_per_step"] = (n1 - n0) / timing["steps"]
        nodes[tr.name] = row
    missing = sorted({"plant", "observer", "guidance"} - nodes.keys())
    if missing and not composed:  # a sampling race on a loaded machine: report, keep the timing
        print(f"bench/graph.py: never saw the node process(es) {missing} in /proc (domain "
              f"{domain}); their CPU and memory are left out of this run", file=sys.stderr)
    return {"domain": domain, "timing": timing, "nodes": nodes, "missing": missing}


def pingpong_round(domain: int, count: int, warmup: int,
                   executor: str = "single") -> dict[str, Any]:
    """``count`` timed round trips between a fresh ping and pong process."""
    env = child_env(domain)
    pong = subprocess.Popen([sys.executable, str(PINGPONG), "pong", "--lifetime", "60",
                             "--executor", executor],
                            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        done = subprocess.run([sys.executable, str(PINGPONG), "ping", "--count", str(count),
                               "--warmup", str(warmup), "--executor", executor], env=env,
                              capture_output=True, text=True, timeout=60, check=False)
    finally:
        stop(pong)
    if done.returncode != 0:
        raise BenchError(f"ping exited with {done.returncode}:\n{done.stderr.strip()}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


# --------------------------------------------------------------------------- report


def progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="hazard runs (and ping-pong rounds)")
    ap.add_argument("--exchanges", type=int, default=2000, help="timed ping-pongs in all")
    ap.add_argument("--warmup", type=int, default=200, help="untimed ping-pongs per round")
    ap.add_argument("--domain-id", type=int,
                    help="first ROS domain; the bench uses it and the next 2 x runs - 1 "
                         "(default: random in 100..200)")
    ap.add_argument("--sample-s", type=float, default=0.05, help="/proc sampling period (s)")
    ap.add_argument("--run-timeout", type=float, default=25.0, help="s allowed per hazard run")
    ap.add_argument("--no-events", action="store_true",
                    help="skip the extra ping-pong round with rclpy's EventsExecutor")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs {args.runs}: allowed >= 1")
    base = args.domain_id if args.domain_id is not None else random.randint(100, 200)
    if not 0 <= base <= 231 - 3 * args.runs:
        ap.error(f"--domain-id {base}: allowed 0..{231 - 3 * args.runs}")

    t_start = time.perf_counter()
    load_before = os.getloadavg()[0]
    per_round = -(-args.exchanges // args.runs)
    runs: list[dict[str, Any]] = []
    composed: list[dict[str, Any]] = []
    rounds: list[dict[str, Any]] = []
    try:
        for i in range(args.runs):
            progress(f"[{i + 1}/{args.runs}] ping-pong, {per_round} exchanges "
                     f"(domain {base + 2 * i}) ...")
            rounds.append(pingpong_round(base + 2 * i, per_round, args.warmup))
            progress(f"[{i + 1}/{args.runs}] hazard run paper --policy ternary "
                     f"(domain {base + 2 * i + 1}) ...")
            runs.append(graph_run(base + 2 * i + 1, args.sample_s, args.run_timeout))
            progress(f"[{i + 1}/{args.runs}] hazard run paper --policy ternary --composed "
                     f"(domain {base + 2 * args.runs + 1 + i}) ...")
            composed.append(graph_run(base + 2 * args.runs + 1 + i, args.sample_s,
                                      args.run_timeout, composed=True))
        events = None
        if not args.no_events:
            progress(f"ping-pong with EventsExecutor, {per_round} exchanges "
                     f"(domain {base + 2 * args.runs}) ...")
            events = pingpong_round(base + 2 * args.runs, per_round, args.warmup, "events")
    except BenchError as exc:
        print(f"bench/graph.py: error: {exc}", file=sys.stderr)
        return 1
    load_after = os.getloadavg()[0]

    timings = [r["timing"] for r in runs]
    cycles = [t["cycle_ms"] for t in timings]
    startups = [t["startup_s"] for t in timings]
    run_ss = [t["run_s"] for t in timings]
    steps = [t["steps"] for t in timings]
    steps_per_s = [n / r for n, r in zip(steps, run_ss, strict=True)]
    mean_step = [1e3 * (t["run_s"] - t["startup_s"]) / t["steps"] for t in timings]
    samples = [s for r in rounds for s in r["samples_ms"]]
    pp_sorted = sorted(samples)
    node_names = ("plant", "observer", "guidance", "monitor")
    by_node = {n: {k: statistics.median(r["nodes"][n][k] for r in runs)
                   for k in runs[0]["nodes"][n]}
               for n in node_names if all(n in r["nodes"] for r in runs)}
    for n in by_node:  # the peak is the largest over the runs, not a median
        by_node[n]["peak_rss_mb"] = max(r["nodes"][n]["peak_rss_mb"] for r in runs)
    node_rss = {n: by_node[n]["peak_rss_mb"] for n in ("plant", "observer", "guidance")
                if n in by_node}
    if not node_rss:
        raise BenchError("no node process was seen in /proc in every run: no memory figures")
    largest = max(node_rss, key=lambda n: node_rss[n])

    fig: dict[str, Any] = {
        "cycle_ms": statistics.median(cycles),
        "pingpong_ms": statistics.median(samples),
        "startup_s": statistics.median(startups),
        "node_rss_mb": node_rss[largest],
        "mean_step_ms": statistics.median(mean_step),
    }
    fig["cycle_to_pingpong"] = fig["cycle_ms"] / fig["pingpong_ms"]
    fig["composed_cycle_ms"] = statistics.median(r["timing"]["cycle_ms"] for r in composed)
    fig["composed_cycle_ms_runs"] = [r["timing"]["cycle_ms"] for r in composed]
    # CPU of all processes per cycle: the three nodes' and the monitor's, medians over runs
    fig["cpu_ms_per_cycle"] = sum(by_node[n].get("cpu_ms_per_step", float("nan"))
                                  for n in by_node)
    # The monitor's median inter-arrival collapses to its own per-message time when it falls
    # behind and drains a backlog of /diagnostics; the mean step cannot be fooled that way.
    fig["cycle_ms_suspect_runs"] = [i for i, (c, m) in enumerate(zip(cycles, mean_step,
                                                                     strict=True))
                                    if c < 0.5 * m]
    for key, (goal, _unit, flag) in GOALS.items():
        fig[flag] = bool(fig[key] <= goal)
    fig.update({
        "run_s": statistics.median(run_ss),
        "steps": steps[0],
        "steps_per_s": statistics.median(steps_per_s),
        "mean_step_to_pingpong": fig["mean_step_ms"] / fig["pingpong_ms"],
        "pingpong_events_ms": events["median_ms"] if events else None,
        "pingpong_p90_ms": pp_sorted[int(0.9 * (len(pp_sorted) - 1))],
        "pingpong_min_ms": pp_sorted[0],
        "pingpong_n": len(samples),
        "node_rss_largest": largest,
        "nodes": by_node,
        "cycle_ms_runs": cycles,
        "startup_s_runs": startups,
        "run_s_runs": run_ss,
        "steps_per_s_runs": steps_per_s,
        "mean_step_ms_runs": mean_step,
        "pingpong_ms_rounds": [r["median_ms"] for r in rounds],
        "node_rss_mb_runs": [{n: r["nodes"][n]["peak_rss_mb"] for n in node_rss} for r in runs],
        "nodes_missed": sorted({n for r in runs for n in r["missing"]}),
        "goals": {k: g for k, (g, _u, _f) in GOALS.items()},
    })

    def ok(key: str) -> str:
        return "yes" if fig[GOALS[key][2]] else "NO"

    rows: list[tuple[str, str, str, str]] = [
        ("lockstep cycle, median of runs", f"{fig['cycle_ms']:.3f} ms", "<= 1.5 ms",
         ok("cycle_ms")),
        ("  per run", " ".join(f"{c:.3f}" + ("*" if i in fig["cycle_ms_suspect_runs"] else "")
                               for i, c in enumerate(cycles)), "", ""),
        ("mean step, (run_s - startup_s)/steps", f"{fig['mean_step_ms']:.3f} ms", "<= 1.5 ms",
         ok("mean_step_ms")),
        ("  per run", " ".join(f"{c:.3f}" for c in mean_step), "", ""),
        ("run_s (start to last step)", f"{fig['run_s']:.2f} s", "", ""),
        ("steps / run_s", f"{fig['steps_per_s']:.0f} /s", "", ""),
        ("ping-pong round trip, median", f"{fig['pingpong_ms']:.3f} ms", "", ""),
        ("ping-pong round trip, p90", f"{fig['pingpong_p90_ms']:.3f} ms", "", ""),
        ("cycle / ping-pong", f"{fig['cycle_to_pingpong']:.2f}", "<= 3",
         ok("cycle_to_pingpong")),
        ("composed cycle (--composed), median", f"{fig['composed_cycle_ms']:.3f} ms", "", ""),
        ("CPU per cycle, all processes", f"{fig['cpu_ms_per_cycle']:.2f} ms", "<= 2 ms", ""),
        ("mean step / ping-pong", f"{fig['mean_step_to_pingpong']:.2f}", "", ""),
        *([("ping-pong, EventsExecutor, median", f"{fig['pingpong_events_ms']:.3f} ms", "", "")]
          if events else []),
        ("start-up to first step", f"{fig['startup_s']:.2f} s", "<= 3 s", ok("startup_s")),
        (f"largest node peak RSS ({largest})", f"{fig['node_rss_mb']:.0f} MB", "<= 200 MB",
         ok("node_rss_mb")),
    ]
    print(f"node graph benchmark: paper, ternary, lockstep; {args.runs} runs, "
          f"{len(samples)} ping-pongs; {os.cpu_count()} cpus; 1-min load "
          f"{load_before:.2f} before, {load_after:.2f} after\n")
    print(table(rows))
    print("\nper process, median of runs (CPU over the stepping window):")
    print(f"{'process':>9} {'peak RSS MB':>11} {'CPU ms/step':>11} {'CPU share':>9} "
          f"{'vol cs/step':>11} {'invol cs/step':>13}")
    nan = float("nan")
    for n, row in by_node.items():
        print(f"{n:>9} {row['peak_rss_mb']:11.0f} {row.get('cpu_ms_per_step', nan):11.3f} "
              f"{row.get('cpu_share', nan):9.2f} {row.get('vcsw_per_step', nan):11.1f} "
              f"{row.get('nvcsw_per_step', nan):13.2f}")
    if fig["cycle_ms_suspect_runs"]:
        print("\n* the monitor's median cycle is under half the run's mean step: it drained a "
              "backlog of /diagnostics (its own speed, not the graph's); trust the mean step")
    if load_before > 0.5:
        print(f"\nwarning: 1-min load average was {load_before:.2f} before the run; other "
              "processes share the 2 cores, so the times are inflated")
    fig["env"] = {"cpus": os.cpu_count(), "runs": args.runs,
                  "domains": [base, base + 2 * args.runs - (1 if args.no_events else 0)],
                  "loadavg_1min_before": load_before, "loadavg_1min_after": load_after}
    fig["wall_s"] = time.perf_counter() - t_start
    print(f"\ntotal {fig['wall_s']:.1f} s")
    print(json.dumps(rounded(fig)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
