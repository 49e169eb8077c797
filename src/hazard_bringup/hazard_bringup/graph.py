"""Start, watch and stop the three node processes of one run.

:class:`NodeGraph` finds each node's executable where ``ros2 run`` looks (``lib/<pkg>/<exe>``
under the colcon/ament prefixes), starts it as its own process group on the given ROS domain,
and reports the first one that exits while the run is supposed to be going. :meth:`stop`
forwards SIGINT, waits, then escalates to SIGTERM and SIGKILL, so nothing is left behind.

Nor may a child outlive ``hazard run`` when that is killed outright (SIGKILL, the OOM killer)
and no ``finally`` runs: each child asks the kernel, before it execs, for SIGTERM when its
parent dies (``prctl(PR_SET_PDEATHSIG)``, :func:`die_with_parent`). The nodes
and the recorder stop cleanly on SIGTERM (the recorder finalizes its bag). The signal comes
when the parent *thread* that forked the child ends, so :meth:`NodeGraph.start` must be called
from a thread that lives as long as the run (``hazard run`` calls it from its main thread).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

NODES: tuple[tuple[str, str, str], ...] = (
    ("plant", "hazard_plant", "plant"),
    ("observer", "hazard_observer", "observer"),
    ("guidance", "hazard_guidance", "guidance"),
)
RECORDER: tuple[str, str, str] = ("recorder", "hazard_bag", "recorder")


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
PARENT_DEATH_SIGNAL = signal.SIGTERM
"""What a child gets when ``hazard run`` dies: the nodes' and the recorder's clean stop."""


class GraphError(RuntimeError):
    """A node could not be found or started, or died during the run."""


def die_with_parent(sig: int = PARENT_DEATH_SIGNAL) -> Callable[[], None]:
    """A ``preexec_fn`` for :class:`subprocess.Popen`: in the child, between fork and exec, ask
    for ``sig`` when the parent dies (Linux ``PR_SET_PDEATHSIG``, kept across exec), then
    close the race where the parent died before that request: a child that has already been
    re-parented kills itself (SIGKILL: it has not exec'd yet, there is nothing to clean up, and
    the parent's Python signal handlers are still installed in it).

    libc's ``prctl`` is looked up here, in the parent, so the child only calls it (no dlopen
    after fork in a process that has other threads)."""
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    prctl.argtypes = (ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong,
                      ctypes.c_ulong)
    prctl.restype = ctypes.c_int
    parent = os.getpid()

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)

    return preexec


def find_executable(package: str, executable: str) -> Path:
    """``lib/<package>/<executable>`` under COLCON_PREFIX_PATH / AMENT_PREFIX_PATH entries."""
    prefixes: list[Path] = []
    for var in ("COLCON_PREFIX_PATH", "AMENT_PREFIX_PATH"):
        prefixes += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    here = Path(__file__).resolve()
    for parent in here.parents:  # an isolated colcon install next to this package
        if (parent / package / "lib" / package).is_dir():
            prefixes.append(parent)
    for prefix in prefixes:
        for cand in (prefix / package / "lib" / package / executable,
                     prefix / "lib" / package / executable,
                     prefix / package / "bin" / executable):  # hazard_bringup's own tools
            if cand.is_file() and os.access(cand, os.X_OK):
                return cand
    raise GraphError(f"cannot find executable '{executable}' of package '{package}': build the "
                     "workspace (colcon build) and source install/setup.bash")


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass
class NodeProcess:
    name: str
    popen: subprocess.Popen[bytes]
    log: Path


class NodeGraph:
    """The plant, observer and guidance processes of one run (and a recorder, if asked)."""

    def __init__(self, params: Mapping[str, Sequence[str]], env: Mapping[str, str],
                 log_dir: Path, nodes: Sequence[tuple[str, str, str]] = NODES) -> None:
        """``nodes``: (name, package, executable) of each process, started in this order."""
        self.nodes = tuple(nodes)
        self.params = params
        self.env = dict(env)
        self.log_dir = log_dir
        self.procs: list[NodeProcess] = []
        self.started_at = 0.0

    def start(self) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.started_at = time.monotonic()
        paths = [(name, find_executable(pkg, exe)) for name, pkg, exe in self.nodes]
        preexec = die_with_parent()
        for name, path in paths:
            log = self.log_dir / f"{name}.log"
            cmd = [str(path), "--ros-args", *self.params.get(name, ())]
            with open(log, "wb") as fh:
                popen = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=self.env,
                                         stdin=subprocess.DEVNULL, start_new_session=True,
                                         preexec_fn=preexec)
            self.procs.append(NodeProcess(name, popen, log))

    def failed(self) -> NodeProcess | None:
        """The first node that has exited (any code: they are meant to run until stopped)."""
        for p in self.procs:
            if p.popen.poll() is not None:
                return p
        return None

    def pids(self) -> dict[str, int]:
        return {p.name: p.popen.pid for p in self.procs}

    def stop(self, timeout: float = 10.0, only: Sequence[str] | None = None) -> dict[str, int]:
        """SIGINT every node (or those named in ``only``), wait up to ``timeout`` s, then
        SIGTERM, then SIGKILL. A node stops in well under a second on an idle machine; on a
        loaded one Fast DDS's teardown alone has taken several seconds."""
        procs = [p for p in self.procs if only is None or p.name in only]
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 2.0)):
            alive = [p for p in procs if p.popen.poll() is None]
            if not alive:
                break
            for p in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.popen.pid, sig)
            deadline = time.monotonic() + wait
            for p in alive:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.popen.wait(max(0.0, deadline - time.monotonic()))
        return {p.name: p.popen.returncode for p in self.procs}

    def tail(self, name: str, lines: int = 5) -> str:
        for p in self.procs:
            if p.name == name and p.log.exists():
                return "\n".join(p.log.read_text(errors="replace").splitlines()[-lines:])
        return ""
