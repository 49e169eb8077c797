"""Benchmark of the bags: what recording costs a lockstep run, and how fast a report is made.

Run from the repository root with the workspace built and sourced (``make build``, then
``source .venv/bin/activate && source install/setup.bash``)::

    python bench/bags.py              # table + one JSON line (the last line of the output)
    python bench/bags.py --runs 5

* record_overhead: ``--runs`` pairs of ``hazard run paper --policy binary --json`` (the full
  10 s lockstep paper run, 1001 steps), one plain and one with ``--record`` (every topic of the
  graph, zstd chunks), alternating so both see the same machine. From each run's ``timing``
  the stepping time ``run_s - startup_s`` (first /clock to the last health); the figure is the
  ratio of the medians, recording over not recording. Goal <= 1.2.
* report_s: median over ``--runs`` of the wall time to open one recorded 10 s bag and write
  the whole report (``hazard_bag.report.write_report``: four PNGs and report.md), in-process
  after a warm-up (imports and matplotlib's font cache are not counted). Goal <= 5 s.
  ``report_pair_s`` is the same for the binary and ternary bags together, as ``make demo``.

The machine has 2 cores; other jobs inflate every figure (the 1-min load average is recorded).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from report import rounded, table  # bench/report.py (the script's folder is on sys.path)


def hazard_run(extra: list[str], domain: int, policy: str = "binary") -> dict[str, Any]:
    cmd = ["hazard", "run", "paper", "--policy", policy, "--json", "--domain-id",
           str(domain), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    timing: dict[str, Any] = json.loads(proc.stdout)["timing"][policy]
    return timing


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench-bags-"))
    plain: list[float] = []
    recorded: list[float] = []
    bags: list[Path] = []
    try:
        for i in range(args.runs):
            for rec in (False, True):
                domain = random.randint(100, 230)
                extra: list[str] = []
                if rec:
                    bags.append(tmp / f"run{i}")
                    extra = ["--record", str(bags[-1])]
                t = hazard_run(extra, domain)
                (recorded if rec else plain).append(t["run_s"] - t["startup_s"])
                print(f"run {i + 1}/{args.runs} {'recorded' if rec else 'plain   '}: "
                      f"{(recorded if rec else plain)[-1]:.2f} s", file=sys.stderr)
        ternary = tmp / "ternary"
        hazard_run(["--record", str(ternary)], random.randint(100, 230), "ternary")
        from hazard_bag.reader import open_bag
        from hazard_bag.report import write_report

        write_report([open_bag(bags[0])], str(tmp / "warmup"))
        single: list[float] = []
        pair: list[float] = []
        for i in range(args.runs):
            t0 = time.perf_counter()
            write_report([open_bag(bags[i % len(bags)])], str(tmp / f"r{i}"))
            single.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            write_report([open_bag(bags[0]), open_bag(ternary)], str(tmp / f"p{i}"))
            pair.append(time.perf_counter() - t0)
        bag_mb = sum(f.stat().st_size for f in bags[0].iterdir()) / 1e6
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    ratio = statistics.median(recorded) / statistics.median(plain)
    figures: dict[str, Any] = {
        "record_overhead": ratio,
        "record_overhead_ok": ratio <= 1.2,
        "plain_run_s": statistics.median(plain),
        "recorded_run_s": statistics.median(recorded),
        "report_s": statistics.median(single),
        "report_s_ok": statistics.median(single) <= 5.0,
        "report_pair_s": statistics.median(pair),
        "bag_mb": bag_mb,
        "raw": {"plain_run_s": plain, "recorded_run_s": recorded, "report_s": single,
                "report_pair_s": pair},
        "env": {"loadavg_1min_before": load_before, "loadavg_1min_after": os.getloadavg()[0],
                "runs": args.runs},
    }
    print(table([
        ("record_overhead (recorded / plain stepping)", f"{ratio:.3f}", "<= 1.2",
         "yes" if ratio <= 1.2 else "NO"),
        ("plain run, stepping (s, median)", f"{figures['plain_run_s']:.2f}", "", ""),
        ("recorded run, stepping (s, median)", f"{figures['recorded_run_s']:.2f}", "", ""),
        ("report_s (one 10 s bag)", f"{figures['report_s']:.2f}", "<= 5",
         "yes" if figures["report_s_ok"] else "NO"),
        ("report_pair_s (binary + ternary)", f"{figures['report_pair_s']:.2f}", "", ""),
        ("bag size, 10 s run, zstd (MB)", f"{bag_mb:.1f}", "", ""),
    ]))
    if load_before > 0.5:
        print(f"warning: load average {load_before:.2f} before the runs: figures inflated")
    print(json.dumps(rounded(figures)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
