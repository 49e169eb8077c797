"""``hazard bag info|play|export`` and ``hazard report``: the bag commands of ``hazard``.

    hazard bag info PATH                         topics, types, counts, duration, rates
    hazard bag play PATH [--rate R] [--topics T ...] [--start-offset S] [--loop]
                         [--max-gap S]
    hazard bag export PATH --to csv|npz [--out DIR]
    hazard report BAG [BAG ...] [--out DIR]      PNG figures and report.md

PATH is a bag directory (metadata.yaml + .mcap) or an .mcap file. Exit codes: 0 done;
1 the bag cannot be used, or an output cannot be written (one line names the file and the
problem); 2 bad arguments (one line names the option and the allowed values); 130
interrupted (SIGINT; ``bag play`` exits 0, as Ctrl-C is how ``--loop`` ends); 143 terminated
(SIGTERM, ``bag play``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence

from hazard_bag.errors import BagError, Terminated
from hazard_bag.reader import Bag, late_text, open_bag

EXIT_BAG, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 1, 2, 130, 143
RATE_RANGE = (1e-3, 1e3)
"""Allowed ``--rate`` (playback speed factor), inclusive."""
MAX_GAP_RANGE = (1e-3, 3600.0)
"""Allowed ``--max-gap`` (s), inclusive."""
WAIT_TIMEOUT_MAX = 86400.0


def info_text(bag: Bag) -> str:
    """What ``hazard bag info`` prints: a header, then one row per topic."""
    dur = bag.duration_s
    lines = [f"Files:        {bag.file}",
             f"Duration:     {dur:.3f} s (wall clock of the recording)",
             f"Messages:     {bag.message_count}"]
    if bag.damage:
        lines.append(f"Damaged:      {bag.damage}; {bag.recovered} messages recovered"
                     + (f" ({bag.bad_chunks} chunk(s) skipped)" if bag.bad_chunks else ""))
    if bag.metadata_problem:
        lines.append(f"Metadata:     {bag.metadata_problem}")
    if bag.late_s > 0:
        lines.append(f"Late start:   {late_text(bag)}")
    scenario = bag.custom.get("hazard_guidance.scenario")
    if bag.is_ours:
        policy = bag.custom.get("hazard_guidance.policy", "?")
        lines.append(f"Recorded by:  hazard-guidance (policy {policy}"
                     + (", scenario stored)" if scenario else ", no scenario stored)"))
    else:
        lines.append("Recorded by:  another tool (not a hazard-guidance bag)")
    width = max([len(t) for t in bag.topics] + [5])
    type_w = max([len(t.type) for t in bag.topics.values()] + [4])
    lines.append("")
    lines.append(f"{'topic':{width}}  {'type':{type_w}}  {'count':>7}  {'rate (Hz)':>9}")
    for name in sorted(bag.topics):
        t = bag.topics[name]
        rate = (t.count - 1) / dur if dur > 0 and t.count > 1 else math.nan
        lines.append(f"{name:{width}}  {t.type:{type_w}}  {t.count:7d}  {rate:9.1f}")
    return "\n".join(lines)


def _info(args: argparse.Namespace) -> int:
    print(info_text(open_bag(args.path)))
    return 0


def _play(args: argparse.Namespace) -> int:
    from hazard_bag.player_node import play

    return play(args)


def _export(args: argparse.Namespace) -> int:
    from hazard_bag.export import export

    for path in export(open_bag(args.path), args.to, args.out):
        print(path)
    return 0


def _report(args: argparse.Namespace) -> int:
    from hazard_bag.report import write_report

    result = write_report([open_bag(p) for p in args.bags], args.out)
    print(result)
    return 0


def subscriber_counts(items: Sequence[str]) -> dict[str, int]:
    """``["1", "/a=2"]`` -> ``{"": 1, "/a": 2}`` ("" = every played topic)."""
    out: dict[str, int] = {}
    for item in items:
        topic, _, n = item.rpartition("=")
        if not n.isdigit() or (topic and not topic.startswith("/")):
            raise ValueError(f"'{item}': allowed N or /topic=N with N >= 0")
        out[topic] = int(n)
    return out


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hazard", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    bag = sub.add_parser("bag", help="bag info, play, export")
    verbs = bag.add_subparsers(dest="verb", required=True)
    info = verbs.add_parser("info", help="topics, types, counts, duration and rates")
    info.add_argument("path")
    info.set_defaults(func=_info)
    play = verbs.add_parser("play", help="publish the bag's messages with their timing")
    play.add_argument("path")
    play.add_argument("--rate", type=float, default=1.0,
                      help=f"playback speed factor, {RATE_RANGE[0]:g} to {RATE_RANGE[1]:g}")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    play.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                      help="skip the first S seconds of the bag")
    play.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    play.add_argument("--max-gap", type=float, default=5.0, metavar="S",
                      help="longest wait between two messages, s of playback (longer recorded "
                      "gaps are cut to it, and logged); default 5")
    play.add_argument("--wait-for-subscribers", nargs="+", default=[], metavar="N|TOPIC=N",
                      help="before playing, wait until every played topic has N subscribers "
                      "(TOPIC=N: that topic N)")
    play.add_argument("--wait-timeout", type=float, default=30.0, metavar="S",
                      help="give up waiting for subscribers after S seconds (exit 1)")
    play.add_argument("--domain-id", type=int, help="ROS domain (default: ROS_DOMAIN_ID)")
    play.set_defaults(func=_play)
    export = verbs.add_parser("export", help="decoded numeric series as CSV or NPZ")
    export.add_argument("path")
    export.add_argument("--to", choices=("csv", "npz"), required=True)
    export.add_argument("--out", help="output directory (default: <bag>/export)")
    export.set_defaults(func=_export)
    report = sub.add_parser("report", help="figures and report.md from bags")
    report.add_argument("bags", nargs="+", metavar="BAG")
    report.add_argument("--out", help="output directory (default: beside the first bag)")
    report.set_defaults(func=_report)
    return ap


def _in_range(value: float, low: float, high: float) -> bool:
    return math.isfinite(value) and low <= value <= high


def _play_usage(args: argparse.Namespace) -> str | None:
    """The usage error of ``bag play``'s options, or None."""
    if not _in_range(args.rate, *RATE_RANGE):
        return f"--rate {args.rate:g}: allowed {RATE_RANGE[0]:g} to {RATE_RANGE[1]:g}"
    if not _in_range(args.max_gap, *MAX_GAP_RANGE):
        return (f"--max-gap {args.max_gap:g}: allowed {MAX_GAP_RANGE[0]:g} to "
                f"{MAX_GAP_RANGE[1]:g} s")
    if not _in_range(args.start_offset, 0.0, 1e12):
        return f"--start-offset {args.start_offset:g}: allowed 0 to 1e12 s"
    if not _in_range(args.wait_timeout, 0.0, WAIT_TIMEOUT_MAX):
        return f"--wait-timeout {args.wait_timeout:g}: allowed 0 to {WAIT_TIMEOUT_MAX:g} s"
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        return f"--domain-id {args.domain_id}: allowed 0 to 232"
    if args.domain_id is None:
        env = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if env and not (env.isdigit() and int(env) <= 232):
            return f"ROS_DOMAIN_ID={env[:20]!r}: allowed 0 to 232 (or --domain-id)"
    try:
        args.wait_for_subscribers = subscriber_counts(args.wait_for_subscribers)
    except ValueError as exc:
        return f"--wait-for-subscribers {exc}"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.command == "bag" and args.verb == "play":
        usage = _play_usage(args)
        if usage:
            print(f"hazard bag play: error: {usage}", file=sys.stderr)
            return EXIT_USAGE
    name = "hazard " + (f"bag {args.verb}" if args.command == "bag" else args.command)
    try:
        code: int = args.func(args)
        return code
    except BagError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_BAG
    except OSError as exc:  # an output that cannot be written (full disk, permission...)
        where = exc.filename if exc.filename is not None else "output"
        print(f"{name}: error: {where}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAG
    except MemoryError:
        print(f"{name}: error: out of memory", file=sys.stderr)
        return EXIT_BAG
    except KeyboardInterrupt:
        print(f"\n{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print(f"{name}: terminated", file=sys.stderr)
        return EXIT_TERMINATED


if __name__ == "__main__":
    sys.exit(main())
