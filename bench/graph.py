"""Benchmark of the node graph: the lockstep cycle of the paper study against rclpy's floor.

Run from the repository root with the workspace built and sourced (``make build``, then
``source .venv/bin/activate && source install/setup.bash``)::

    python bench/graph.py                 # table + one JSON line (the last line of the output)
    python bench/graph.py --runs 3 --domain-id 150
    python bench/graph.py --only sensors16,realtime --realtime-seconds 5   # a quick look
    python bench/graph.py --executor events   # hazard run --executor events in every run

``--only`` picks sections (default all): pingpong, graph, composed, events, sensors16,
realtime. ``--executor`` is passed on to every ``hazard run`` (only when given).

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

* composed: the same run with ``--composed`` (one process): ``composed_cycle_ms``.
* sensors16: bench/core.py's ``sensors16_scenario()`` (16 sensors, 60 x 60, binary) written
  to a YAML and run ``--runs`` times as ``hazard run <yaml> --policy binary --json --duration
  D`` (D = ``--sensors16-steps`` x dt, 150 steps), lockstep. ``sensors16_step_ms`` is the
  median mean step ``(run_s - startup_s) / steps`` (``sensors16_cycle_ms`` the monitor's
  median ``/clock`` spacing); ``sensors16_cpu_ms_per_step`` all four processes' CPU. Before
  each run bench/core.py's ``bench_sensors16`` steps the same scenario in this process:
  ``sensors16_inprocess_step_ms``; ``sensors16_to_inprocess`` is the median of the per-round
  ratios (each pair seen by the same machine state).
* realtime: ``realtime_max_rate``, the highest ``hazard run paper --mode realtime --rate R
  --duration S x R`` (S = ``--realtime-seconds``, 20 s of wall time) that held R (see
  :class:`Held`: it finished, the plant's clock and the end-to-end rate >= 0.95 R, the last
  step at most ``--realtime-late-s`` (0.5 s) late, at most 5 % of the steps' health missed).
  Rates double from 1x until one fails, then bisect (geometric mean) to 10 %, within
  ``--realtime-budget-s`` (240 s) in all; each trial is in ``realtime_trials``. A failing run
  ends by hazard run's stall timeout (``--realtime-stall-s``, 5 s). One trial per rate: a
  load spike during a trial lowers the figure.

Figures are medians over the runs (the cycle) and over all exchanges (the round trip). The
machine has 2 cores: other jobs inflate every figure, so the 1-min load average is recorded
before and after. A run that fails or outlives its timeout is left out and named in
``errors``; a figure with no run left is null, with its reason in ``missed`` and under the
table. The last output line is a JSON object with every figure, goal flag and the raw
per-run lists.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import os
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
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
    "cpu_ms_per_cycle": (2.0, "ms", "cpu_ms_per_cycle_ok"),
    "sensors16_step_ms": (5.0, "ms", "sensors16_step_ok"),
}
LOWER_GOALS = {  # figure -> (goal, unit, flag); lower bounds
    "realtime_max_rate": (8.0, "x", "realtime_max_rate_ok"),
}
SECTIONS = ("pingpong", "graph", "composed", "events", "sensors16", "realtime")
"""The parts ``--only`` can pick (default: all)."""
MAX_TRIALS = 16
"""Realtime rates tried at most (the bench reserves a ROS domain for each)."""
MAX_DOMAIN = 232
"""The highest ROS domain id ``hazard run --domain-id`` accepts."""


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
                c, v, n = (a + w * (b - a) for a, b in zip(p0[1:], p1[1:], strict=True))
                return (c, v, n)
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
        # Ignored for good only on a definite answer: while a process is in execve(2), its
        # cmdline and environ read empty for a moment, and a node seen then was never seen
        # again ("never saw the node process(es) ['observer']", issue 12).
        cmd = _read(f"/proc/{pid}/cmdline")
        if not cmd:
            return None
        text = cmd.replace(b"\0", b" ").decode(errors="replace")
        m = self.node_re.search(text)
        if m is None:
            if "hazard" not in text:  # a fresh fork still shows its parent's cmdline
                self._ignored.add(pid)
            return None
        env = _read(f"/proc/{pid}/environ")
        if not env:
            return None
        if self.marker not in env.split(b"\0"):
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


def graph_run(domain: int, sample_s: float, timeout: float, composed: bool = False, *,
              scenario: str = "paper", policy: str = "ternary",
              extra: Sequence[str] = ()) -> dict[str, Any]:
    """One ``hazard run SCENARIO --policy POLICY --json [--composed] EXTRA...`` (default the
    paper, ternary, lockstep): its timing plus the /proc traces of its node processes.

    Raises BenchError (one line: hazard run's own error line) when it fails or outlives
    ``timeout`` s."""
    cmd = [*hazard_command(), "run", scenario, "--policy", policy, "--json",
           "--domain-id", str(domain), *(["--composed"] if composed else []), *extra]
    t_launch = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(domain), stdin=subprocess.DEVNULL)
    sampler = ProcSampler(domain, proc.pid)
    late = False
    try:
        while proc.poll() is None and not late:
            sampler.sample()
            late = time.monotonic() - t_launch > timeout
            time.sleep(0 if late else sample_s)
        stop(proc)  # SIGINT first: hazard run stops its nodes
        try:
            out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            raise BenchError(f"hazard run on domain {domain} did not close its output in "
                             "10 s after it stopped") from None
    finally:
        stop(proc)
    if late:
        said = [line for line in err.splitlines() if ": error: " in line or "warn" in line]
        raise BenchError(f"hazard run on domain {domain} did not finish in {timeout:g} s"
                         + (f"; it said: {said[-1]}" if said else ""))
    if proc.returncode != 0:
        said = [line for line in err.splitlines() if line.startswith("hazard run: error: ")]
        raise BenchError(f"hazard run exited with {proc.returncode}: "
                         + (said[-1].removeprefix("hazard run: error: ") if said
                            else " | ".join(err.strip().splitlines()[-3:])))
    try:
        timing: dict[str, Any] = json.loads(out.strip().splitlines()[-1])["timing"][policy]
    except (IndexError, KeyError, ValueError) as exc:
        raise BenchError(f"hazard run printed no timing for {policy} ({exc!r})") from None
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
    # a sampling race on a loaded machine: the caller reports it and keeps the timing
    missing = [] if composed else sorted({"plant", "observer", "guidance"} - nodes.keys())
    return {"domain": domain, "timing": timing, "nodes": nodes, "missing": missing,
            "wall_s": time.monotonic() - t_launch}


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


# --------------------------------------------------------------------------- sensors16


def sensors16_yaml(workdir: Path) -> tuple[Path, float]:
    """bench/core.py's sensors16 scenario written as a scenario YAML (as hazard run's
    ``run_once`` writes one), for ``hazard run <yaml>``, and its step dt (s)."""
    import yaml

    from core import sensors16_scenario  # bench/core.py (numpy, scipy, hazard_core; no ROS)

    scenario = sensors16_scenario()
    path = workdir / "sensors16.yaml"
    path.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
    return path, scenario.time.dt


def sensors16_inprocess_ms(steps: int, warmup: int) -> float:
    """Median ms per step of the same scenario in this process (bench/core.py's
    ``bench_sensors16``: ``warmup`` untimed steps, then ``steps`` timed)."""
    from core import bench_sensors16

    return float(bench_sensors16(steps, warmup)["step_ms"]["median"])


# --------------------------------------------------------------------------- realtime


@dataclass(frozen=True)
class Held:
    """When a realtime run "held" its rate R (``hazard run paper --mode realtime --rate R
    --duration seconds x R``), from its ``timing``; the window is the wall time from the
    first ``/clock`` (``startup_s``) to the health of the last step (``run_s``):

    * it finished (exit 0 within the bench's timeout: the guidance's health of the last
      step reached the run monitor, hazard run's stall timeout did not fire);
    * the plant's clock rate (``timing.rate``, first to last ``/clock``) and the end-to-end
      rate (sim duration / window) are both >= (1 - tolerance) R;
    * the last step was at most ``late_s`` late: window - duration / R <= late_s. The plant
      schedules step k at its start + k dt / R and catches up when late, so a lag only grows
      while the graph cannot keep up; the last step's is the one ``timing`` shows (a lag
      caught up during the run is not seen);
    * at most ``tolerance`` of the steps' health never reached the monitor
      (``missed_steps``: the observer or guidance skipped those steps)."""

    seconds: float = 20.0
    """Wall seconds of stepping at rate R (the sim duration is seconds x R)."""
    tolerance: float = 0.05
    late_s: float = 0.5

    def duration(self, rate: float) -> float:
        """Sim seconds of a run at ``rate`` (to 0.1 s: a whole number of the paper's steps
        and of the monitor's 0.1 s samples)."""
        return max(0.1, round(self.seconds * rate, 1))

    def problem(self, timing: dict[str, Any], rate: float) -> str | None:
        """Why the run did not hold ``rate`` (one line), or None if it did."""
        duration = self.duration(rate)
        window = timing["run_s"] - timing["startup_s"]
        floor = (1 - self.tolerance) * rate
        if not timing["rate"] >= floor:  # NaN fails too
            return f"the plant's clock ran at {timing['rate']:.2f}x < {floor:.2f}x"
        if not (window > 0 and duration / window >= floor):
            e2e = duration / window if window > 0 else math.nan
            return (f"the last step's health came {window:.2f} s after the first /clock: "
                    f"{e2e:.2f}x < {floor:.2f}x")
        if window - duration / rate > self.late_s:
            return f"the last step was {window - duration / rate:.2f} s late > {self.late_s:g} s"
        if timing["missed_steps"] > self.tolerance * timing["steps"]:
            return (f"{timing['missed_steps']} of {timing['steps']} steps' health never "
                    f"reached the monitor (> {self.tolerance:.0%})")
        return None


def realtime_trial(rate: float, domain: int, held: Held, sample_s: float, stall_s: float,
                   extra: Sequence[str]) -> dict[str, Any]:
    """One realtime run of the paper scenario at ``rate``, judged by ``held``."""
    duration = held.duration(rate)
    row: dict[str, Any] = {"rate": rate, "duration_s": duration, "domain": domain}
    t0 = time.monotonic()
    try:
        run = graph_run(domain, sample_s, held.seconds + stall_s + 45.0,
                        extra=["--mode", "realtime", "--rate", f"{rate:g}",
                               "--duration", f"{duration:g}",
                               "--stall-timeout", f"{stall_s:g}", *extra])
    except BenchError as exc:
        row.update(held=False, why=str(exc), wall_s=time.monotonic() - t0)
        return row
    t = run["timing"]
    window = t["run_s"] - t["startup_s"]
    row.update(clock_rate=t["rate"], end_to_end_rate=duration / window if window > 0 else None,
               last_late_s=window - duration / rate, missed_steps=t["missed_steps"],
               steps=t["steps"], startup_s=t["startup_s"], wall_s=run["wall_s"])
    why = held.problem(t, rate)
    row.update(held=why is None, why=why)
    return row


def search_max_rate(trial: Callable[[float, int], dict[str, Any]], budget_s: float,
                    resolution: float = 1.1, first: float = 1.0,
                    max_trials: int = 16) -> dict[str, Any]:
    """The highest rate ``trial(rate, index)`` holds: doubling from ``first`` until a rate
    fails, then bisecting (geometric mean) between the last pass and the first failure until
    they are within ``resolution`` of each other. A trial starts only if the time spent plus
    the longest trial so far stays within ``budget_s`` (and at most ``max_trials``).

    Returns ``max_rate`` (the highest rate held; None if ``first`` failed), ``bounds``
    ([highest pass, lowest fail], either None if not found), ``trials`` and ``note`` (why the
    search stopped where it did)."""
    trials: list[dict[str, Any]] = []
    t0 = time.monotonic()
    lo: float | None = None
    hi: float | None = None

    def affordable() -> bool:
        longest = max((tr["wall_s"] for tr in trials), default=0.0)
        return len(trials) < max_trials and time.monotonic() - t0 + longest <= budget_s

    def run(rate: float) -> bool:
        progress(f"  realtime: rate {rate:g} ...")
        tr = trial(rate, len(trials))
        trials.append(tr)
        progress(f"  realtime: rate {rate:g}: " + ("held" if tr["held"] else f"NOT held: "
                                                   f"{tr['why']}"))
        return bool(tr["held"])

    rate = first
    while hi is None and rate <= 1000.0 and affordable():  # the plant's rate: (0, 1000]
        if run(rate):
            lo, rate = rate, rate * 2
        else:
            hi = rate
    while lo is not None and hi is not None and hi / lo > resolution and affordable():
        mid = round(math.sqrt(lo * hi), 2)
        if run(mid):
            lo = mid
        else:
            hi = mid
    if hi is None:
        note = ("held at every rate tried (the budget, the trials or the plant's 1000x ran "
                "out before one failed)"
                if lo is not None else "no trial fitted in the budget")
    elif lo is None:
        note = f"not held at {first:g}x"
    elif hi / lo > resolution:
        note = f"budget of {budget_s:g} s spent at resolution {hi / lo:.2f} (goal {resolution})"
    else:
        note = f"resolution {hi / lo:.2f}"
    return {"max_rate": lo, "bounds": [lo, hi], "trials": trials, "note": note,
            "search_s": time.monotonic() - t0}


# --------------------------------------------------------------------------- report


def progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def cpu_ms(run: dict[str, Any]) -> float | None:
    """CPU ms per step of all four processes of a :func:`graph_run` (the three nodes and
    the monitor), or None if /proc did not show each of them."""
    rows = [run["nodes"].get(n, {}) for n in ("plant", "observer", "guidance", "monitor")]
    if not all("cpu_ms_per_step" in row for row in rows):
        return None
    return float(sum(row["cpu_ms_per_step"] for row in rows))


def median(values: Sequence[float]) -> float | None:
    """The median of the finite values, or None when there is none."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(finite) if finite else None


class Report:
    """The figures (``fig``; a missed one is None and ``why`` says why) as table rows, with a
    numbered note under the table for each missed figure."""

    def __init__(self, fig: dict[str, Any], why: dict[str, str]) -> None:
        self.fig, self.why = fig, why
        self.rows: list[tuple[str, str, str, str]] = []
        self.notes: dict[str, list[str]] = {}  # reason -> the figures it took

    def add(self, label: str, key: str, spec: str, unit: str = "", goal: str = "",
            flag: str | None = None) -> None:
        value = self.fig.get(key)
        if value is None:
            keys = self.notes.setdefault(self.why.get(key, "not measured"), [])
            keys.append(key)
            measured = f"null [{list(self.notes).index(self.why.get(key, 'not measured')) + 1}]"
        else:
            measured = f"{value:{spec}}{unit}"
        ok = self.fig.get(flag) if flag else None
        self.rows.append((label, measured, goal, "" if ok is None else "yes" if ok else "NO"))

    def text(self) -> str:
        notes = [f"[{i}] {', '.join(keys)}: {why}"
                 for i, (why, keys) in enumerate(self.notes.items(), 1)]
        return "\n".join([table(self.rows), *(["", "missed figures:", *notes] if notes else [])])


def parse_only(text: str | None) -> list[str]:
    if text is None:
        return list(SECTIONS)
    picked = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in picked if s not in SECTIONS]
    if bad or not picked:
        raise ValueError(f"--only {text}: allowed a comma-separated subset of "
                         f"{','.join(SECTIONS)}")
    return picked


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3,
                    help="hazard runs of each lockstep kind (and ping-pong rounds)")
    ap.add_argument("--only", metavar="SECTIONS",
                    help=f"a comma-separated subset of {','.join(SECTIONS)} (default: all)")
    ap.add_argument("--executor", choices=("single", "events"),
                    help="pass --executor to every hazard run (default: not passed)")
    ap.add_argument("--exchanges", type=int, default=2000, help="timed ping-pongs in all")
    ap.add_argument("--warmup", type=int, default=200, help="untimed ping-pongs per round")
    ap.add_argument("--domain-id", type=int,
                    help=f"first ROS domain; the bench uses it and the next 4 x runs + "
                         f"{MAX_TRIALS} (default: random from 100)")
    ap.add_argument("--sample-s", type=float, default=0.05, help="/proc sampling period (s)")
    ap.add_argument("--run-timeout", type=float, default=25.0,
                    help="s allowed per lockstep paper run")
    ap.add_argument("--no-events", action="store_true",
                    help="skip the extra ping-pong round with rclpy's EventsExecutor "
                    "(the same as leaving 'events' out of --only)")
    ap.add_argument("--sensors16-steps", type=int, default=150,
                    help="steps of each sensors16 hazard run (its --duration: steps x dt)")
    ap.add_argument("--sensors16-inprocess-steps", type=int, default=200,
                    help="timed in-process sensors16 steps per round (after 20 untimed)")
    ap.add_argument("--sensors16-timeout", type=float, default=120.0,
                    help="s allowed per sensors16 hazard run")
    ap.add_argument("--realtime-seconds", type=float, default=20.0,
                    help="wall s each realtime rate must hold (e.g. 5 for a quick check)")
    ap.add_argument("--realtime-budget-s", type=float, default=240.0,
                    help="wall s the realtime search may take in all")
    ap.add_argument("--realtime-late-s", type=float, default=0.5,
                    help="s the last step of a realtime run may be late")
    ap.add_argument("--realtime-stall-s", type=float, default=5.0,
                    help="hazard run's stall timeout in the realtime runs (s)")
    args = ap.parse_args(argv)
    try:
        only = parse_only(args.only)
    except ValueError as exc:
        ap.error(str(exc))
    if args.no_events and "events" in only:
        only.remove("events")
    if args.runs < 1:
        ap.error(f"--runs {args.runs}: allowed >= 1")
    for name in ("sensors16_steps", "sensors16_inprocess_steps"):
        if getattr(args, name) < 2:
            ap.error(f"--{name.replace('_', '-')} {getattr(args, name)}: allowed >= 2")
    for name in ("realtime_seconds", "realtime_budget_s", "realtime_stall_s", "run_timeout",
                 "sensors16_timeout", "sample_s"):
        if not getattr(args, name) > 0:
            ap.error(f"--{name.replace('_', '-')} {getattr(args, name)}: allowed > 0")
    n_domains = 4 * args.runs + 1 + MAX_TRIALS
    top = MAX_DOMAIN - n_domains + 1
    if top < 0:
        ap.error(f"--runs {args.runs}: too many for the {MAX_DOMAIN + 1} ROS domains")
    base = (args.domain_id if args.domain_id is not None
            else random.randint(min(100, top), top))
    if not 0 <= base <= top:
        ap.error(f"--domain-id {base}: allowed 0..{top} (the bench uses {n_domains} domains)")
    runs_n = args.runs
    d_events, d_composed = base + 2 * runs_n, base + 2 * runs_n + 1
    d_sensors16, d_realtime = base + 3 * runs_n + 1, base + 4 * runs_n + 1
    exe = ["--executor", args.executor] if args.executor else []

    t_start = time.perf_counter()
    load_before = os.getloadavg()[0]
    per_round = -(-args.exchanges // runs_n)
    runs: list[dict[str, Any]] = []
    composed: list[dict[str, Any]] = []
    rounds: list[dict[str, Any]] = []
    s16_runs: list[dict[str, Any]] = []
    s16_inproc: list[float] = []
    events: dict[str, Any] | None = None
    search: dict[str, Any] | None = None
    errors: dict[str, list[str]] = {}

    def failed(section: str, exc: BaseException) -> None:
        text = " ".join(str(exc).split()) or repr(exc)
        errors.setdefault(section, []).append(text)
        progress(f"  {section}: failed: {text}")

    with tempfile.TemporaryDirectory(prefix="bench-graph-") as tmp:
        s16_path: Path | None = None
        s16_dt = math.nan
        if "sensors16" in only:
            try:
                s16_path, s16_dt = sensors16_yaml(Path(tmp))
            except Exception as exc:  # a missed figure, not a crash
                failed("sensors16", exc)
        for i in range(runs_n):
            tag = f"[{i + 1}/{runs_n}]"
            if "pingpong" in only:
                progress(f"{tag} ping-pong, {per_round} exchanges (domain {base + 2 * i}) ...")
                try:
                    rounds.append(pingpong_round(base + 2 * i, per_round, args.warmup))
                except (BenchError, subprocess.TimeoutExpired, ValueError, IndexError) as exc:
                    failed("pingpong", exc)
            if "graph" in only:
                progress(f"{tag} hazard run paper --policy ternary "
                         f"(domain {base + 2 * i + 1}) ...")
                try:
                    runs.append(graph_run(base + 2 * i + 1, args.sample_s, args.run_timeout,
                                          extra=exe))
                except BenchError as exc:
                    failed("graph", exc)
                if runs and runs[-1]["domain"] == base + 2 * i + 1 and runs[-1]["missing"]:
                    progress(f"  never saw the node process(es) {runs[-1]['missing']} in "
                             "/proc; their CPU and memory are left out of this run")
            if "composed" in only:
                progress(f"{tag} hazard run paper --policy ternary --composed "
                         f"(domain {d_composed + i}) ...")
                try:
                    composed.append(graph_run(d_composed + i, args.sample_s, args.run_timeout,
                                              composed=True, extra=exe))
                except BenchError as exc:
                    failed("composed", exc)
            if "sensors16" in only and s16_path is not None:
                progress(f"{tag} sensors16 in-process, {args.sensors16_inprocess_steps} "
                         "steps ...")
                try:
                    s16_inproc.append(sensors16_inprocess_ms(args.sensors16_inprocess_steps,
                                                             20))
                except Exception as exc:  # a missed figure, not a crash
                    failed("sensors16_inprocess", exc)
                progress(f"{tag} hazard run sensors16 --policy binary, "
                         f"{args.sensors16_steps} steps (domain {d_sensors16 + i}) ...")
                duration = round(args.sensors16_steps * s16_dt, 9)
                try:
                    s16_runs.append(graph_run(d_sensors16 + i, args.sample_s,
                                              args.sensors16_timeout, scenario=str(s16_path),
                                              policy="binary",
                                              extra=["--duration", f"{duration:g}", *exe]))
                except BenchError as exc:
                    failed("sensors16", exc)
    if "events" in only:
        progress(f"ping-pong with EventsExecutor, {per_round} exchanges "
                 f"(domain {d_events}) ...")
        try:
            events = pingpong_round(d_events, per_round, args.warmup, "events")
        except (BenchError, subprocess.TimeoutExpired, ValueError, IndexError) as exc:
            failed("events", exc)
    held = Held(seconds=args.realtime_seconds, late_s=args.realtime_late_s)
    if "realtime" in only:
        progress(f"realtime: highest rate held {held.seconds:g} s (budget "
                 f"{args.realtime_budget_s:g} s, domains from {d_realtime}) ...")
        search = search_max_rate(
            lambda rate, j: realtime_trial(rate, d_realtime + j, held, args.sample_s,
                                           args.realtime_stall_s, exe),
            args.realtime_budget_s, max_trials=MAX_TRIALS)
    load_after = os.getloadavg()[0]

    # ----------------------------------------------------------------- figures
    fig: dict[str, Any] = {}
    why: dict[str, str] = {}

    def reason(section: str, kept: int, of: int) -> str:
        """Why a section's figure is missing."""
        if section not in only:
            return "not measured (not in --only)"
        errs = errors.get(section, [])
        if errs:
            return f"{len(errs)} of {of} run(s) failed; first: {errs[0]}"
        return f"no usable value in {kept} run(s)"

    def put(key: str, value: Any, section: str, kept: int = 0, of: int = 1) -> None:
        fig[key] = value
        if value is None:
            why[key] = reason(section, kept, of)

    timings = [r["timing"] for r in runs]
    cycles = [t["cycle_ms"] for t in timings]
    mean_step = [1e3 * (t["run_s"] - t["startup_s"]) / t["steps"] for t in timings]
    samples = [s for r in rounds for s in r["samples_ms"]]
    pp_sorted = sorted(samples)
    n_g = (len(runs), runs_n)
    put("cycle_ms", median(cycles), "graph", *n_g)
    put("pingpong_ms", median(samples), "pingpong", len(rounds), runs_n)
    put("startup_s", median([t["startup_s"] for t in timings]), "graph", *n_g)
    by_node: dict[str, dict[str, float]] = {}
    for n in ("plant", "observer", "guidance", "monitor"):
        seen = [r["nodes"][n] for r in runs if n in r["nodes"]]
        if seen:  # the peak is the largest over the runs, not a median
            keys = dict.fromkeys(k for row in seen for k in row)
            by_node[n] = {k: statistics.median(row[k] for row in seen if k in row)
                          for k in keys}
            by_node[n]["peak_rss_mb"] = max(row["peak_rss_mb"] for row in seen)
    node_rss: dict[str, float] = {n: by_node[n]["peak_rss_mb"]
                                  for n in ("plant", "observer", "guidance") if n in by_node}
    largest = max(node_rss, key=lambda n: node_rss[n]) if node_rss else None
    put("node_rss_mb", max(node_rss.values()) if node_rss else None, "graph", *n_g)
    if runs and not node_rss:
        why["node_rss_mb"] = "no node process was seen in /proc in any run"
    put("mean_step_ms", median(mean_step), "graph", *n_g)
    put("cycle_to_pingpong", fig["cycle_ms"] / fig["pingpong_ms"]
        if fig["cycle_ms"] is not None and fig["pingpong_ms"] else None,
        "graph" if fig["cycle_ms"] is None else "pingpong", *n_g)
    put("composed_cycle_ms", median([r["timing"]["cycle_ms"] for r in composed]), "composed",
        len(composed), runs_n)
    fig["composed_cycle_ms_runs"] = [r["timing"]["cycle_ms"] for r in composed]
    # CPU of all processes per cycle: the three nodes' and the monitor's, summed per run over
    # the runs where /proc showed all four, then the median
    cpu_runs = [c for c in map(cpu_ms, runs) if c is not None]
    put("cpu_ms_per_cycle", median(cpu_runs), "graph", *n_g)
    if runs and not cpu_runs:
        why["cpu_ms_per_cycle"] = "no run where /proc showed all four processes"
    fig["cpu_ms_per_cycle_runs"] = cpu_runs
    # The monitor's median inter-arrival collapses to its own per-message time when it falls
    # behind and drains a backlog of /diagnostics; the mean step cannot be fooled that way.
    fig["cycle_ms_suspect_runs"] = [i for i, (c, m) in enumerate(zip(cycles, mean_step,
                                                                     strict=True))
                                    if c < 0.5 * m]
    # sensors16: the graph's mean step against the in-process step, same run
    s16_t = [r["timing"] for r in s16_runs]
    s16_mean = [1e3 * (t["run_s"] - t["startup_s"]) / t["steps"] for t in s16_t]
    n_s = (len(s16_runs), runs_n)
    put("sensors16_step_ms", median(s16_mean), "sensors16", *n_s)
    put("sensors16_cycle_ms", median([t["cycle_ms"] for t in s16_t]), "sensors16", *n_s)
    put("sensors16_inprocess_step_ms", median(s16_inproc),
        "sensors16_inprocess" if errors.get("sensors16_inprocess") else "sensors16",
        len(s16_inproc), runs_n)
    # the ratio per round (a graph run and the in-process loop just before it: the same
    # machine state), then the median
    s16_ratio = [g / p for g, p in zip(s16_mean, s16_inproc, strict=False) if p > 0]
    put("sensors16_to_inprocess", median(s16_ratio), "sensors16", *n_s)
    s16_cpu = [c for c in map(cpu_ms, s16_runs) if c is not None]
    put("sensors16_cpu_ms_per_step", median(s16_cpu), "sensors16", *n_s)
    if s16_runs and not s16_cpu:
        why["sensors16_cpu_ms_per_step"] = "no run where /proc showed all four processes"
    if fig["sensors16_to_inprocess"] is None and "sensors16" in only:
        why["sensors16_to_inprocess"] = "needs sensors16_step_ms and _inprocess_step_ms"
    put("realtime_max_rate", search["max_rate"] if search else None, "realtime")
    if search and search["max_rate"] is None:
        first = next((t["why"] for t in search["trials"] if not t["held"]), None)
        why["realtime_max_rate"] = search["note"] + (f": {first}" if first else "")
    for key, (goal, _unit, flag) in GOALS.items():
        fig[flag] = None if fig[key] is None else bool(fig[key] <= goal)
    for key, (goal, _unit, flag) in LOWER_GOALS.items():
        fig[flag] = None if fig[key] is None else bool(fig[key] >= goal)
    put("run_s", median([t["run_s"] for t in timings]), "graph", *n_g)
    put("steps_per_s", median([t["steps"] / t["run_s"] for t in timings]), "graph", *n_g)
    fig.update({
        "steps": timings[0]["steps"] if timings else None,
        "mean_step_to_pingpong": fig["mean_step_ms"] / fig["pingpong_ms"]
        if fig["mean_step_ms"] is not None and fig["pingpong_ms"] else None,
        "pingpong_events_ms": events["median_ms"] if events else None,
        "pingpong_p90_ms": pp_sorted[int(0.9 * (len(pp_sorted) - 1))] if pp_sorted else None,
        "pingpong_min_ms": pp_sorted[0] if pp_sorted else None,
        "pingpong_n": len(samples),
        "node_rss_largest": largest,
        "nodes": by_node,
        "cycle_ms_runs": cycles,
        "startup_s_runs": [t["startup_s"] for t in timings],
        "run_s_runs": [t["run_s"] for t in timings],
        "mean_step_ms_runs": mean_step,
        "pingpong_ms_rounds": [r["median_ms"] for r in rounds],
        "node_rss_mb_runs": [{n: r["nodes"][n]["peak_rss_mb"] for n in node_rss
                              if n in r["nodes"]} for r in runs],
        "nodes_missed": sorted({n for r in runs for n in r["missing"]}),
        "sensors16_step_ms_runs": s16_mean,
        "sensors16_cycle_ms_runs": [t["cycle_ms"] for t in s16_t],
        "sensors16_startup_s_runs": [t["startup_s"] for t in s16_t],
        "sensors16_steps": s16_t[0]["steps"] if s16_t else None,
        "sensors16_inprocess_step_ms_runs": s16_inproc,
        "sensors16_to_inprocess_runs": s16_ratio,
        "sensors16_cpu_ms_per_step_runs": s16_cpu,
        "realtime_max_rate_bounds": search["bounds"] if search else None,
        "realtime_search": ({k: search[k] for k in ("note", "search_s")}
                            | {"seconds": held.seconds, "tolerance": held.tolerance,
                               "late_s": held.late_s} if search else None),
        "realtime_trials": search["trials"] if search else [],
        "goals": {k: g for k, (g, _u, _f) in (GOALS | LOWER_GOALS).items()},
    })
    if "pingpong_events_ms" not in why and events is None:
        why["pingpong_events_ms"] = reason("events", 0, 1)

    # ----------------------------------------------------------------- table
    rep = Report(fig, why)
    if "graph" in only:
        rep.add("lockstep cycle, median of runs", "cycle_ms", ".3f", " ms", "<= 1.5 ms",
                "cycle_ok")
        rep.rows.append(("  per run", " ".join(
            f"{c:.3f}" + ("*" if i in fig["cycle_ms_suspect_runs"] else "")
            for i, c in enumerate(cycles)), "", ""))
        rep.add("mean step, (run_s - startup_s)/steps", "mean_step_ms", ".3f", " ms",
                "<= 1.5 ms", "mean_step_ok")
        rep.rows.append(("  per run", " ".join(f"{c:.3f}" for c in mean_step), "", ""))
        rep.add("run_s (start to last step)", "run_s", ".2f", " s")
        rep.add("steps / run_s", "steps_per_s", ".0f", " /s")
    if "pingpong" in only:
        rep.add("ping-pong round trip, median", "pingpong_ms", ".3f", " ms")
        rep.add("ping-pong round trip, p90", "pingpong_p90_ms", ".3f", " ms")
    if {"graph", "pingpong"} <= set(only):
        rep.add("cycle / ping-pong", "cycle_to_pingpong", ".2f", "", "<= 3",
                "cycle_to_pingpong_ok")
        rep.add("mean step / ping-pong", "mean_step_to_pingpong", ".2f")
    if "composed" in only:
        rep.add("composed cycle (--composed), median", "composed_cycle_ms", ".3f", " ms")
    if "graph" in only:
        rep.add("CPU per cycle, all processes", "cpu_ms_per_cycle", ".2f", " ms", "<= 2 ms",
                "cpu_ms_per_cycle_ok")
    if "events" in only:
        rep.add("ping-pong, EventsExecutor, median", "pingpong_events_ms", ".3f", " ms")
    if "graph" in only:
        rep.add("start-up to first step", "startup_s", ".2f", " s", "<= 3 s", "startup_ok")
        rep.add(f"largest node peak RSS ({largest or '-'})", "node_rss_mb", ".0f", " MB",
                "<= 200 MB", "node_rss_ok")
    if "sensors16" in only:
        rep.add("16 sensors 60 x 60, lockstep mean step", "sensors16_step_ms", ".2f", " ms",
                "<= 5 ms", "sensors16_step_ok")
        rep.rows.append(("  per run", " ".join(f"{c:.2f}" for c in s16_mean), "", ""))
        rep.add("  monitor's median cycle", "sensors16_cycle_ms", ".2f", " ms")
        rep.add("16 sensors 60 x 60, in-process step", "sensors16_inprocess_step_ms", ".2f",
                " ms")
        rep.add("  lockstep / in-process, median of rounds", "sensors16_to_inprocess", ".1f")
        rep.add("  CPU per step, all processes", "sensors16_cpu_ms_per_step", ".1f", " ms")
    if "realtime" in only:
        rep.add(f"realtime rate held {held.seconds:g} s (paper)", "realtime_max_rate", "g",
                "x", ">= 8x", "realtime_max_rate_ok")
        if search:
            lo, hi = search["bounds"]
            rep.rows.append(("  highest pass / lowest fail",
                             f"{lo if lo is not None else '-'} / {hi if hi is not None else '-'}",
                             "", ""))
            rep.rows.append(("  trials: rate held?", " ".join(
                f"{t['rate']:g}{'+' if t['held'] else '-'}" for t in search["trials"]), "", ""))
    print(f"node graph benchmark ({', '.join(only)}); {runs_n} runs of each, "
          f"{len(samples)} ping-pongs; {os.cpu_count()} cpus; 1-min load "
          f"{load_before:.2f} before, {load_after:.2f} after"
          + (f"; hazard run --executor {args.executor}" if args.executor else "") + "\n")
    print(rep.text())
    if by_node:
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
    if search:
        print(f"\nrealtime: {search['note']}; held = finished, clock and end-to-end rate >= "
              f"{1 - held.tolerance:.2f} R, last step <= {held.late_s:g} s late, <= "
              f"{held.tolerance:.0%} of the steps' health missed")
        fails = [t for t in search["trials"] if not t["held"]]
        if fails:
            low = min(fails, key=lambda t: t["rate"])
            print(f"  lowest rate not held, {low['rate']:g}x: {low['why']}")
    if load_before > 0.5:
        print(f"\nwarning: 1-min load average was {load_before:.2f} before the run; other "
              "processes share the 2 cores, so the times are inflated")
    fig["missed"] = {k: v for k, v in why.items() if fig.get(k) is None}
    fig["errors"] = errors
    fig["env"] = {"cpus": os.cpu_count(), "runs": runs_n, "only": only,
                  "executor": args.executor, "domains": [base, base + n_domains - 1],
                  "loadavg_1min_before": load_before, "loadavg_1min_after": load_after}
    fig["wall_s"] = time.perf_counter() - t_start
    print(f"\ntotal {fig['wall_s']:.1f} s")
    print(json.dumps(rounded(fig)))
    measured = [k for k in (*GOALS, *LOWER_GOALS, "pingpong_ms", "composed_cycle_ms",
                            "sensors16_inprocess_step_ms", "pingpong_events_ms")
                if fig.get(k) is not None]
    return 0 if measured else 1


if __name__ == "__main__":
    raise SystemExit(main())
