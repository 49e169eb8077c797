"""Process faults and run isolation of ``hazard run`` (issue 11, items 1 and 3).

* Killed outright (SIGKILL) mid-recording, ``hazard run`` leaves no node behind: every child
  asked the kernel for SIGTERM at its parent's death, and stops cleanly on it (so even the bag
  is finalized).
* SIGTERM and SIGHUP stop a run cleanly: exit 143 and 129, a finalized bag, no traceback; a
  node sent SIGTERM exits 0 without a traceback.
* A random domain with participants on this machine is skipped; the participants found on an
  explicit ``--domain-id`` are logged.
* A stray graph on the SAME domain, in another partition, does not disturb a run: its result
  equals ``python -m hazard_core.study``'s.
* A ``state_file`` in a missing directory is one line and exit 2; a stalled run names a log
  directory that still exists.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rosgraph_msgs.msg import Clock

from graph_helpers import (
    START_LINES,
    Launcher,
    NodeProcess,
    Probe,
    find_processes,
    hazard_executable,
    p,
    ros_env,
    wait_until,
)
from hazard_bag.reader import open_bag
from hazard_bringup import isolation
from hazard_core.scenario import load_scenario
from hazard_msgs_py import codecs, qos
from hazard_msgs_py.names import Topics

pytestmark = pytest.mark.ros

CHILDREN = ("hazard_bag/recorder", "hazard_plant/plant", "hazard_observer/observer",
            "hazard_guidance/guidance")
"""A fragment of each child's command line (``lib/<pkg>/<exe>``)."""


def _scenario(tmp: Path, name: str, t_end: float, policy: str) -> Path:
    scn = load_scenario("paper").with_policy(policy).with_overrides({"time.t_end": t_end})
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    return path


def _children(domain: int) -> dict[str, list[int]]:
    """Live (not zombie) child processes of this session's ``hazard run`` on ``domain``."""
    return {c: pids for c in CHILDREN if (pids := find_processes(c, domain))}


def _recording_run(launcher: Launcher, tmp: Path, domain: int, extra: Sequence[str] = ()
                   ) -> tuple[NodeProcess, Path, Path]:
    """A realtime ``hazard run`` recording into ``tmp/bag``, waited on until its four
    children are up and the bag has data: (process, bag directory, log directory)."""
    bag, logs = tmp / "bag", tmp / "logs"
    run = launcher.start("hazard", [
        hazard_executable(), "run", "paper", "--policy", "binary", "--mode", "realtime",
        "--duration", "120", "--domain-id", str(domain), "--record", str(bag),
        "--log-dir", str(logs), *extra], ros_env(domain))

    def recording() -> bool:
        assert run.running(), f"hazard run exited {run.popen.returncode}:\n{run.stderr()}"
        mcap = list(bag.glob("*.mcap"))
        return len(_children(domain)) == 4 and bool(mcap) and mcap[0].stat().st_size > 200_000

    wait_until(recording, 90, "hazard run's four children and 200 kB of bag")
    return run, bag, logs / "binary"


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by init, does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[-1].split()[0] != "Z"


def _no_traceback(*texts: str) -> None:
    for text in texts:
        assert "Traceback" not in text, text[-3000:]


def _assert_bag_has_every_topic(bag: Path) -> None:
    """metadata.yaml written, ``hazard bag info`` exits 0, every graph topic recorded."""
    assert (bag / "metadata.yaml").is_file(), sorted(p.name for p in bag.iterdir())
    info = subprocess.run([hazard_executable(), "bag", "info", str(bag)], capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    opened = open_bag(bag)
    sensors = [s.name for s in load_scenario("paper").sensors]
    counts = {t: opened.topics[t].count if t in opened.topics else 0
              for t in Topics.graph(sensors)}
    assert all(n > 0 for n in counts.values()), counts


# ---------------------------------------------------------------------------------------------
# 1. SIGKILL: no orphans within 2 s
# ---------------------------------------------------------------------------------------------


def test_sigkill_of_hazard_run_leaves_no_node_alive(tmp_path: Path, domain_id: int,
                                                   launcher: Launcher) -> None:
    run, bag, logs = _recording_run(launcher, tmp_path, domain_id)
    children = {pid: name for name, pids in _children(domain_id).items() for pid in pids}
    run.popen.send_signal(signal.SIGKILL)
    t0 = time.monotonic()
    gone: dict[str, float] = {}

    while len(gone) < len(children) and time.monotonic() - t0 < 5.0:
        for pid, name in children.items():  # a cheap look at the known pids: exact timing
            if name not in gone and not _alive(pid):
                gone[name] = time.monotonic() - t0
        time.sleep(0.005)
    left = sorted(set(children.values()) - set(gone))
    assert not left and max(gone.values()) <= 2.0, f"gone after (s): {gone}; left: {left}"
    assert run.wait(5) == -signal.SIGKILL
    assert not _children(domain_id)  # ... and nothing else of it either
    # They were stopped by SIGTERM, cleanly: the recorder even finalized the bag.
    _no_traceback(*(f.read_text(errors="replace") for f in logs.glob("*.log")))
    _assert_bag_has_every_topic(bag)


def test_a_child_asks_for_sigterm_at_its_parents_death(monkeypatch: pytest.MonkeyPatch) -> None:
    from hazard_bringup.graph import die_with_parent

    query = ("import ctypes; s = ctypes.c_int(); "
             "ctypes.CDLL(None).prctl(2, ctypes.byref(s), 0, 0, 0); print(s.value)")  # GET
    out = subprocess.run([sys.executable, "-c", query], capture_output=True, text=True,
                         preexec_fn=die_with_parent(), timeout=60)
    assert out.stdout.strip() == str(int(signal.SIGTERM)), out
    # The race: the parent died before the request (the child sees another parent pid).
    monkeypatch.setattr(os, "getppid", lambda: -1)  # copied into the forked child
    child = subprocess.Popen(["true"], preexec_fn=die_with_parent())
    assert child.wait(60) == -signal.SIGKILL


# ---------------------------------------------------------------------------------------------
# 2. SIGTERM, SIGHUP: a clean stop, 143 and 129
# ---------------------------------------------------------------------------------------------


def test_sigterm_stops_the_run_with_143_and_a_finalized_bag(tmp_path: Path, domain_id: int,
                                                            launcher: Launcher) -> None:
    run, bag, logs = _recording_run(launcher, tmp_path, domain_id)
    run.popen.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    code = run.wait(40)
    assert code == 143, f"exit {code}; stderr:\n{run.stderr()[-3000:]}"
    assert time.monotonic() - t0 < 15.0  # the nodes first: no 30 s drain of a live graph
    assert "stopped by SIGTERM" in run.stderr(), run.stderr()
    _no_traceback(run.output(), *(f.read_text(errors="replace") for f in logs.glob("*.log")))
    assert not _children(domain_id)
    _assert_bag_has_every_topic(bag)


def test_sighup_stops_a_lockstep_run_with_129(tmp_path: Path, domain_id: int,
                                             launcher: Launcher) -> None:
    logs = tmp_path / "logs"
    run = launcher.start("hazard", [
        hazard_executable(), "run", "paper", "--policy", "ternary", "--duration", "600",
        "--domain-id", str(domain_id), "--log-dir", str(logs)], ros_env(domain_id))

    def started() -> bool:
        assert run.running(), run.stderr()
        texts = {n: (logs / "ternary" / f"{n}.log") for n in START_LINES}
        return all(f.exists() and START_LINES[n] in f.read_text(errors="replace")
                   for n, f in texts.items())

    wait_until(started, 60, "the three nodes of hazard run to start")
    run.popen.send_signal(signal.SIGHUP)
    code = run.wait(30)
    assert code == 129, f"exit {code}; stderr:\n{run.stderr()[-3000:]}"
    assert "stopped by SIGHUP" in run.stderr(), run.stderr()
    _no_traceback(run.output(), *(f.read_text(errors="replace")
                                  for f in (logs / "ternary").glob("*.log")))
    assert not _children(domain_id)


@pytest.mark.parametrize("node", ["plant", "observer", "guidance"])
def test_a_node_sent_sigterm_exits_0_without_a_traceback(node: str, domain_id: int,
                                                         launcher: Launcher) -> None:
    proc = launcher.node(node, domain_id, p("scenario", "paper"))
    proc.wait_for_output(START_LINES[node])
    proc.popen.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0, proc.output()[-3000:]
    _no_traceback(proc.output())


# ---------------------------------------------------------------------------------------------
# 3. Domains: a busy random domain is skipped; participants on an explicit one are found
# ---------------------------------------------------------------------------------------------


def test_a_random_domain_with_participants_is_skipped() -> None:
    seed = 11
    order = list(range(isolation.RANDOM_DOMAINS[0], isolation.RANDOM_DOMAINS[1] + 1))
    random.Random(seed).shuffle(order)  # the order pick_free_domain tries them in
    assert isolation.pick_free_domain(random.Random(seed), bound=set()) == order[0]
    # participant 3 of the first domain, participant 0 of the second, a multicast listener
    # on the third: the fourth is taken
    busy = {isolation.domain_port_range(order[0]).start + isolation.UNICAST_OFFSET + 2 * 3,
            isolation.domain_port_range(order[1]).start + isolation.UNICAST_OFFSET + 1,
            isolation.domain_port_range(order[2]).start}
    assert isolation.pick_free_domain(random.Random(seed), bound=busy) == order[3]
    assert isolation.participant_ids(order[0], sorted(busy)) == [3]
    assert isolation.participant_ids(order[1], sorted(busy)) == [0]
    with pytest.raises(isolation.IsolationError, match="give one with --domain-id"):
        isolation.pick_free_domain(random.Random(seed), tries=3, bound=busy)


def test_a_bound_port_is_read_from_the_kernel() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        assert port in isolation.bound_udp_ports()
        domain = (port - isolation.PORT_BASE) // isolation.DOMAIN_GAIN
        if 0 <= domain <= 232:
            assert port in isolation.domain_ports_in_use(domain)
    with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as sock6:
        sock6.bind(("::1", 0))
        assert sock6.getsockname()[1] in isolation.bound_udp_ports()


def test_a_ros_participant_is_seen_in_its_domains_ports(domain_id: int, probe: Probe) -> None:
    used = isolation.domain_ports_in_use(domain_id)
    assert len(isolation.participant_ids(domain_id, used)) >= 1, used
    assert "participant(s) (UDP ports" in isolation.describe_domain_use(domain_id, used)


def test_profile_puts_every_endpoint_in_the_partition(tmp_path: Path) -> None:
    text = isolation.write_profile(tmp_path / "p.xml", "hazard_run_abc").read_text()
    assert text.count("<name>hazard_run_abc</name>") == 2
    assert '<data_writer profile_name="hazard_run_writer" is_default_profile="true">' in text
    assert '<data_reader profile_name="hazard_run_reader" is_default_profile="true">' in text
    assert "<initialAnnouncements>" in text  # the participant profile is kept
    assert "<partition>" not in isolation.profile_xml(None)
    for bad in ("*", "a?", "", "x" * 101, "a b", "<x>"):
        assert isolation.partition_problem(bad), bad
    assert isolation.partition_problem(isolation.new_partition()) is None


@pytest.mark.parametrize(("args", "needle"), [
    (["--partition", "hazard*"], "--partition hazard*: allowed"),
    (["--partition", ""], "--partition : allowed"),
])
def test_bad_partition_is_one_line_and_exit_2(args: list[str], needle: str,
                                              domain_id: int) -> None:
    out = subprocess.run([hazard_executable(), "run", "paper", *args], capture_output=True,
                         text=True, timeout=60, env=ros_env(domain_id))
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and needle in out.stderr, out.stderr


# ---------------------------------------------------------------------------------------------
# 4. Partitions: a stray graph on the same domain does not disturb the run
# ---------------------------------------------------------------------------------------------


def _assert_close(got: Sequence[float], want: Sequence[float], what: str) -> None:
    assert len(got) == len(want), f"{what}: {len(got)} samples, the study has {len(want)}"
    np.testing.assert_allclose(np.asarray(got, float), np.asarray(want, float), rtol=0,
                               atol=1e-9, err_msg=what)


def _assert_run_equal(got: Mapping[str, Any], want: Mapping[str, Any]) -> None:
    assert [e["mode"] for e in got["events"]] == [e["mode"] for e in want["events"]]
    _assert_close([e["t"] for e in got["events"]], [e["t"] for e in want["events"]], "events")
    _assert_close(got["mass"]["m"], want["mass"]["m"], "mass")
    _assert_close(got["l2_error"]["e"], want["l2_error"]["e"], "l2_error")


def test_a_stray_graph_on_the_same_domain_does_not_disturb_the_run(
        tmp_path: Path, domain_id: int, launcher: Launcher, probe: Probe) -> None:
    mine = _scenario(tmp_path, "mine", 1.5, "binary")
    stray = _scenario(tmp_path, "stray", 600.0, "ternary")
    study = subprocess.run([sys.executable, "-m", "hazard_core.study", str(mine), "--policy",
                            "binary", "--json"], capture_output=True, text=True, timeout=120)
    assert study.returncode == 0, study.stderr
    want = json.loads(study.stdout)["runs"]["binary"]
    assert [e["mode"] for e in want["events"]] == ["averse"], want["events"]  # not vacuous

    # The leftover: a whole graph of the other policy, stepping in realtime on this domain,
    # in the default partition (as bare nodes, or a graph of another tool, would be).
    sim = p("use_sim_time", True)
    procs = launcher.graph(domain_id, common=p("scenario", stray),
                           plant=[*p("mode", "realtime"), *p("rate", 1.0)],
                           observer=sim, guidance=sim)
    clock = probe.record(Topics.CLOCK, Clock, qos.CLOCK)
    probe.spin_until(lambda: any(codecs.decode_clock(c) > 300_000_000 for c in clock.messages),
                     what="the stray graph's /clock past 0.3 s", procs=procs.values())

    run = launcher.start("hazard", [hazard_executable(), "run", str(mine), "--policy",
                                    "binary", "--json", "--domain-id", str(domain_id)],
                         ros_env(domain_id))
    code = run.wait(150)
    assert code == 0, f"hazard run exited {code}:\n{run.stderr()[-3000:]}"
    _assert_run_equal(json.loads(run.stdout())["runs"]["binary"], want)
    assert re.search(rf"ROS domain {domain_id} already has \d+ participant\(s\)",
                     run.stderr()), run.stderr()
    _no_traceback(run.output())
    # ... and the stray graph was there, stepping, the whole time
    assert all(proc.running() for proc in procs.values())
    seen = max(codecs.decode_clock(c) for c in clock.messages)
    probe.spin_until(lambda: max(codecs.decode_clock(c) for c in clock.messages) > seen,
                     what="the stray graph's /clock to go on", procs=procs.values())


# ---------------------------------------------------------------------------------------------
# 5. Other faults: a state_file in a missing directory; the stall error's log directory
# ---------------------------------------------------------------------------------------------


def test_state_file_in_a_missing_directory_is_one_line_and_exit_2(
        tmp_path: Path, domain_id: int, launcher: Launcher) -> None:
    state = tmp_path / "missing" / "state.json"
    proc = launcher.node("guidance", domain_id, [*p("scenario", "paper"),
                                                 *p("state_file", state)])
    assert proc.wait(30) == 2, proc.output()[-2000:]
    assert proc.stderr() == (f"guidance: error: parameter 'state_file' = '{state}': directory "
                             f"'{state.parent}' does not exist\n"), proc.stderr()


def test_a_stalled_run_names_a_log_directory_that_exists(domain_id: int,
                                                         launcher: Launcher) -> None:
    run = launcher.start("hazard", [
        hazard_executable(), "run", "paper", "--policy", "binary", "--duration", "600",
        "--domain-id", str(domain_id), "--stall-timeout", "3"], ros_env(domain_id))
    observers: list[int] = []

    def observer_up() -> bool:
        assert run.running(), run.stderr()
        observers[:] = find_processes("hazard_observer/observer", domain_id)
        return bool(observers)

    wait_until(observer_up, 60, "the observer of hazard run")
    os.kill(observers[0], signal.SIGSTOP)  # before or after its first step: a stall either way
    code = run.wait(60)
    assert code == 1, run.stderr()[-3000:]
    found = re.search(r"made no progress for 3 s .*; the nodes' logs are in (\S+)$",
                      run.stderr(), re.MULTILINE)
    assert found, run.stderr()
    logs = Path(found.group(1))
    try:
        assert sorted(f.name for f in logs.iterdir()) == ["guidance.log", "observer.log",
                                                          "plant.log"]
    finally:
        shutil.rmtree(logs.parent, ignore_errors=True)
