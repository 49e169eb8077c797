"""``hazard run``: the paper study through the three-process node graph.

    hazard run [SCENARIO] [--policy binary|ternary|both] [--mode lockstep|realtime] [--rate R]
               [--duration S] [--sensors N] [--domain-id N] [--discovery-range R]
               [--partition NAME|none] [--namespace NS] [--json] [--log-dir DIR]
               [--record PATH [--compression none|zstd|lz4]] [--vehicles simulated|external]
               [--odom-time sim|wall]

Starts hazard_plant, hazard_observer and hazard_guidance as separate OS processes with the
scenario's parameters, isolated from other ROS graphs (:mod:`hazard_bringup.isolation`): on a
random ROS domain that has no participant on this machine unless ``--domain-id`` is given
(then the participants already there are logged), in a DDS partition of its own unless
``--partition`` says otherwise, and discovering on localhost only unless
``--discovery-range`` says otherwise; one run per policy. It shows the sim time when attached
to a terminal, stops every child cleanly on Ctrl-C, SIGTERM or SIGHUP (and a child dies with
it even if it is killed outright: :mod:`hazard_bringup.graph`), and exits non-zero naming the
node if one fails, keeping the nodes' logs. It prints the same summary as
``python -m hazard_core.study``: the event table next to the paper's, or with ``--json`` the
same JSON schema.

Exit codes: 0 done; 1 a node failed or the run stalled; 2 bad input; 128 + the signal when
stopped by one: 129 SIGHUP, 130 SIGINT (Ctrl-C), 143 SIGTERM.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import yaml

from hazard_bringup import isolation
from hazard_bringup.graph import NODES, RECORDER, GraphError, NodeGraph, describe_exit
from hazard_bringup.transitions import TransitionError, bring_up
from hazard_core import footprint
from hazard_core.errors import HazardCoreError
from hazard_core.scenario import Scenario, load_scenario, scenario_from_dict
from hazard_core.study import check_sampling, event_table, memory_budget, plot_problem, write_plot
from hazard_msgs_py.names import Topics, validate_namespace
from hazard_msgs_py.params import EXECUTORS

CHILD_POLL_S = 0.05
"""How often (wall s) the run loop looks for an exited node between the monitor's callbacks
(each poll is a waitpid per child: at every callback it was 8 % of the monitor's CPU)."""
GRAPH = ("graph", "hazard_bringup", "composed")
"""``--composed``: the three nodes in one process (hazard_bringup.composed)."""
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Each stops the run cleanly; the exit code is 128 + the signal number (130, 143, 129)."""
DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
PROFILE_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"


class RunFailedError(RuntimeError):
    pass


class StopRequested(BaseException):
    """A stop signal (SIGTERM, SIGHUP) arrived; unwinds like KeyboardInterrupt does."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


_stop_signal: list[int] = []
"""The first stop signal received (at most one entry)."""
_deferring: list[bool] = [False]


def _stop_exception(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else StopRequested(signum)


def _on_stop_signal(signum: int, frame: FrameType | None) -> None:
    """Unwind the run on the first stop signal (at the end of a :func:`_stops_deferred`
    block if one is running); later signals are ignored, so the code that stops the children
    is never cut short."""
    if _stop_signal:
        return
    _stop_signal.append(signum)
    if not _deferring[0]:
        raise _stop_exception(signum)


@contextlib.contextmanager
def _native_stdout_to_stderr() -> Iterator[None]:
    """While the graph runs, file descriptor 1 is stderr: Fast DDS logs its errors to the
    process's stdout (on a loaded machine the monitor's participant printed
    "[RTPS_TRANSPORT_SHM Error] Failed init_port" there, before the --json result), so stdout
    carries the result alone."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


@contextlib.contextmanager
def _stops_deferred() -> Iterator[None]:
    """Hold a stop signal back while children are started or stopped; it unwinds the run
    right after the block."""
    outer = _deferring[0]
    _deferring[0] = True
    try:
        yield
    finally:
        _deferring[0] = outer
    if _stop_signal and not outer:
        raise _stop_exception(_stop_signal[0])


def _stopped() -> int:
    """Say that a stop signal ended the run; its exit code (128 + the signal)."""
    signum = _stop_signal[0] if _stop_signal else signal.SIGINT
    _say(f"\nhazard run: stopped by {signal.Signals(signum).name}; nodes stopped")
    return 128 + signum


def _say(text: str) -> None:
    """A line on stderr; a terminal that is gone (SIGHUP) must not turn a stop into a
    traceback."""
    with contextlib.suppress(OSError):
        print(text, file=sys.stderr, flush=True)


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

    from hazard_bringup.monitor import RunMonitor

    path = workdir / f"{policy}.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    ns = validate_namespace(args.namespace)
    clock = Topics.CLOCK if ns == "/" else f"{ns}/clock"  # the run's own sim time
    remaps = ["-r", f"__ns:={ns}", *(["-r", f"{Topics.CLOCK}:={clock}"] if ns != "/" else [])]
    common = [*remaps, "-p", f"scenario:={path}"]
    bag = record_path(args, policy)
    # Lockstep: the observer and the guidance take their time from the stamps of the inputs
    # they wait for anyway (no /clock wake per step: issue 12); the cycle bounds how far the
    # data run ahead of them. Realtime: from /clock, whose time lets a node that trails the
    # data by more than max_steps_ahead still take them (and external vehicles run realtime).
    inputs_time = args.mode == "lockstep"
    sim_time = ["-p", f"use_sim_time:={'false' if inputs_time else 'true'}"]
    # (the observer and the guidance on /clock,) the monitor (and the recorder)
    clock_listeners = (1 if inputs_time else 3) + (bag is not None)
    # Simulated vehicles: the readings of a step travel together on plant/readings (the
    # per-sensor measurements too when recording: the bag keeps the contract's topics)
    batch = args.readings == "batch" and args.vehicles == "simulated"
    readings = ("both" if bag is not None else "batch") if batch else "per_sensor"
    intake = ["-p", "intake:=batch"] if batch else []
    # a foreign publisher fails the run; the nodes wait unconfigured for our transitions
    strict = [*common, "-p", "peer_check:=fail", "-p", "autostart:=false",
              "-p", f"executor:={args.executor}"]
    if args.max_memory is not None:  # the nodes check their own share against it
        strict += ["-p", f"max_memory:={memory_budget(args.max_memory)}"]
    # lockstep needs 2 steps of look-ahead (validate.LOCKSTEP_STEPS_AHEAD), realtime the default
    ahead = ["-p", "max_steps_ahead:=2"] if args.mode == "lockstep" else []
    params = {
        "plant": [*strict, "-p", f"mode:={args.mode}", "-p", f"rate:={float(args.rate)}",
                  "-p", f"min_clock_subscribers:={clock_listeners}",
                  "-p", f"vehicles:={args.vehicles}", "-p", f"readings:={readings}",
                  *(["-p", f"odom_time:={args.odom_time}"] if args.vehicles == "external"
                    else [])],
        "observer": [*strict, *ahead, *sim_time, *intake],
        # cmd_vel is volatile: with a recorder the first commands wait for it too; simulated
        # vehicles: the readings carry the poses the odometry would repeat
        "guidance": [*strict, *ahead, *sim_time, *intake,
                     *(["-p", "time_source:=inputs"] if inputs_time else []),
                     *(["-p", "odometry:=false"] if args.vehicles == "simulated" else []),
                     "-p", f"min_command_subscribers:={1 + (bag is not None)}"],
    }
    nodes = list(NODES)
    if args.composed:  # one process: common arguments once, each node's own scoped to it
        scoped = [*common, "-p", "peer_check:=fail", "-p", "autostart:=false"]
        for name, _, _ in NODES:
            own = params.pop(name)
            for flag, value in zip(own[::2], own[1::2], strict=True):
                if [flag, value] in [scoped[i:i + 2] for i in range(0, len(scoped), 2)]:
                    continue  # a common one, already there
                scoped += [flag, f"{name}:{value}" if flag == "-p" else value]
        params[GRAPH[0]] = scoped
        nodes = [GRAPH]
    if bag is not None:
        # the graph's names as they resolve (/clock: the recorder's remapped subscription)
        topics = ", ".join(Topics.in_namespace(t, ns)
                           for t in Topics.graph([s.name for s in scn.sensors]))
        params["recorder"] = [*common, "-p", f"output:={bag.resolve()}",
                              "-p", f"topics:=[{topics}]",
                              "-p", f"compression:={args.compression}"]
        nodes.insert(0, RECORDER)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE=args.discovery_range)
    log_dir = Path(args.log_dir) / policy if args.log_dir else workdir / policy
    graph = NodeGraph(params, env, log_dir, nodes)
    monitor = RunMonitor(scn, namespace=ns, clock_topic=clock,
                         external=args.vehicles == "external", batch=batch)
    from hazard_msgs_py.runtime import make_executor

    executor = make_executor(args.executor)  # as the nodes': the monitor hears every step
    executor.add_node(monitor)
    t0 = time.monotonic()
    last_progress, last_clock, last_poll = t0, -1, t0
    finished = False
    try:
        with _stops_deferred():
            graph.start()
        try:  # hazard run is the lifecycle manager: configure all, then activate
            bring_up(monitor, lambda: executor.spin_once(timeout_sec=0.02),
                     [n for n, _, _ in NODES], lambda: _exited(graph, policy),
                     timeout=args.stall_timeout, shared=args.partition == "none")
        except TransitionError as exc:
            monitor.check_peers()  # a leftover graph's nodes answering is the better reason
            said = [line.split(": error: ", 1)[1] for n, _, _ in nodes if n != "recorder"
                    for line in graph.tail(n, 20).splitlines() if ": error: " in line]
            if said:
                raise RunFailedError(f"{exc}: {said[0]}") from None
            raise RunFailedError(f"the {policy} run made no progress for "
                                 f"{args.stall_timeout:g} s while its nodes were brought up "
                                 f"({exc}); the nodes' logs are in {log_dir}") from None
        while not monitor.done:
            # spin_once, not spin_until_future_complete on a never-done Future: rclpy 7.1.6
            # adds a wake callback to that Future on every call (0.6 kB a step, for good)
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if now - last_poll < CHILD_POLL_S:  # a callback, not a second: no need to look
                continue
            last_poll = now
            dead = graph.failed()
            if dead is not None:
                with _stops_deferred():
                    graph.stop()
                tail = graph.tail(dead.name)
                said = [line for line in tail.splitlines()
                        if line.startswith(f"{dead.name}: error: ")]
                # a node that says why it stopped (one line, by runtime.run) is quoted alone
                raise RunFailedError(f"node '{dead.name}' exited during the {policy} run "
                                f"({describe_exit(dead.popen.returncode)}; log {dead.log})"
                                + (f": {said[-1]}" if said else
                                   f"; its last output:\n{tail}" if tail else ""))
            if monitor.clock_ns != last_clock:
                last_clock, last_progress = monitor.clock_ns, now
            elif now - last_progress > args.stall_timeout:
                raise RunFailedError(
                                f"the {policy} run made no progress for {args.stall_timeout:g} s "
                                f"(sim time {max(last_clock, 0) / 1e9:g} s, "
                                f"{len(monitor.mass)} health and {len(monitor.l2)} error "
                                f"samples); the nodes' logs are in {log_dir}")
            if show:
                print(f"\r{policy}: t = {max(monitor.clock_ns, 0) / 1e9:6.2f} / "
                      f"{scn.time.t_end:g} s", end="", file=sys.stderr, flush=True)
        if show:
            print(file=sys.stderr)
        finished = True
    finally:
        with _stops_deferred():
            if bag is not None:
                # A finished run: the recorder first, so it drains while the publishers are
                # still up. A run cut short: the nodes first, or the recorder would drain a
                # graph that keeps stepping until its deadline (30 s).
                first = ["recorder"] if finished else [n for n, _, _ in nodes
                                                       if n != "recorder"]
                graph.stop(timeout=35.0 if finished else 5.0, only=first)
                graph.stop(timeout=35.0, only=["recorder"])
            codes = graph.stop()
            executor.remove_node(monitor)
            executor.shutdown()
            monitor.destroy_node()
    bad = {n: c for n, c in codes.items() if c not in (0, -2, 130)}
    if bad:
        name, code = next(iter(bad.items()))
        tail = graph.tail(name, 12)
        raise RunFailedError(f"node '{name}' did not stop cleanly ({describe_exit(code)}); its "
                             f"last output:\n{tail}" if tail else
                             f"node '{name}' did not stop cleanly ({describe_exit(code)})")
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


def _exited(graph: NodeGraph, policy: str) -> str | None:
    """Why the bring-up cannot go on: a node that has exited (its own error line), or None."""
    dead = graph.failed()
    if dead is None:
        return None
    said = [line for line in graph.tail(dead.name).splitlines()
            if line.startswith(f"{dead.name}: error: ")]
    return (f"node '{dead.name}' exited while the {policy} run was brought up "
            f"({describe_exit(dead.popen.returncode)}; log {dead.log})"
            + (f": {said[-1]}" if said else ""))


def isolate(args: argparse.Namespace, workdir: Path) -> tuple[int, str | None]:
    """Choose the run's ROS domain and partition, and set up this process's environment (the
    nodes inherit it) before rclpy starts: (domain id, partition or None)."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = args.discovery_range
    if args.domain_id is None:
        domain = isolation.pick_free_domain()
    else:
        domain = args.domain_id
        used = isolation.domain_ports_in_use(domain)
        if used:
            _say(f"hazard run: ROS domain {domain} already has "
                 f"{isolation.describe_domain_use(domain, used)} on this machine"
                 + ("; the run's own partition keeps them apart" if args.partition != "none"
                    else "; with --partition none they can exchange messages with the run"))
    if os.environ.get(PROFILE_VAR):  # the user's own Fast DDS profile: use it as it is
        if args.partition is None:
            _say(f"hazard run: {PROFILE_VAR} is set ({os.environ[PROFILE_VAR]}): using "
                 "that profile; the run has no partition of its own")
        return domain, None
    partition = None if args.partition == "none" else args.partition or isolation.new_partition()
    os.environ[PROFILE_VAR] = str(isolation.write_profile(workdir / "fastdds.xml", partition))
    return domain, partition


def run_all(args: argparse.Namespace, policies: Sequence[str], scenarios: dict[str, Scenario],
            domain: int, workdir: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Every policy's run, one after the other, in one rclpy context on ``domain``."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import try_shutdown

    # Our own handlers (STOP_SIGNALS) stop the run; rclpy's would shut the context down under
    # the monitor first.
    rclpy.init(args=[], domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    show = sys.stderr.isatty()
    runs: dict[str, Any] = {}
    timings: dict[str, Any] = {}
    try:
        for policy in policies:
            runs[policy], timings[policy] = run_once(scenarios[policy], policy, args, domain,
                                                     workdir, show)
    finally:
        try_shutdown()
    return runs, timings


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
    r.add_argument("--mode", choices=("lockstep", "realtime"),
                   help="lockstep (default) or realtime (the default with --vehicles external)")
    r.add_argument("--vehicles", choices=("simulated", "external"), default="simulated",
                   help="simulated (default: the plant moves the sensors) or external: no "
                   "simulated vehicles; each vehicle stack publishes its own <sensor>/odom, "
                   "takes <sensor>/cmd_vel from the guidance, and the plant reads the plume at "
                   "its pose (the plant's vehicles: external; mode realtime, and the default "
                   "DDS partition unless --partition says otherwise, so the vehicles see the "
                   "run)")
    r.add_argument("--odom-time", choices=("sim", "wall"), default="sim",
                   help="--vehicles external: the clock of the vehicles' odometry stamps: sim "
                   "(default: they run on the run's /clock, use_sim_time) or wall (system "
                   "time, as a real vehicle stack stamps; needs --rate 1)")
    r.add_argument("--rate", type=float, default=1.0,
                   help="realtime: sim seconds per wall second (default 1)")
    r.add_argument("--duration", type=float, help="override time.t_end (s)")
    r.add_argument("--sensors", type=int, help="number of sensors")
    r.add_argument("--domain-id", type=int,
                   help="ROS domain (default: a random one in 100..230 that has no "
                   "participant on this machine, so that runs and other ROS graphs do not "
                   "see each other; with --domain-id the participants already there are "
                   "logged)")
    r.add_argument("--discovery-range", choices=DISCOVERY_RANGES, default="LOCALHOST",
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default LOCALHOST: the "
                   "graph is invisible to other machines; SUBNET to watch it from another one; "
                   "ROS_STATIC_PEERS, if set, is passed on)")
    r.add_argument("--partition", metavar="NAME|none",
                   help="DDS partition of every topic of the run (default: a new random one "
                   "per invocation, so a stray graph on the same domain cannot exchange a "
                   "message with it); 'none' puts the run in the default partition, where "
                   "plain ROS tools (ros2 topic echo, rviz, Foxglove) and external vehicles "
                   "see it; a NAME lets tools given a profile with that partition join")
    r.add_argument("--namespace", metavar="NS", default="/",
                   help="run the whole graph under the ROS namespace NS (its topics become "
                   "/NS/plant/field, /NS/<sensor>/cmd_vel, ... and its sim time /NS/clock; "
                   "statuses on /diagnostics are named NS/...), so several graphs can share "
                   "a domain and a partition (default: the root namespace)")
    r.add_argument("--readings", choices=("batch", "per-sensor"), default="batch",
                   help="simulated vehicles: the plant sends each step's readings to the "
                   "observer and the guidance in one plant/readings message (default), or one "
                   "<sensor>/measurement each (with --record both go out: the bag keeps the "
                   "per-sensor topics)")
    r.add_argument("--composed", action="store_true",
                   help="run the plant, observer and guidance in one process on one executor "
                   "(hazard_bringup.composed; same results, shorter cycle), not three")
    r.add_argument("--executor", choices=EXECUTORS, default="events",
                   help="the rclpy executor of every node process (node parameter executor): "
                   "events (default: rclpy's EventsExecutor, a third shorter cycle) or single "
                   "(SingleThreadedExecutor, the nodes' own default under ros2 run)")
    r.add_argument("--json", action="store_true", help="print the JSON of hazard_core.study")
    r.add_argument("--log-dir", help="keep the nodes' logs here")
    r.add_argument("--plot", metavar="FILE.svg", help="also write mass and L2 error plots")
    r.add_argument("--max-memory", metavar="SIZE",
                   help="refuse a scenario whose estimated memory (all nodes) exceeds SIZE "
                   "(8G, 512M, bytes; default half of this machine's RAM)")
    r.add_argument("--record", metavar="PATH", help="record every topic into the bag "
                   "directory PATH (PATH_binary and PATH_ternary with --policy both)")
    r.add_argument("--compression", choices=("none", "zstd", "lz4"), default="zstd",
                   help="chunk compression of --record (default zstd)")
    r.add_argument("--stall-timeout", type=float, default=20.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    external = args.vehicles == "external"
    if external and args.mode == "lockstep":
        print("hazard run: error: --vehicles external needs --mode realtime, got --mode "
              "lockstep (lockstep steps on the commands of simulated vehicles)",
              file=sys.stderr)
        return EXIT_USAGE
    if args.mode is None:
        args.mode = "realtime" if external else "lockstep"
    if args.odom_time == "wall" and not (external and args.rate == 1.0):
        print(f"hazard run: error: --odom-time wall needs --vehicles external and --rate 1, got "
              f"--vehicles {args.vehicles} --rate {args.rate:g}", file=sys.stderr)
        return EXIT_USAGE
    if external and args.partition is None:
        args.partition = "none"  # the vehicle stacks are in the default partition
    if not (args.rate > 0 and math.isfinite(args.rate)):
        print(f"hazard run: error: --rate {args.rate}: allowed > 0", file=sys.stderr)
        return EXIT_USAGE
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(f"hazard run: error: --domain-id {args.domain_id}: allowed 0..232",
              file=sys.stderr)
        return EXIT_USAGE
    if args.partition not in (None, "none"):
        problem = isolation.partition_problem(args.partition)
        if problem is None and os.environ.get(PROFILE_VAR):
            problem = (f"{PROFILE_VAR} is set ({os.environ[PROFILE_VAR]}), and hazard run "
                       "cannot add a partition to your profile; unset it, or use "
                       "--partition none")
        if problem:
            print(f"hazard run: error: --partition {args.partition}: {problem}",
                  file=sys.stderr)
            return EXIT_USAGE
    try:
        args.namespace = validate_namespace(args.namespace)
    except ValueError as exc:
        print(f"hazard run: error: --namespace: {exc}", file=sys.stderr)
        return EXIT_USAGE
    policies = ("binary", "ternary") if args.policy == "both" else (args.policy,)
    for policy in policies:
        bag = record_path(args, policy)
        if bag is not None and bag.exists():
            print(f"hazard run: error: --record {args.record}: {bag} already exists; choose "
                  "a new bag directory", file=sys.stderr)
            return EXIT_USAGE
    try:
        budget = memory_budget(args.max_memory)
    except ValueError as exc:
        print(f"hazard run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.plot and (problem := plot_problem(args.plot)):
        print(f"hazard run: error: {problem}", file=sys.stderr)
        return EXIT_USAGE
    try:
        scenarios = {p: effective_scenario(args, p) for p in policies}
        for scn in scenarios.values():
            check_sampling(scn)  # the run monitor samples every 0.1 s
            footprint.check(scn, footprint.estimate(scn).graph, budget, "the node graph")
    except HazardCoreError as exc:
        print(f"hazard run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    _stop_signal.clear()
    previous = {sig: signal.signal(sig, _on_stop_signal) for sig in STOP_SIGNALS}
    workdir = Path(tempfile.mkdtemp(prefix="hazard-run-"))
    keep_workdir = False
    user_profile = os.environ.get(PROFILE_VAR)
    try:
        try:
            with _native_stdout_to_stderr():
                domain, partition = isolate(args, workdir)
                runs, timings = run_all(args, policies, scenarios, domain, workdir)
        except (RunFailedError, GraphError, isolation.IsolationError) as exc:
            keep_workdir = not args.log_dir  # it holds the nodes' logs the error names
            _say(f"hazard run: error: {exc}")
            return EXIT_FAILED
    except (KeyboardInterrupt, StopRequested):
        return _stopped()
    except Exception:
        if not _stop_signal:
            raise
        # The stop landed inside rclpy's C++ code, which turned it into another exception.
        return _stopped()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if user_profile is None:  # ours pointed into workdir
            os.environ.pop(PROFILE_VAR, None)
        if not keep_workdir:
            shutil.rmtree(workdir, ignore_errors=True)
    name = scenarios[policies[0]].name
    if args.json:
        print(json.dumps({"scenario": name, "runs": runs, "timing": timings}))
    else:
        where = f"ROS domain {domain}" + (f", partition {partition}" if partition else "")
        print(f"scenario: {name} (node graph, {args.mode}, {where})")
        print(event_table(runs))
        for policy, t in timings.items():
            print(f"{policy}: start-up {t['startup_s']:.2f} s, run {t['run_s']:.2f} s, "
                  f"median cycle {t['cycle_ms']:.2f} ms")
    if args.plot:  # after the results are out: a failing write loses nothing
        try:
            write_plot(args.plot, scenarios[policies[0]], runs)
        except OSError as exc:
            print(f"hazard run: error: --plot {args.plot}: {' '.join(str(exc).split())}",
                  file=sys.stderr)
            return EXIT_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
