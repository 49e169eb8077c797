"""``hazard run``: the paper study through the three-process node graph.

    hazard run [SCENARIO] [--policy binary|ternary|both] [--mode lockstep|realtime] [--rate R]
               [--duration S] [--sensors N] [--domain-id N] [--discovery-range R]
               [--json] [--log-dir DIR]
               [--record PATH [--compression none|zstd|lz4]]

Starts hazard_plant, hazard_observer and hazard_guidance as separate OS processes with the
scenario's parameters, on an isolated ROS domain (a random domain id unless ``--domain-id``
is given; discovery on localhost only unless ``--discovery-range`` says otherwise), one run per
policy. It shows the sim time when attached to a terminal, forwards Ctrl-C, stops every child
cleanly, and exits non-zero naming the node if one fails. It prints the same summary as
``python -m hazard_core.study``: the event table next to the paper's, or with ``--json`` the
same JSON schema.

Exit codes: 0 done; 1 a node failed or the run stalled; 2 bad input; 130 interrupted.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import random
import sys
import tempfile
import time
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from hazard_bringup.graph import NODES, RECORDER, GraphError, NodeGraph, describe_exit
from hazard_core.errors import HazardCoreError
from hazard_core.scenario import Scenario, load_scenario, scenario_from_dict
from hazard_core.study import event_table, write_plot
from hazard_msgs_py.names import Topics

EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130
DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")


class RunFailedError(RuntimeError):
    pass


def with_sensors(scenario: Scenario, n: int) -> Scenario:
    """The scenario with ``n`` sensors: its first n, or its own plus interior copies of the
    first sensor's settings placed evenly on a circle of radius 0.3 L about the centre."""
    if n < 1:
        raise HazardCoreError(f"--sensors {n}: allowed >= 1")
    data = scenario.to_dict()
    names = list(data["sensors"])
    if n <= len(names):
        data["sensors"] = {k: data["sensors"][k] for k in names[:n]}
    else:
        proto = dict(data["sensors"][names[0]], edge="interior")
        lx, ly = scenario.domain.lx, scenario.domain.ly
        extra = n - len(names)
        for j in range(extra):
            a = 2 * math.pi * j / extra
            name = f"sensor_{len(names) + j}"
            pos = [lx * (0.5 + 0.3 * math.cos(a)), ly * (0.5 + 0.3 * math.sin(a))]
            data["sensors"][name] = dict(proto, position=pos)
    return scenario_from_dict(data)


def effective_scenario(args: argparse.Namespace, policy: str) -> Scenario:
    scn = load_scenario(args.scenario).with_policy(policy)
    if args.duration is not None:
        scn = scn.with_overrides({"time.t_end": float(args.duration)})
    if args.sensors is not None:
        scn = with_sensors(scn, args.sensors)
    return scn


def run_once(scn: Scenario, policy: str, args: argparse.Namespace, domain: int,
             workdir: Path, show: bool) -> tuple[dict[str, Any], dict[str, float]]:
    """One policy through the graph; returns (run record, timing figures)."""
    from rclpy.executors import SingleThreadedExecutor

    from hazard_bringup.monitor import RunMonitor

    path = workdir / f"{policy}.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    common = ["-p", f"scenario:={path}"]
    bag = record_path(args, policy)
    clock_listeners = 3 + (bag is not None)  # observer, guidance, monitor (+ recorder)
    params = {
        "plant": [*common, "-p", f"mode:={args.mode}", "-p", f"rate:={float(args.rate)}",
                  "-p", f"min_clock_subscribers:={clock_listeners}"],
        "observer": [*common, "-p", "use_sim_time:=true"],
        "guidance": [*common, "-p", "use_sim_time:=true"],
    }
    nodes = list(NODES)
    if bag is not None:
        topics = ", ".join(Topics.graph([s.name for s in scn.sensors]))
        params["recorder"] = [*common, "-p", f"output:={bag.resolve()}",
                              "-p", f"topics:=[{topics}]",
                              "-p", f"compression:={args.compression}"]
        nodes.insert(0, RECORDER)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE=args.discovery_range)
    log_dir = Path(args.log_dir) / policy if args.log_dir else workdir / policy
    graph = NodeGraph(params, env, log_dir, nodes)
    monitor = RunMonitor(scn)
    executor = SingleThreadedExecutor()
    executor.add_node(monitor)
    t0 = time.monotonic()
    last_progress, last_clock = t0, -1
    try:
        graph.start()
        while not monitor.done:
            # spin_once, not spin_until_future_complete on a never-done Future: rclpy 7.1.6
            # adds a wake callback to that Future on every call (0.6 kB a step, for good)
            executor.spin_once(timeout_sec=0.1)
            dead = graph.failed()
            if dead is not None:
                graph.stop()
                tail = graph.tail(dead.name)
                raise RunFailedError(f"node '{dead.name}' exited during the {policy} run "
                                f"({describe_exit(dead.popen.returncode)})"
                                + (f"; its last output:\n{tail}" if tail else ""))
            now = time.monotonic()
            if monitor.clock_ns != last_clock:
                last_clock, last_progress = monitor.clock_ns, now
            elif now - last_progress > args.stall_timeout:
                raise RunFailedError(
                                f"the {policy} run made no progress for {args.stall_timeout:g} s "
                                f"(sim time {max(last_clock, 0) / 1e9:g} s, "
                                f"{len(monitor.mass)} health and {len(monitor.l2)} error "
                                f"samples); logs in {log_dir}")
            if show:
                print(f"\r{policy}: t = {max(monitor.clock_ns, 0) / 1e9:6.2f} / "
                      f"{scn.time.t_end:g} s", end="", file=sys.stderr, flush=True)
        if show:
            print(file=sys.stderr)
    finally:
        if bag is not None:  # first, so it drains while the publishers are still up
            graph.stop(timeout=35.0, only=["recorder"])
        codes = graph.stop()
        executor.remove_node(monitor)
        executor.shutdown()
        monitor.destroy_node()
    bad = {n: c for n, c in codes.items() if c not in (0, -2, 130)}
    if bad:
        name, code = next(iter(bad.items()))
        raise RunFailedError(f"node '{name}' did not stop cleanly ({describe_exit(code)})")
    missing = monitor.missing()
    if missing and args.mode == "lockstep":  # realtime may drop cycles by design
        raise RunFailedError(f"the run monitor missed the health of {len(missing)} step(s) "
                        f"(first: step {missing[0]}); the record would be incomplete")
    # /clock ticks once per step, live (volatile; the plant waits for our subscription), so
    # their spacing is the cycle; /diagnostics may arrive in bursts of stored history.
    cycles = [b - a for a, b in itertools.pairwise(monitor.clock_wall)]
    cycles.sort()
    timing = {
        "startup_s": (monitor.first_clock_wall or t0) - t0,
        "run_s": (monitor.done_wall or time.monotonic()) - t0,
        "cycle_ms": 1e3 * cycles[len(cycles) // 2] if cycles else math.nan,
        "rate": monitor.rate,
        "steps": scn.time.steps,
        "missed_steps": len(missing),
    }
    return monitor.record(), timing


def record_path(args: argparse.Namespace, policy: str) -> Path | None:
    """The bag directory of one run: ``--record`` itself for one policy, ``<PATH>_<policy>``
    for each of ``--policy both``."""
    if not args.record:
        return None
    base = Path(args.record)
    return base if args.policy != "both" else base.with_name(f"{base.name}_{policy}")


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("bag", "report"):  # the bag commands live in hazard_bag
        from hazard_bag.cli import main as bag_main

        return bag_main(argv)
    ap = argparse.ArgumentParser(prog="hazard", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the scenario through the node graph")
    sub.add_parser("bag", help="bag info | play | export (hazard bag -h)")
    sub.add_parser("report", help="figures and report.md from bags (hazard report -h)")
    r.add_argument("scenario", nargs="?", default="paper", help="'paper' or a scenario YAML")
    r.add_argument("--policy", choices=("binary", "ternary", "both"), default="both")
    r.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    r.add_argument("--rate", type=float, default=1.0,
                   help="realtime: sim seconds per wall second (default 1)")
    r.add_argument("--duration", type=float, help="override time.t_end (s)")
    r.add_argument("--sensors", type=int, help="number of sensors")
    r.add_argument("--domain-id", type=int,
                   help="ROS domain (default: a random one in 100..230, so that runs and "
                   "other ROS graphs on the network do not see each other)")
    r.add_argument("--discovery-range", choices=DISCOVERY_RANGES, default="LOCALHOST",
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default LOCALHOST: the "
                   "graph is invisible to other machines; SUBNET to watch it from another one; "
                   "ROS_STATIC_PEERS, if set, is passed on)")
    r.add_argument("--json", action="store_true", help="print the JSON of hazard_core.study")
    r.add_argument("--log-dir", help="keep the nodes' logs here")
    r.add_argument("--plot", metavar="FILE.svg", help="also write mass and L2 error plots")
    r.add_argument("--record", metavar="PATH", help="record every topic into the bag "
                   "directory PATH (PATH_binary and PATH_ternary with --policy both)")
    r.add_argument("--compression", choices=("none", "zstd", "lz4"), default="zstd",
                   help="chunk compression of --record (default zstd)")
    r.add_argument("--stall-timeout", type=float, default=20.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if not (args.rate > 0 and math.isfinite(args.rate)):
        print(f"hazard run: error: --rate {args.rate}: allowed > 0", file=sys.stderr)
        return EXIT_USAGE
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(f"hazard run: error: --domain-id {args.domain_id}: allowed 0..232",
              file=sys.stderr)
        return EXIT_USAGE
    policies = ("binary", "ternary") if args.policy == "both" else (args.policy,)
    for policy in policies:
        bag = record_path(args, policy)
        if bag is not None and bag.exists():
            print(f"hazard run: error: --record {args.record}: {bag} already exists; choose "
                  "a new bag directory", file=sys.stderr)
            return EXIT_USAGE
    try:
        scenarios = {p: effective_scenario(args, p) for p in policies}
    except HazardCoreError as exc:
        print(f"hazard run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    domain = args.domain_id if args.domain_id is not None else random.randint(100, 230)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = args.discovery_range
    # Fast discovery for a graph that starts all at once, unless the user has a profile.
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                          str(resources.files("hazard_bringup") / "fastdds_discovery.xml"))
    import rclpy

    rclpy.init(args=[], domain_id=domain)
    show = sys.stderr.isatty()
    runs: dict[str, Any] = {}
    timings: dict[str, Any] = {}
    try:
        with tempfile.TemporaryDirectory(prefix="hazard-run-") as tmp:
            for policy in policies:
                runs[policy], timings[policy] = run_once(scenarios[policy], policy, args, domain,
                                                         Path(tmp), show)
    except (RunFailedError, GraphError) as exc:
        print(f"hazard run: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("\nhazard run: interrupted; nodes stopped", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        rclpy.try_shutdown()
    name = scenarios[policies[0]].name
    if args.plot:
        write_plot(args.plot, scenarios[policies[0]], runs)
    if args.json:
        print(json.dumps({"scenario": name, "runs": runs, "timing": timings}))
    else:
        print(f"scenario: {name} (node graph, {args.mode}, ROS domain {domain})")
        print(event_table(runs))
        for policy, t in timings.items():
            print(f"{policy}: start-up {t['startup_s']:.2f} s, run {t['run_s']:.2f} s, "
                  f"median cycle {t['cycle_ms']:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
