"""Shared helpers of the node-graph tests (``test_graph.py``, ``test_nodes_cli.py``).

* :func:`next_domain_id` / :func:`ros_env`: an isolated ROS domain per test (1..232, never 0),
  localhost-only discovery;
* :class:`NodeProcess` / :class:`Launcher`: start a node executable (or ``hazard``) as its own
  process group with its output in a log file, wait on its log or exit, and always stop it
  (SIGINT, then SIGKILL);
* :class:`Probe`: an in-test ROS participant on its own rclpy Context that records topics and
  publishes, spun until a condition holds or a deadline passes (no bare sleeps);
* :func:`wait_until`, :func:`find_processes`: condition waits on the OS side.

rclpy is imported lazily, so importing this module costs nothing for the core tests.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
TIMEOUT = 60.0
"""Generous deadline (s) for a condition wait; the tests normally finish far sooner."""

NODES = {"plant": ("hazard_plant", "plant"), "observer": ("hazard_observer", "observer"),
         "guidance": ("hazard_guidance", "guidance")}
OTHER_EXECUTABLES = {"reading_adapter": ("hazard_observer", "reading_adapter")}
"""Executables that are not one of the graph's three nodes."""
START_LINES = {"plant": "plant: scenario", "observer": "observer:", "guidance": "guidance:"}
"""Text each node logs once it is configured and about to spin."""

_DOMAIN_COUNTER = itertools.count()
_DOMAIN_SPAN = 232


def _domains_in_use() -> set[int]:
    """ROS_DOMAIN_IDs in the environment of the machine's live processes."""
    used: set[int] = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:
            continue
        for var in environ.split(b"\0"):
            if var.startswith(b"ROS_DOMAIN_ID="):
                with contextlib.suppress(ValueError):
                    used.add(int(var[len(b"ROS_DOMAIN_ID="):]))
    return used


def next_domain_id() -> int:
    """A fresh ROS_DOMAIN_ID in 1..232: a per-test counter offset by the pid, skipping domains
    that processes on this machine use (e.g. another test session's nodes)."""
    used = _domains_in_use()
    for _ in range(_DOMAIN_SPAN):
        domain = 1 + (os.getpid() % 200 + next(_DOMAIN_COUNTER)) % _DOMAIN_SPAN
        if domain not in used:
            return domain
    raise RuntimeError("every ROS domain 1..232 is in use on this machine")


TOKEN_VAR = "HAZARD_GRAPH_TEST_TOKEN"
"""Environment variable marking the processes of one test session (and their children, which
inherit it), so cleanup and process scans never touch another session's processes."""
TOKEN = f"{os.getpid()}-{time.time_ns()}"


def ros_env(domain: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a process on ``domain``, discovering on localhost only."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    env[TOKEN_VAR] = TOKEN
    return env


def node_executable(node: str) -> Path:
    """``install/<pkg>/lib/<pkg>/<exe>`` of ``plant``, ``observer`` or ``guidance``."""
    from hazard_bringup.graph import find_executable

    pkg, exe = {**NODES, **OTHER_EXECUTABLES}[node]
    return find_executable(pkg, exe)


def hazard_executable() -> str:
    """The ``hazard`` command (on PATH once install/setup.bash is sourced)."""
    path = shutil.which("hazard")
    if path is None:
        raise RuntimeError("'hazard' is not on PATH: make build, then source install/setup.bash")
    return path


def wait_until(predicate: Callable[[], bool], timeout: float = TIMEOUT, what: str = "condition",
               interval: float = 0.02) -> None:
    """Poll ``predicate`` until it is true; AssertionError naming ``what`` at the deadline."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


# ---------------------------------------------------------------------------------------------
# Processes
# ---------------------------------------------------------------------------------------------


@dataclass
class NodeProcess:
    """One started process; stdout and stderr go to ``<log_dir>/<name>.out|.err``."""

    name: str
    popen: subprocess.Popen[bytes]
    out: Path
    err: Path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def stdout(self) -> str:
        return self.out.read_text(errors="replace") if self.out.exists() else ""

    def stderr(self) -> str:
        return self.err.read_text(errors="replace") if self.err.exists() else ""

    def output(self) -> str:
        """stdout and stderr together (ROS logs go to stderr)."""
        return self.stdout() + self.stderr()

    def running(self) -> bool:
        return self.popen.poll() is None

    def wait_for_output(self, text: str, timeout: float = TIMEOUT) -> None:
        """Wait until ``text`` appears in the output; fail early if the process exits."""
        def seen() -> bool:
            if text in self.output():
                return True
            if not self.running():
                raise AssertionError(f"{self.name} exited (code {self.popen.returncode}) before "
                                     f"printing {text!r}; output:\n{self.output()[-2000:]}")
            return False
        wait_until(seen, timeout, f"{self.name} to print {text!r}")

    def wait(self, timeout: float = TIMEOUT) -> int:
        """Wait for the exit; AssertionError (the process keeps running) at the deadline."""
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} (pid {self.pid}) still runs after {timeout:g} s; "
                                 f"output:\n{self.output()[-2000:]}") from None

    def interrupt(self) -> None:
        """SIGINT the process alone (as Ctrl-C would reach a single program)."""
        if self.running():
            with contextlib.suppress(ProcessLookupError):
                self.popen.send_signal(signal.SIGINT)

    def stop(self, grace: float = 5.0) -> int:
        """SIGINT the process group, wait ``grace`` s, then SIGKILL it; returns the exit code."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGKILL, 5.0)):
            if not self.running():
                break
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.popen.wait(wait)
        return self.popen.returncode


class Launcher:
    """Starts processes for one test and stops every one of them in :meth:`close`."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[NodeProcess] = []
        self.domains: set[int] = set()

    def start(self, name: str, cmd: Sequence[str], env: Mapping[str, str]) -> NodeProcess:
        """Start ``cmd``; its ROS domain (from ``env``) is swept of leftover hazard node
        processes in :meth:`close` (``hazard run`` starts nodes in their own sessions)."""
        if "ROS_DOMAIN_ID" in env:
            self.domains.add(int(env["ROS_DOMAIN_ID"]))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        n = sum(p.name == name for p in self.procs)
        stem = name if n == 0 else f"{name}.{n}"
        out, err = self.log_dir / f"{stem}.out", self.log_dir / f"{stem}.err"
        with open(out, "wb") as fo, open(err, "wb") as fe:
            popen = subprocess.Popen(list(cmd), stdout=fo, stderr=fe, stdin=subprocess.DEVNULL,
                                     env=dict(env), start_new_session=True)
        proc = NodeProcess(name, popen, out, err)
        self.procs.append(proc)
        return proc

    def node(self, node: str, domain: int, params: Sequence[str] = (),
             extra_args: Sequence[str] = ()) -> NodeProcess:
        """Start a node executable: ``<exe> [extra_args] --ros-args <params>``."""
        cmd = [str(node_executable(node)), *extra_args]
        if params:
            cmd += ["--ros-args", *params]
        return self.start(node, cmd, ros_env(domain))

    def graph(self, domain: int, common: Sequence[str] = (),
              plant: Sequence[str] = (), observer: Sequence[str] = (),
              guidance: Sequence[str] = ()) -> dict[str, NodeProcess]:
        """Start the three nodes with ``common`` parameters plus each node's own."""
        own = {"plant": plant, "observer": observer, "guidance": guidance}
        return {n: self.node(n, domain, [*common, *own[n]]) for n in NODES}

    def vehicle(self, domain: int, namespace: str, params: Sequence[str] = (),
                block_hazard: bool = False, name: str = "vehicle") -> NodeProcess:
        """Start the test-only foreign vehicle (tests/foreign_vehicle.py) in ``namespace``;
        ``block_hazard``: with every ``hazard*`` import refused (it must need none)."""
        return self.start(name, foreign_vehicle_command(namespace, params, block_hazard),
                          ros_env(domain))

    def close(self) -> None:
        for proc in self.procs:
            proc.stop()
        for domain in self.domains:  # nodes a killed `hazard run` could not stop
            for pid in find_processes("hazard_", domain):
                if pid != os.getpid():
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGKILL)


def p(name: str, value: Any) -> list[str]:
    """``["-p", "name:=value"]`` with ROS-friendly literals (floats keep a decimal point)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = repr(value)
    else:
        text = str(value)
    return ["-p", f"{name}:={text}"]


FOREIGN_VEHICLE = Path(__file__).resolve().with_name("foreign_vehicle.py")
"""The test-only vehicle stack that knows only standard messages (issue 10, point 8)."""
HAZARD_BLOCKED = """\
import importlib.abc, runpy, sys
class _NoHazard(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.startswith("hazard"):
            raise ImportError(f"import of {{name}} blocked: the foreign vehicle must not need it")
        return None
sys.meta_path.insert(0, _NoHazard())
sys.argv[0] = {path!r}
runpy.run_path({path!r}, run_name="__main__")
"""


def foreign_vehicle_command(namespace: str, params: Sequence[str] = (),
                            block_hazard: bool = False) -> list[str]:
    """The command line of the foreign vehicle in ``namespace`` with ``params`` (``p(...)``
    lists); ``block_hazard`` runs it with every ``hazard*`` import raising ImportError."""
    ros_args = ["--ros-args", "-r", f"__ns:={namespace}", *params]
    if block_hazard:
        return [sys.executable, "-c", HAZARD_BLOCKED.format(path=str(FOREIGN_VEHICLE)),
                *ros_args]
    return [sys.executable, str(FOREIGN_VEHICLE), *ros_args]


def find_processes(cmd_part: str, domain: int) -> list[int]:
    """Pids of this test session (see :data:`TOKEN_VAR`) whose command line contains
    ``cmd_part`` and whose environment has ``ROS_DOMAIN_ID=<domain>`` (read from /proc)."""
    want = f"ROS_DOMAIN_ID={domain}".encode()
    mine = f"{TOKEN_VAR}={TOKEN}".encode()
    pids: list[int] = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
            environ = (entry / "environ").read_bytes()
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if stat.rsplit(")", 1)[-1].split()[0] == "Z":
            continue  # a zombie is dead, only not yet reaped
        variables = environ.split(b"\0")
        if cmd_part.encode() in cmdline and want in variables and mine in variables:
            pids.append(int(entry.name))
    return pids


# ---------------------------------------------------------------------------------------------
# In-test ROS participant
# ---------------------------------------------------------------------------------------------


@dataclass
class Recorded:
    """Messages received on one topic, in arrival order, and the set of their header stamps
    (int ns), kept up to date in the callback so that waiting on it costs O(1) per message."""

    topic: str
    messages: list[Any] = field(default_factory=list)
    stamps: set[int] = field(default_factory=set)
    subscription: Any = None

    def __call__(self, msg: Any) -> None:
        self.messages.append(msg)
        header = getattr(msg, "header", None)
        if header is not None:
            self.stamps.add(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec)


class Probe:
    """A node on its own rclpy Context and domain that records and publishes for a test."""

    def __init__(self, domain: int, name: str = "graph_test_probe") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self._env_before = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.domain = domain
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.topics: dict[str, Recorded] = {}

    def record(self, topic: str, msg_type: type, qos: Any) -> Recorded:
        rec = Recorded(topic)
        self.topics[topic] = rec
        rec.subscription = self.node.create_subscription(msg_type, topic, rec, qos)
        return rec

    def wait_matched(self, topics: Iterable[str], procs: Iterable[NodeProcess] = (),
                     timeout: float = TIMEOUT) -> None:
        """Spin until every recorded topic in ``topics`` has a matched publisher, so a run
        longer than the writers' history (depth 100) is recorded from its first cycle."""
        subs = [self.topics[t].subscription for t in topics]
        self.spin_until(lambda: all(s.get_publisher_count() > 0 for s in subs), timeout,
                        f"publishers on {', '.join(topics)}", procs)

    def publisher(self, topic: str, msg_type: type, qos: Any) -> Any:
        return self.node.create_publisher(msg_type, topic, qos)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = TIMEOUT,
                   what: str = "condition", procs: Iterable[NodeProcess] = (),
                   status: Callable[[], str] | None = None) -> None:
        """Spin until ``predicate()``; fail at the deadline or as soon as a watched process
        exits, with ``status()`` (what was received) and the process output."""
        watched = list(procs)
        deadline = time.monotonic() + timeout
        while not predicate():
            for proc in watched:
                if not proc.running():
                    raise AssertionError(
                        f"{proc.name} exited (code {proc.popen.returncode}) while waiting for "
                        f"{what}; output:\n{proc.output()[-2000:]}")
            if time.monotonic() > deadline:
                detail = f"; {status()}" if status is not None else ""
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{detail}")
            self.executor.spin_once(timeout_sec=0.02)

    def stamp_summary(self) -> str:
        """Per recorded topic: message count and first/last stamp (for failure messages)."""
        parts = []
        for topic, rec in self.topics.items():
            st = sorted(rec.stamps)
            span = f"{st[0] / 1e9:g}..{st[-1] / 1e9:g} s" if st else "no stamps"
            parts.append(f"{topic}: {len(rec.messages)} msgs, {len(st)} stamps ({span})")
        return "received " + "; ".join(parts)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
        if self._env_before is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = self._env_before


def by_stamp(messages: Iterable[Any], decode: Callable[[Any], Any]) -> dict[int, Any]:
    """Decoded messages keyed by header stamp (int ns); the first message of a stamp wins."""
    from hazard_msgs_py.codecs import ns_from_stamp

    out: dict[int, Any] = {}
    for m in messages:
        out.setdefault(ns_from_stamp(m.header.stamp), decode(m))
    return out
