"""Damaged, hostile and odd bags: every one gives one error line (exit 1 or 2) with bounded
memory, or is recovered correctly (issue 11, "Bags").

References: the messages of the undamaged bag (read by our reader and, for chunk membership,
by the ``mcap`` library's own chunk parser on the intact file), hand-made MCAP files
(``bag_fixtures``: compression bombs with RLE zstd frames), and peak RSS measured with
getrusage, in a fresh interpreter (the bombs) and as the growth of this process's peak
across each example (the property test).

Run: make build; source .venv/bin/activate; source install/setup.bash;
     python -m pytest -q tests/test_bag_hardening.py
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import signal
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from bag_fixtures import (
    SYNTHETIC_STEPS,
    SyntheticRun,
    bomb_bag,
    flip,
    peak_rss_of,
    read_csv,
    write_synthetic_bag,
)
from conftest import peak_rss_kb, reset_peak_rss
from graph_helpers import INSTALL, Launcher, Probe, hazard_executable, p, ros_env
from hazard_bag.cli import main
from hazard_bag.export import export
from hazard_bag.player_node import schedule
from hazard_bag.reader import BagMessage, open_bag
from hazard_bag.report import write_report
from hazard_bag.series import load_run
from hazard_bag.writer import PROJECT_KEY
from hazard_msgs_py.names import Topics

pytestmark = pytest.mark.ros  # rclpy serialization; some tests start a recorder or player

MB = 1 << 20
RSS_LIMIT = 400 * MB
"""Peak RSS allowed for a bag command on a hostile bag (Python + rclpy + numpy is ~100 MB;
the bombs decompress to 2.2 GB)."""
RSS_GROWTH = 150 * MB
"""Growth of this process's peak RSS allowed across one property example (a ~50 kB bag; the
bombs decompress to 2.2 GB)."""


def msg_key(m: BagMessage) -> tuple[str, int, bytes]:
    return (m.topic, m.log_time_ns, m.data)


def run_cli(*args: str) -> tuple[int, str, str]:
    """``hazard`` in-process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


def assert_one_line(err: str, *fragments: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one error line, got:\n{err}"
    assert "Traceback" not in err and " error: " in lines[0], err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> SyntheticRun:
    """A hazard bag in many small zstd chunks (about one per 4 messages)."""
    tmp = tmp_path_factory.mktemp("base")
    return write_synthetic_bag(tmp / "run", np.random.default_rng(11), compression="zstd",
                               chunk_size=1024)


@pytest.fixture
def copy(base: SyntheticRun, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(base.directory, dst)
    return dst


def mcap_of(directory: Path) -> Path:
    return next(directory.glob("*.mcap"))


def chunk_messages(file: Path) -> list[tuple[Any, list[tuple[int, int, bytes]]]]:
    """(chunk index, [(channel id, log time, data)]) of each chunk, by the mcap library."""
    out = []
    with open(file, "rb") as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None
        for ci in summary.chunk_indexes:
            fh.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(fh))
            msgs = [(r.channel_id, r.log_time, r.data) for r in breakup_chunk(chunk)
                    if isinstance(r, Message)]
            out.append((ci, msgs))
    return out


# ---------------------------------------------------------------------------------------------
# 1. metadata.yaml of every malformed shape
# ---------------------------------------------------------------------------------------------

INFO = "rosbag2_bagfile_information"


def _deep(n: int) -> bytes:
    return ("[" * n + "]" * n).encode()


BAD_METADATA = {
    "not_utf8": (b"\xff\xfe\x00bad", "is not UTF-8 text"),
    "a_list": (b"- 1\n- 2\n", "has no 'rosbag2_bagfile_information' mapping (it is list)"),
    "a_string": (b"just a string\n", "(it is str)"),
    "empty": (b"", "(it is null)"),
    "5000_deep": (_deep(5000), "nests deeper than 64 levels"),
    "deep_mapping": (("x:\n" + "".join("  " * i + "k:\n" for i in range(1, 300))).encode(),
                     "nests deeper than 64 levels"),
    "alias_bomb": (("a: &a [x, x]\n" + "".join(f"b{i}: &b{i} [*{'a' if i == 0 else f'b{i-1}'}"
                                             f", *{'a' if i == 0 else f'b{i-1}'}]\n"
                                             for i in range(60))).encode(),
                   "more than 100 aliases"),
    "invalid_yaml": (b"a: [1, 2\n", "is not valid YAML"),
    "info_a_list": (f"{INFO}: [1]\n".encode(),
                    f"'{INFO}' is a list with other items; allowed a mapping"),
    "files_5": (f"{INFO}:\n  relative_file_paths: 5\n".encode(),
                f"'{INFO}.relative_file_paths' is int 5; allowed a list of file names"),
    "files_missing": (f"{INFO}:\n  version: 9\n".encode(),
                      f"'{INFO}.relative_file_paths' is missing"),
    "files_of_lists": (f"{INFO}:\n  relative_file_paths: [[a]]\n".encode(),
                       "is a list with other items"),
    "files_outside": (f"{INFO}:\n  relative_file_paths: [../../etc/x.mcap]\n".encode(),
                      "allowed a file name inside the bag directory"),
    "files_absolute": (f"{INFO}:\n  relative_file_paths: [/etc/x.mcap]\n".encode(),
                       "allowed a file name inside the bag directory"),
    "storage_a_map": (f"{INFO}:\n  relative_file_paths: [run_0.mcap]\n"
                      "  storage_identifier: {a: 1}\n".encode(),
                      f"'{INFO}.storage_identifier' is a mapping"),
    "custom_data_list": (f"{INFO}:\n  relative_file_paths: [run_0.mcap]\n"
                         "  custom_data: [1, 2]\n".encode(), f"'{INFO}.custom_data' is a list"),
    "custom_data_ints": (f"{INFO}:\n  relative_file_paths: [run_0.mcap]\n"
                         "  custom_data: {a: 1}\n".encode(), "allowed a mapping of strings"),
    "huge": (b"#" * (17 << 20), "larger than the limit"),
}


@pytest.mark.parametrize("case", sorted(BAD_METADATA))
def test_malformed_metadata_yaml_gives_one_line_and_exit_1(copy: Path, case: str) -> None:
    content, fragment = BAD_METADATA[case]
    (copy / "metadata.yaml").write_bytes(content)
    code, out, err = run_cli("bag", "info", str(copy))
    assert code == 1 and out == ""
    assert_one_line(err, "metadata.yaml", fragment)


def test_malformed_metadata_yaml_through_export_and_report(copy: Path) -> None:
    (copy / "metadata.yaml").write_bytes(_deep(5000))
    for args in (("bag", "export", str(copy), "--to", "csv"), ("report", str(copy))):
        code, out, err = run_cli(*args)
        assert code == 1 and out == ""
        assert_one_line(err, "nests deeper than 64 levels")
    assert not (copy / "export").exists()


# ---------------------------------------------------------------------------------------------
# 2. A flipped byte in the stored scenario text
# ---------------------------------------------------------------------------------------------

def _scenario_offsets(file: Path, text: str) -> list[int]:
    """Offsets in ``file`` of each stored copy of the scenario text (the MCAP record at the
    start; the rosbag2 record's YAML, which quotes it differently, is found by a line)."""
    data = file.read_bytes()
    needle = text.encode()
    out = []
    i = data.find(needle)
    while i >= 0:
        out.append(i)
        i = data.find(needle, i + 1)
    return out


def test_flipped_byte_in_the_stored_scenario_is_recovered_from_another_copy(
        copy: Path, base: SyntheticRun, tmp_path: Path) -> None:
    bag0 = open_bag(copy)
    text = bag0.custom[f"{PROJECT_KEY}.scenario"]
    file = mcap_of(copy)
    first = _scenario_offsets(file, text)[0]
    flip(file, first + text.index("t_end") + 3, 0x20)  # 't_end' -> 't_End'
    bag = open_bag(copy)
    assert bag.custom[f"{PROJECT_KEY}.scenario"] == text  # from metadata.yaml
    assert bag.damage is not None and "the MCAP record is damaged" in bag.damage
    paths = export(bag, "csv", tmp_path / "csv")
    assert (tmp_path / "csv" / "scenario.yaml").read_text() == text
    assert "checksum mismatch" in (tmp_path / "csv" / "damaged.txt").read_text()
    assert tmp_path / "csv" / "mass.csv" in paths
    # a bare .mcap file: the copy in the rosbag2 record at the end of the file is used
    bare = open_bag(file)
    assert bare.custom[f"{PROJECT_KEY}.scenario"] == text and bare.metadata_problem is None


def test_scenario_damaged_in_every_copy_gives_one_line(copy: Path) -> None:
    text = open_bag(copy).custom[f"{PROJECT_KEY}.scenario"]
    file = mcap_of(copy)
    flip(file, _scenario_offsets(file, text)[0] + 10, 0x01)
    meta = copy / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    custom = info[INFO]["custom_data"]
    custom[f"{PROJECT_KEY}.scenario"] = text.replace("t_end: 0.05", "t_end: 0.06", 1)
    meta.write_text(yaml.safe_dump(info, sort_keys=False))
    data = file.read_bytes()
    at = data.rfind(b"serialized_metadata")
    assert at > 0
    blob = data[at:]
    j = blob.find(b"t_end: 0.05")
    assert j > 0
    flip(file, at + j + 10, 0x03)  # 0.05 -> 0.06 in the rosbag2 record's copy
    bag = open_bag(copy)
    assert bag.metadata_problem is not None and bag.is_ours
    for args in (("bag", "export", str(copy), "--to", "npz"), ("report", str(copy))):
        code, out, err = run_cli(*args)
        assert code == 1 and out == ""
        assert_one_line(err, "damaged in every copy", "checksum mismatch")
    code, out, _ = run_cli("bag", "info", str(copy))
    assert code == 0 and "Metadata:     the stored scenario and policy" in out


def test_a_bag_without_checksum_takes_the_copy_two_of_three_agree_on(tmp_path: Path) -> None:
    src = Path(__file__).resolve().parents[1] / "bags" / "reference"  # written before 1.1
    work = tmp_path / "reference"
    shutil.copytree(src, work)
    text = open_bag(work).custom[f"{PROJECT_KEY}.scenario"]
    assert f"{PROJECT_KEY}.sha256" not in open_bag(work).custom
    file = mcap_of(work)
    flip(file, _scenario_offsets(file, text)[0] + text.index("t_end") + 8, 0x01)
    bag = open_bag(work)  # MCAP record, metadata.yaml, rosbag2 record: 2 of 3 agree
    assert bag.custom[f"{PROJECT_KEY}.scenario"] == text and bag.metadata_problem is None
    assert bag.damage is not None and "the MCAP record differs" in bag.damage
    bare = open_bag(file)  # two copies that differ: no way to tell, one line
    assert bare.metadata_problem is not None and "differ" in bare.metadata_problem
    code, out, err = run_cli("bag", "export", str(file), "--to", "csv", "--out",
                             str(tmp_path / "x"))
    assert code == 1 and out == ""
    assert_one_line(err, "none carries a checksum")


# ---------------------------------------------------------------------------------------------
# 3. Compression bombs: bounded memory
# ---------------------------------------------------------------------------------------------

BOMBS = {
    "zstd_declares_2.2GB": ("zstd", 2_200_000_000, 2_200_000_000, "beyond the limit"),
    "zstd_declares_1kB_holds_2.2GB": ("zstd", 1000, 2_200_000_000, "more than its declared"),
    "lz4_declares_1kB_holds_64MB": ("lz4", 1000, 64 * MB, "more than its declared"),
}


@pytest.mark.parametrize("case", sorted(BOMBS))
def test_chunk_bomb_is_refused_with_bounded_memory(tmp_path: Path, case: str) -> None:
    compression, declared, actual, fragment = BOMBS[case]
    file, stamps = bomb_bag(tmp_path / "bomb.mcap", compression, declared, actual)
    assert file.stat().st_size < 300_000  # a 264 kB-class file
    code, err, rss = peak_rss_of(["bag", "info", str(file)])
    assert code == 0 and "Traceback" not in err, err
    assert rss < RSS_LIMIT, f"bag info peaked at {rss / MB:.0f} MB"
    bag = open_bag(file)
    assert bag.damage is not None and fragment in bag.damage and bag.bad_chunks == 1
    assert [m.log_time_ns for m in bag.messages()] == stamps  # both good chunks recovered


def test_bag_play_of_a_bomb_keeps_memory_bounded(tmp_path: Path, domain_id: int) -> None:
    file, _ = bomb_bag(tmp_path / "bomb.mcap", "zstd", 1000, 2_200_000_000)
    code, err, rss = peak_rss_of(["bag", "play", str(file), "--rate", "1000",
                                  "--domain-id", str(domain_id)], env=ros_env(domain_id))
    assert code == 0 and "Traceback" not in err, err
    assert "damaged" in err and "2 recovered messages" in err
    assert rss < RSS_LIMIT, f"bag play peaked at {rss / MB:.0f} MB"


# ---------------------------------------------------------------------------------------------
# 4. Recovery continues past a bad chunk
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_one_flipped_bit_costs_only_its_chunk(copy: Path, where: str) -> None:
    file = mcap_of(copy)
    chunks = chunk_messages(file)
    assert len(chunks) >= 10
    i = {"first": 0, "middle": len(chunks) // 2, "last": len(chunks) - 1}[where]
    ci, victim = chunks[i]
    intact = [m for _, msgs in chunks for m in msgs]
    assert victim and len(intact) == sum(open_bag(copy).topics[t].count
                                         for t in open_bag(copy).topics)
    with open(file, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    channels = {c.id: c.topic for c in summary.channels.values()}
    flip(file, ci.chunk_start_offset + ci.chunk_length - 3, 0x10)  # inside its data
    bag = open_bag(copy)
    assert bag.bad_chunks == 1 and bag.damage is not None and "chunk skipped" in bag.damage
    want = [(channels[c], t, d) for j, (_, msgs) in enumerate(chunks) if j != i
            for c, t, d in msgs]
    got = [msg_key(m) for m in bag.messages()]
    assert got == want and bag.recovered == len(want) == len(intact) - len(victim)


def test_a_flipped_bit_in_the_first_chunk_of_a_recorded_run(tmp_path: Path) -> None:
    """The committed reference run (zstd, as ``hazard run --record`` writes): a bit in its
    first chunk costs that chunk's messages, the second chunk is read whole."""
    work = tmp_path / "reference"
    shutil.copytree(Path(__file__).resolve().parents[1] / "bags" / "reference", work)
    file = mcap_of(work)
    chunks = chunk_messages(file)
    ci, victim = chunks[0]
    flip(file, ci.chunk_start_offset + ci.chunk_length // 2, 0x04)
    bag = open_bag(work)
    want = [(t, d) for _, msgs in chunks[1:] for _, t, d in msgs]
    assert victim and want
    assert [(m.log_time_ns, m.data) for m in bag.messages()] == want
    assert bag.recovered == len(want) and bag.bad_chunks == 1


def test_a_damaged_chunk_length_resyncs_to_the_next_good_chunk(copy: Path) -> None:
    file = mcap_of(copy)
    chunks = chunk_messages(file)
    i = 3
    ci, _ = chunks[i]
    flip(file, ci.chunk_start_offset + 1 + 5, 0x40)  # the record length: framing is lost
    bag = open_bag(copy)
    got = [(m.log_time_ns, m.data) for m in bag.messages()]
    want = [(t, d) for j, (_, msgs) in enumerate(chunks) if j != i for _, t, d in msgs]
    assert got == want, (len(got), len(want))
    assert "resumes at the next good chunk" in (bag.damage or "") or any(
        "resumes" in p for p in bag.problems)


def test_damaged_summary_is_damage_but_every_message_is_read(copy: Path) -> None:
    file = mcap_of(copy)
    whole = [msg_key(m) for m in open_bag(copy).messages()]
    size = file.stat().st_size
    flip(file, size - 8 - 30, 0x01)  # inside the summary offsets, before the footer
    bag = open_bag(copy)
    assert [msg_key(m) for m in bag.messages()] == whole
    assert bag.damage is not None and "summary" in bag.damage


# ---------------------------------------------------------------------------------------------
# 5. Undecodable messages are counted and skipped
# ---------------------------------------------------------------------------------------------

def test_undecodable_messages_are_counted_and_skipped(tmp_path: Path) -> None:
    odom = Topics.odom("s0")
    run = write_synthetic_bag(tmp_path / "run", np.random.default_rng(3),
                              undecodable=[(odom, 2), (Topics.DIAGNOSTICS, 4)])
    code, _, err = run_cli("bag", "export", str(run.directory), "--to", "csv", "--out",
                           str(tmp_path / "csv"))
    assert code == 0, err
    note = (tmp_path / "csv" / "damaged.txt").read_text()
    assert f"{odom}: 1 messages did not decode" in note
    assert f"{Topics.DIAGNOSTICS}: 1 messages did not decode" in note
    _, rows = read_csv(tmp_path / "csv" / "positions.csv")
    s0 = [float(r[0]) for r in rows if r[1] == "s0"]
    assert s0 == [t for k, t in enumerate(run.t) if k != 2]
    _, mass = read_csv(tmp_path / "csv" / "mass.csv")
    assert [float(r[0]) for r in mass if r[1] == "s0"] == [t for k, t in enumerate(run.t)
                                                          if k != 4]
    report = write_report([open_bag(run.directory)], tmp_path / "rep")
    text = report.markdown.read_text()
    assert f"1 messages on {odom} did not decode" in text
    assert f"1 messages on {Topics.DIAGNOSTICS} did not decode" in text


# ---------------------------------------------------------------------------------------------
# 6. bag play: gaps, signals, rates
# ---------------------------------------------------------------------------------------------

def _m(t: int) -> BagMessage:
    return BagMessage("/x", t, t, 0, b"")


def test_schedule_caps_gaps_and_reports_them() -> None:
    msgs = [_m(0), _m(1_000_000_000), _m(10**18), _m(10**18 + 500_000_000), _m(5)]
    plan, cut = schedule(msgs, 0.0, 2.0, max_gap_s=5.0)
    assert [d for d, _ in plan] == pytest.approx([0.0, 0.5, 5.5, 5.75, 5.75])
    assert cut == pytest.approx([(10**18 - 1e9) / 1e9 / 2.0])
    plan, cut = schedule(msgs, 0.0, 1.0)  # no cap: the recorded spacing
    assert plan[2][0] == pytest.approx(1e9) and not cut


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "-inf", "1e-300", "1e300",
                                   "0.0009", "1000.5"])
def test_out_of_range_rate_gives_one_line_and_exit_2(tmp_path: Path, value: str) -> None:
    code, out, err = run_cli("bag", "play", str(tmp_path / "none"), f"--rate={value}")
    assert code == 2 and out == ""
    assert_one_line(err, "--rate", "allowed 0.001 to 1000")


@pytest.mark.parametrize(("option", "value"), [("--max-gap", "0"), ("--max-gap", "nan"),
                                                ("--max-gap", "1e9"), ("--wait-timeout", "-1"),
                                                ("--wait-timeout", "inf"),
                                                ("--start-offset", "1e300"),
                                                ("--domain-id", "500")])
def test_out_of_range_play_options_give_one_line(tmp_path: Path, option: str,
                                                 value: str) -> None:
    code, _, err = run_cli("bag", "play", str(tmp_path / "none"), f"{option}={value}")
    assert code == 2
    assert_one_line(err, option, "allowed")


@pytest.fixture
def jump_bag(tmp_path: Path) -> SyntheticRun:
    """A hazard bag whose last step is logged 1e18 ns (31 years) after the others."""
    return write_synthetic_bag(tmp_path / "jump", np.random.default_rng(5),
                               log_time_jump_ns=10**18)


def _player(launcher: Launcher, domain: int, bag: Path, *args: str) -> Any:
    return launcher.start("player", [hazard_executable(), "bag", "play", str(bag), *args,
                                     "--domain-id", str(domain)], ros_env(domain))


def test_play_caps_a_huge_gap_and_logs_it(jump_bag: SyntheticRun, domain_id: int,
                                          launcher: Launcher) -> None:
    proc = _player(launcher, domain_id, jump_bag.directory, "--max-gap", "0.2")
    assert proc.wait(60) == 0, proc.output()[-2000:]
    assert "--max-gap 0.2 s applied to 1 gap(s)" in proc.output()
    assert "Traceback" not in proc.output()


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 0)])
def test_play_stops_promptly_on_a_signal_mid_gap(jump_bag: SyntheticRun, domain_id: int,
                                                 launcher: Launcher, sig: int,
                                                 code: int) -> None:
    proc = _player(launcher, domain_id, jump_bag.directory, "--max-gap", "600")
    proc.wait_for_output("applied to 1 gap(s)", timeout=60)
    proc.popen.send_signal(sig)
    assert proc.wait(10) == code, proc.output()[-2000:]
    assert "Traceback" not in proc.output()


# ---------------------------------------------------------------------------------------------
# 7. The recorder: a full disk, a late start
# ---------------------------------------------------------------------------------------------

RECORDER = INSTALL / "hazard_bag" / "lib" / "hazard_bag" / "recorder"


def _limited(cmd: list[str], fsize: int) -> list[str]:
    """``cmd`` under RLIMIT_FSIZE = ``fsize`` bytes with SIGXFSZ ignored (inherited through
    exec): a write beyond it fails with EFBIG, as a full disk fails with ENOSPC, from the same
    write call, without root or a mount."""
    pre = ("import os, resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
           f"resource.setrlimit(resource.RLIMIT_FSIZE, ({fsize}, {fsize})); "
           "os.execv(sys.argv[1], sys.argv[1:])")
    return [sys.executable, "-c", pre, *cmd]


def test_recording_into_a_full_disk_gives_one_line_naming_the_path(
        tmp_path: Path, domain_id: int, launcher: Launcher, probe: Probe) -> None:
    from geometry_msgs.msg import Vector3Stamped

    from hazard_msgs_py import codecs, qos

    out = tmp_path / "full"
    rec = launcher.start("recorder", _limited(
        [str(RECORDER), "--ros-args", *p("output", out), "-p", "topics:=[/probe/value]",
         *p("chunk_size", 4096)], 64 * 1024), ros_env(domain_id))
    pub = probe.publisher("/probe/value", Vector3Stamped, qos.STREAM)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, what="the recorder's match",
                     procs=[rec])
    k = 0
    while rec.running() and k < 200_000:
        pub.publish(codecs.encode_l2(k * 1000, float(k), 0.0, 0.0))
        k += 1
        if k % 100 == 0:
            probe.executor.spin_once(timeout_sec=0.001)
    assert rec.wait(60) == 1, rec.output()[-2000:]
    logs = ("[INFO]", "[WARN]")  # the recorder's ROS log lines before the failure
    err = "\n".join(ln for ln in rec.stderr().splitlines() if not ln.startswith(logs))
    line = assert_one_line(err, "recorder: error:", str(out / "full_0.mcap"),
                           "cannot write: File too large")
    assert "Traceback" not in rec.output(), line
    bag = open_bag(out)  # what reached the disk is readable up to its last full chunk
    assert bag.damage is not None and bag.recovered and bag.recovered > 100


def test_a_late_recorder_says_so_in_the_bag(tmp_path: Path, domain_id: int,
                                            launcher: Launcher, probe: Probe) -> None:
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from hazard_msgs_py import codecs, qos

    pub = probe.publisher(Topics.CLOCK, Clock, qos.CLOCK)
    latched = probe.publisher("/probe/latched", Vector3Stamped, QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    dt = 10_000_000
    for k in range(50):  # 0.5 s of sim time before the recorder exists
        pub.publish(codecs.encode_clock(k * dt))
        latched.publish(codecs.encode_l2(k * dt, float(k), 0.0, 0.0))
    rec = launcher.start("recorder", [str(RECORDER), "--ros-args", *p("output", tmp_path / "b"),
                                      "-p", "topics:=[/clock, /probe/latched]",
                                      *p("chunk_size", 1024)], ros_env(domain_id))
    probe.spin_until(lambda: pub.get_subscription_count() > 0
                     and latched.get_subscription_count() > 0, what="the recorder's match",
                     procs=[rec])
    file = tmp_path / "b" / "b_0.mcap"
    empty = file.stat().st_size if file.exists() else 0
    ticks = iter(range(50, 100_000))

    def recording() -> bool:  # publish until a chunk of /clock has reached the file
        pub.publish(codecs.encode_clock(next(ticks) * dt))
        return file.exists() and file.stat().st_size > empty + 1024

    probe.spin_until(recording, what="the recorder's first chunk", procs=[rec])
    rec.interrupt()
    assert rec.wait(40) == 0, rec.output()[-2000:]
    bag = open_bag(tmp_path / "b")
    first = next(m.data for m in bag.messages([Topics.CLOCK]))
    from rclpy.serialization import deserialize_message

    want = codecs.ns_from_stamp(deserialize_message(first, Clock).clock)
    assert want >= 50 * dt and bag.first_stamp_ns == want and not bag.intact
    # the latched topic's history reaches back to t = 0: stored per topic
    assert bag.first_stamps == {Topics.CLOCK: want, "/probe/latched": 0}
    meta = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["custom_data"]
    assert meta["hazard_guidance.recording.first_stamp_ns"] == str(want)
    code, out, _ = run_cli("bag", "info", str(tmp_path / "b"))
    assert code == 0 and f"Late start:   the recorder joined late: its first stamp is " \
        f"t = {want / 1e9:.3f} s" in out
    assert "transient-local history reaches back to t = 0.000 s on 1 topic(s): " \
        "/probe/latched" in out


def test_a_late_bag_is_not_intact_in_the_report(tmp_path: Path) -> None:
    run = write_synthetic_bag(tmp_path / "late", np.random.default_rng(2), start_step=690)
    bag = open_bag(run.directory)
    assert bag.late_s == pytest.approx(6.9) and bag.damage is None and not bag.intact
    text = write_report([bag], tmp_path / "rep").markdown.read_text()
    assert "late: recording starts at t = 6.90 s" in text and "| intact |" not in text
    assert "**Late start:**" in text
    paths = export(bag, "csv", tmp_path / "csv")
    assert tmp_path / "csv" / "damaged.txt" in paths
    assert "joined late" in (tmp_path / "csv" / "damaged.txt").read_text()


# ---------------------------------------------------------------------------------------------
# 9. Property: any damage gives one line and bounded memory, or a correct recovery
# ---------------------------------------------------------------------------------------------

def peak_rss() -> int:
    """This process's peak RSS (bytes) since it started or since the last reset_peak_rss()."""
    return peak_rss_kb() * 1024


DECODED = [Topics.odom("s0"), Topics.cmd_vel("s1"), Topics.measurement("s0"),
           Topics.DIAGNOSTICS, Topics.OBSERVER_L2_ERROR, Topics.PLANT_FIELD]
"""Topics that export decodes (a message cut on them must be counted)."""


DAMAGE = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0), st.integers(0, 7)),
    st.tuples(st.just("flip_region"), st.sampled_from(["chunk", "summary", "metadata"]),
              st.floats(0.0, 1.0), st.integers(0, 7)),
    st.tuples(st.just("bytes"), st.floats(0.0, 1.0), st.binary(min_size=1, max_size=64)),
    st.tuples(st.just("metadata_yaml"), st.sampled_from(sorted(BAD_METADATA))),
    st.tuples(st.just("bomb"), st.sampled_from(sorted(BOMBS))),
    st.tuples(st.just("generated"),
              st.lists(st.tuples(st.sampled_from(DECODED), st.integers(0, SYNTHETIC_STEPS - 1)),
                       max_size=4, unique=True),
              st.sampled_from([0, 1, 10**9, 10**18, 10**19])),
)
"""Damage classes: truncation, a flipped bit anywhere or in the chunks / summary / metadata
records, overwritten bytes, a malformed metadata.yaml, a compression bomb, and freshly written
bags with undecodable messages and an absurd log time."""


def _apply(directory: Path, damage: tuple[Any, ...], regions: dict[str, tuple[int, int]]
           ) -> Path:
    file = mcap_of(directory)
    size = file.stat().st_size
    kind = damage[0]
    if kind == "truncate":
        os.truncate(file, int(size * damage[1]))
    elif kind == "flip":
        flip(file, min(size - 1, int(size * damage[1])), 1 << damage[2])
    elif kind == "flip_region":
        lo, hi = regions[damage[1]]
        flip(file, lo + min(hi - lo - 1, int((hi - lo) * damage[2])), 1 << damage[3])
    elif kind == "bytes":
        at = min(size - 1, int(size * damage[1]))
        data = bytearray(file.read_bytes())
        data[at:at + len(damage[2])] = damage[2]
        file.write_bytes(bytes(data))
    else:
        if damage[1] == "huge":  # the size limit is tested above; keep examples small
            (directory / "metadata.yaml").write_bytes(BAD_METADATA["5000_deep"][0])
        else:
            (directory / "metadata.yaml").write_bytes(BAD_METADATA[damage[1]][0])
    return directory


def _regions(file: Path) -> dict[str, tuple[int, int]]:
    with open(file, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        chunks = summary.chunk_indexes
        lo = chunks[0].chunk_start_offset
        hi = chunks[-1].chunk_start_offset + chunks[-1].chunk_length
        meta = sorted(m.offset for m in summary.metadata_indexes)
        fh.seek(-8 - 20, 2)
        footer_summary_start = int.from_bytes(fh.read(8), "little")
    size = file.stat().st_size
    return {"chunk": (lo, hi), "summary": (footer_summary_start, size - 8),
            "metadata": (meta[0], lo)}


@settings(max_examples=50, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(damage=DAMAGE)
def test_property_damaged_bags_fail_in_one_line_or_recover(
        base: SyntheticRun, tmp_path_factory: pytest.TempPathFactory,
        damage: tuple[Any, ...]) -> None:
    event(damage[0] if damage[0] != "flip_region" else f"flip in {damage[1]}")
    tmp = tmp_path_factory.mktemp("prop")
    reset_peak_rss()
    rss0 = peak_rss()
    if damage[0] == "bomb":
        compression, declared, actual, fragment = BOMBS[damage[1]]
        file, stamps = bomb_bag(tmp / "bomb.mcap", compression, declared, actual)
        code, out, err = run_cli("bag", "info", str(file))
        bag = open_bag(file)
        assert code == 0 and fragment in out, (damage, err)
        assert [m.log_time_ns for m in bag.messages()] == stamps
        assert peak_rss() - rss0 < RSS_GROWTH, damage
        return
    if damage[0] == "generated":
        cut, jump = damage[1], damage[2]
        run = write_synthetic_bag(tmp / "run", np.random.default_rng(1), undecodable=cut,
                                  log_time_jump_ns=jump)
        code, out, err = run_cli("bag", "info", str(run.directory))
        assert code == 0 and "Traceback" not in err, (damage, err)
        series = load_run(open_bag(run.directory), fields=True)
        want: dict[str, int] = {}
        for topic, _k in cut:
            want[topic] = want.get(topic, 0) + 1
        assert series.bad == want, damage
        ecode, _, eerr = run_cli("bag", "export", str(run.directory), "--to", "npz", "--out",
                                 str(tmp / "npz"))
        assert ecode == 0, (damage, eerr)
        assert peak_rss() - rss0 < RSS_GROWTH, damage
        return
    original = [msg_key(m) for m in open_bag(base.directory).messages()]
    regions = _regions(mcap_of(base.directory))
    work = tmp / "run"
    shutil.copytree(base.directory, work)
    _apply(work, damage, regions)
    code, _, err = run_cli("bag", "info", str(work))
    ecode, _, eerr = run_cli("bag", "export", str(work), "--to", "npz", "--out",
                             str(tmp / "npz"))
    assert peak_rss() - rss0 < RSS_GROWTH, damage
    for c, e in ((code, err), (ecode, eerr)):
        assert c in (0, 1), (damage, c, e)
        if c:
            assert_one_line(e)
    if code == 0:
        bag = open_bag(work)
        got = [msg_key(m) for m in bag.messages()]
        remaining = list(original)
        for g in got:  # every recovered message is an original one, none invented
            assert g in remaining, (damage, g[:2])
            remaining.remove(g)
        if bag.damage is None and bag.metadata_problem is None:
            assert got == original, damage
        assert (bag.recovered is None) == (bag.damage is None)
    if ecode == 0:
        with np.load(tmp / "npz" / "run.npz") as z:
            t = z["s0/t"]
        assert set(np.round(t, 9)) <= set(np.round(base.t, 9))
