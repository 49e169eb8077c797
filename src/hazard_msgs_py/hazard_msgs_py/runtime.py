"""What every hazard node shares: parameters from the scenario, and the Jazzy ``main()``.

:func:`configure` reads the node's parameter overrides (``--params-file``, ``-p``), validates
them into a frozen Scenario and node settings (:mod:`hazard_msgs_py.params`), then declares
every parameter with its descriptor so ``ros2 param list/describe`` show the whole problem.
:func:`run` is the ros2/demos main: init, build, spin, KeyboardInterrupt and
ExternalShutdownException end it quietly, and the node is always destroyed (after its last
words, for a node that has some: the guidance's zero commands go out with the context still
up, so rclpy's own signal handlers are not installed for it). SIGTERM (what
``hazard run`` escalates to, and what a child of ``hazard run`` gets when it dies) is a clean
stop too: rclpy's handler shuts the context down, the spin ends with no further callback (so
nothing new is published), exit code 0; should that stop hang, the process is ended
:data:`TERM_GRACE_S` s later all the same (SIGALRM, whose default action terminates). A
configuration error ends the process with one line on stderr and exit code 2, never a
traceback.
:class:`RejectionReporter` is how a node drops a bad input message: counted per reason,
logged (throttled) and published as the node's own status on ``/diagnostics``.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.clock import Clock, ROSClock
from rclpy.clock_type import ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import ok, try_shutdown

from hazard_core.errors import HazardCoreError, ScenarioError
from hazard_core.scenario import Scenario
from hazard_msgs_py import qos
from hazard_msgs_py.exceptions import HazardMsgsError
from hazard_msgs_py.lifecycle import ManagedNode
from hazard_msgs_py.names import Topics, status_prefix
from hazard_msgs_py.node_status import RejectionCounter
from hazard_msgs_py.params import (
    EXECUTORS,
    ParameterError,
    executor_choice,
    node_parameters,
    resolve,
    spec_for,
)
from hazard_msgs_py.validate import Rejection

EXIT_CONFIG = 2
_BIG = sys.float_info.max


class ConfigError(HazardMsgsError):
    """The node cannot start with its parameters (one line, names the parameter)."""


class NodeFailedError(HazardMsgsError):
    """The node cannot go on (e.g. a peer it waits for stays away): one line, exit code 1."""


EXIT_FAILURE = 1


def _descriptor(name: str, node_kind: str, value: Any) -> ParameterDescriptor:
    spec = spec_for(name, node_kind)
    desc = ParameterDescriptor(name=name)
    if spec is None:
        return desc
    desc.description = spec.description + (f" [{spec.units}]" if spec.units else "")
    desc.read_only = spec.read_only
    if isinstance(value, bool):
        desc.type = ParameterType.PARAMETER_BOOL
    elif isinstance(value, int):
        desc.type = ParameterType.PARAMETER_INTEGER
        if spec.lo is not None and spec.hi is not None and math.isfinite(spec.hi):
            desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                               step=1)]
    elif isinstance(value, float):
        desc.type = ParameterType.PARAMETER_DOUBLE
        if spec.lo is not None:
            hi = spec.hi if spec.hi is not None and math.isfinite(spec.hi) else _BIG
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                            to_value=float(hi), step=0.0)]
    elif isinstance(value, str):
        desc.type = ParameterType.PARAMETER_STRING
    elif isinstance(value, list) and all(isinstance(v, float) for v in value):
        desc.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    return desc


def configure(node: Node, kind: str) -> tuple[Scenario, dict[str, Any]]:
    """Validate the node's overrides, declare all its parameters; return (scenario, settings).

    Raises ConfigError with one line naming the parameter, its value and what is allowed.
    """
    # rclpy keeps the parsed --params-file / -p values of this node in _parameter_overrides
    # (stable since Dashing); we validate them as a whole before declaring anything.
    overrides = {name: p.value for name, p in node._parameter_overrides.items()}
    try:
        scenario, settings = resolve(kind, overrides)
    except (ParameterError, HazardCoreError) as exc:
        raise ConfigError(str(exc)) from None
    base = str(overrides.get("scenario", "paper"))
    for name, value in node_parameters(kind, scenario, settings, base).items():
        v = [float(x) for x in value] if isinstance(value, list) else value
        if node.has_parameter(name):  # configured before (a lifecycle cleanup, configure)
            continue
        try:
            node.declare_parameter(name, v, _descriptor(name, kind, v), ignore_override=True)
        except Exception as exc:  # rclpy raises several types for type/range problems
            raise ConfigError(f"parameter '{name}' = {value!r}: {exc}") from None
    return scenario, settings


def quiet_pub() -> PublisherEventCallbacks:
    """Event callbacks for a hot-path publisher: none. rclpy's default QoS-event handlers (two
    per entity) are re-added to the wait set on every executor wake; on the lockstep topics,
    whose QoS all come from :mod:`hazard_msgs_py.qos`, they cost more than they tell."""
    return PublisherEventCallbacks(use_default_callbacks=False)


def quiet_sub() -> SubscriptionEventCallbacks:
    """Event callbacks for a hot-path subscription: none (see :func:`quiet_pub`)."""
    return SubscriptionEventCallbacks(use_default_callbacks=False)


def sim_now_ns(node: Node) -> int:
    """The node's sim time (int ns) when it runs on ``/clock`` (use_sim_time), else 0."""
    clock = node.get_clock()
    if not (isinstance(clock, ROSClock) and clock.ros_time_is_active):
        return 0
    now: int = clock.now().nanoseconds
    return now


class RejectionReporter:
    """Drops a node's bad input messages: counts them per reason, logs a throttled warning
    naming the topic and the reason, and publishes the counts on ``/diagnostics``
    (:func:`hazard_msgs_py.node_status.encode_node_status`, stamped ``stamp_ns()``).

    The status goes out when the counts change: at once for the first change, then at most
    once per ``period_s`` of wall time (a steady timer, so it also runs before /clock starts
    and costs nothing while idle); nothing is published while nothing was rejected.
    """

    def __init__(self, node: Node, name: str, stamp_ns: Callable[[], int],
                 publisher: Publisher | None = None, period_s: float = 0.5) -> None:
        self.counter = RejectionCounter(status_prefix(node.get_namespace()) + name)
        self._node = node
        self._stamp_ns = stamp_ns
        self._pub = publisher if publisher is not None else node.create_publisher(
            DiagnosticArray, Topics.DIAGNOSTICS, qos.DIAGNOSTICS, event_callbacks=quiet_pub())
        self._timer = node.create_timer(period_s, self._flush,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME),
                                        autostart=False)

    def reject(self, topic: str, rejection: Rejection) -> None:
        """Count and report one rejected message on ``topic``."""
        line = self.counter.add(topic, rejection)
        if line is not None:
            self._node.get_logger().warning(line)  # type: ignore[no-untyped-call]
        if self._timer.is_canceled():  # type: ignore[no-untyped-call]
            self._publish()
            self._timer.reset()  # type: ignore[no-untyped-call]

    def report_gaps(self, lines: Sequence[str]) -> None:
        """Publish the node's inputs now in a gap (stamped intake) at once."""
        self.counter.set_gaps(lines)
        self._publish()

    def report_peers(self, lines: Sequence[str]) -> None:
        """Publish the node's current unexpected publishers (hazard_msgs_py.peers) at once."""
        self.counter.set_peers(lines)
        self._publish()

    def _publish(self) -> None:
        self._pub.publish(self.counter.status(max(self._stamp_ns(), 0)))

    def _flush(self) -> None:
        if self.counter.changed:
            self._publish()
        else:
            self._timer.cancel()  # type: ignore[no-untyped-call]


class WaitNotice:
    """Says what a node waits for instead of waiting silently: every ``period_s`` of wall time
    without a completed stamp, one log line naming the topics the oldest pending stamp of
    ``sync`` still lacks (``topics``: sync key -> topic as the node resolved it) and how long
    nothing was completed. Quiet while stamps complete; costs one steady timer."""

    def __init__(self, node: Node, who: str, sync: Any, topics: dict[str, str],
                 period_s: float = 5.0) -> None:
        self._node, self._who, self._sync, self._topics = node, who, sync, topics
        self._period = period_s
        self._last = sync.last_done
        self._waited = 0.0
        self._timer = node.create_timer(period_s, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _tick(self) -> None:
        if self._sync.last_done != self._last:
            self._last, self._waited = self._sync.last_done, 0.0
            return
        self._waited += self._period
        missing = [self._topics.get(k, k) for k in self._sync.missing()]
        at = ("no stamp completed yet" if self._last is None
              else f"last completed t = {self._last / 1e9:g} s")
        self._node.get_logger().warning(  # type: ignore[no-untyped-call]
            f"{self._who}: waiting {self._waited:g} s for {', '.join(missing)} ({at})")


def params_file_problem(path: str) -> str | None:
    """Why a --params-file cannot be used (one line), or None if it reads as a YAML mapping."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        return exc.strerror or str(exc)
    except UnicodeDecodeError as exc:
        return "not UTF-8 text: " + " ".join(str(exc).split())
    except yaml.YAMLError as exc:
        return "invalid YAML: " + " ".join(str(exc).split())
    except RecursionError:
        return "invalid YAML: nested too deeply"
    if not isinstance(data, dict):
        return "not a mapping of node name -> ros__parameters"
    return None


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


@contextlib.contextmanager
def _stderr_captured() -> Iterator[Callable[[], str]]:
    """Send file descriptor 2 (C libraries' stderr too) to a temporary file; yields a function
    that returns what was written so far."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)

        def written() -> str:
            tmp.seek(0)
            return tmp.read().decode(errors="replace")

        try:
            yield written
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)


_interrupted = threading.Event()


def _on_sigint(signum: int, frame: object) -> None:
    """Python's SIGINT handler, remembering that a stop was asked for."""
    _interrupted.set()
    raise KeyboardInterrupt


TERM_GRACE_S = 2.0
"""Seconds a node has, after SIGTERM, to stop cleanly before the kernel ends it."""


def _on_sigterm(signum: int, frame: object) -> None:
    """Python's side of SIGTERM (rclpy's own handler, chained before it, has already shut the
    context down, which ends the spin): remember the stop and arm a kernel timer whose
    SIGALRM ends the process in :data:`TERM_GRACE_S` s if the clean stop hangs. The timer
    is armed here, early, because the spin is where a node spends its time."""
    _interrupted.set()
    signal.setitimer(signal.ITIMER_REAL, TERM_GRACE_S)
    if _own_signals[0]:  # no rclpy handler shuts the context down: end the spin ourselves
        raise KeyboardInterrupt


_own_signals = [False]
"""Set by :func:`run` for a node with last words: rclpy's signal handlers are not installed
(they shut the context down at once, in their own thread, so nothing more could be sent), and
SIGINT and SIGTERM both end the spin with KeyboardInterrupt, the context still up."""

WAKE_PERIOD_S = 0.05
"""With rclpy's signal handlers off, a steady timer this often brings the executor back to
Python, where a pending SIGINT/SIGTERM handler runs (a signal does not end rcl_wait)."""

LAST_WORDS_S = 0.5
"""At most this long (wall s) for a node's last words to be acknowledged by its readers."""


def _say_last_words(node: Node) -> None:
    """Call ``node.last_words()`` (the context is still up); a second stop signal or an error
    there cuts it short without a traceback."""
    words = getattr(node, "last_words", None)
    if words is None or (isinstance(node, ManagedNode) and not node.active):
        return  # not configured, or deactivated (its zero went out then)
    try:
        words()
    except KeyboardInterrupt:
        pass
    except Exception as exc:
        node.get_logger().error(f"last words failed: {exc}")  # type: ignore[no-untyped-call]


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold SIGINT back for the block; a SIGINT that came meanwhile is delivered at its end."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def executor_kind(nodes: Sequence[Node]) -> str:
    """The executor the nodes of one process ask for by their parameter ``executor``
    (:data:`hazard_msgs_py.params.EXECUTORS`; default single), read from their overrides
    before any is configured. Raises ConfigError for a bad value or nodes that disagree."""
    kinds: dict[str, str] = {}
    for node in nodes:
        overrides = {n: p.value for n, p in node._parameter_overrides.items()}
        try:
            kinds[node.get_name()] = executor_choice(overrides)
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None
    if len(set(kinds.values())) > 1:
        raise ConfigError("parameter 'executor' differs between the nodes of one process ("
                          + ", ".join(f"{n}: {k!r}" for n, k in kinds.items())
                          + "): allowed one of " + ", ".join(EXECUTORS) + " for all")
    return next(iter(kinds.values()), "single")


def make_executor(kind: str) -> Executor:
    """A new executor of ``kind`` (single or events) on the default context."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


SPIN_SLICE_S = 1.0
"""The events executor spins in slices this long (wall s): see :func:`spin`."""


def spin(executor: Executor) -> None:
    """``executor.spin()``, for the events executor in bounded slices.

    rclpy 7.1.5's (the ros-jazzy-rclpy 7.1.6 wheel) ``EventsExecutor.spin()`` (and
    ``spin_once()`` without a timeout) never
    runs a callback: ``EventsQueue::Run()`` is ``RunUntil(steady_clock::time_point::max())``
    (rclpy/src/rclpy/events_executor/events_queue.cpp), and the ``condition_variable::
    wait_until`` on that deadline does not block in the PyPI wheel (most likely its
    libstdc++ waits on the system clock, ``max - now`` overflows there, and as the steady
    clock is still before ``max`` it reports no timeout; a local g++ build of the same wait
    blocks): ``RunUntil`` spins at 100 % CPU, and no timer,
    message, service request or shutdown wake is ever run (measured: an idle node takes
    2.0 s CPU in 2 s, a 50 ms timer fires 0 times, try_shutdown blocks; so the plant never
    answered configure). With a finite deadline the queue waits properly, so this runs
    ``spin_until_future_complete`` on a future that never completes, one slice at a time
    (a new future each time: a done callback is added to it per call). Raises
    ExternalShutdownException once the context is shut down, as ``spin()`` does."""
    if isinstance(executor, SingleThreadedExecutor):
        executor.spin()
        return
    while True:  # the events executor raises ExternalShutdownException when shut down
        executor.spin_until_future_complete(Future(),  # type: ignore[no-untyped-call]
                                            timeout_sec=SPIN_SLICE_S)


def run(factory: Callable[[], Node | list[Node]], name: str,
        args: Sequence[str] | None = None, last_words: bool = False) -> int:
    """Jazzy main(): returns the process exit code (0, or 2 on a configuration error).

    ``factory`` makes the node, or a list of nodes composed in this process on one executor
    (``hazard run --composed``); a node's parameters then come as ``-p <node>:<name>:=v``.

    ``last_words``: the node has a ``last_words()`` method that publishes what must go out
    before it goes (the guidance's zero commands); on SIGINT, SIGTERM or a failure it is
    called while the context is still up, then the node is destroyed. rclpy's own signal
    handlers are then not installed (:data:`_own_signals`), and a steady timer
    (:data:`WAKE_PERIOD_S`) lets a stop signal end the spin within that period.

    The executor is the nodes' parameter ``executor`` (:func:`executor_kind`, :func:`spin`)."""
    argv = list(args) if args is not None else sys.argv
    for flag, path in itertools.pairwise(argv):
        if flag == "--params-file":  # rcl would print its own multi-line error first
            problem = params_file_problem(path)
            if problem:
                print(f"{name}: error: cannot read params file '{path}': {problem}",
                      file=sys.stderr)
                return EXIT_CONFIG
    _interrupted.clear()
    _own_signals[0] = False  # until the spin's try: a stop before it returns 0 below
    parent = os.getppid()
    signal.signal(signal.SIGINT, _on_sigint)  # rclpy.init chains its own handler to this one
    signal.signal(signal.SIGTERM, _on_sigterm)  # ... and to this one
    failure: Exception | None = None
    with _stderr_captured() as rcl_output:  # rcl logs its own "[ERROR] ..." line first
        try:
            rclpy.init(args=list(args) if args is not None else None,
                       signal_handler_options=SignalHandlerOptions.NO if last_words else None)
        except Exception as exc:  # a bad -p rule or a malformed --params-file fails here
            failure = exc
        said = rcl_output()
    if failure is not None:
        print(f"{name}: error: cannot start: {_first_line(failure)}", file=sys.stderr)
        return EXIT_CONFIG
    sys.stderr.write(said)  # nothing went wrong: pass on whatever rcl said
    if _interrupted.is_set():  # stopped before rclpy's handlers were in place
        try_shutdown()
        return 0
    nodes: list[Node] = []
    code = 0
    try:
        _own_signals[0] = last_words
        if _interrupted.is_set():  # a SIGTERM just before: it did not raise
            raise KeyboardInterrupt
        try:
            made = factory()  # one node, or several composed in this process
            nodes.extend(made if isinstance(made, list) else [made])
            kind = executor_kind(nodes)
            # A SIGINT inside Executor.__init__ leaves a half-built executor whose __del__
            # prints a traceback; build it with SIGINT held back (delivered right after).
            with _sigint_deferred():
                executor = make_executor(kind)
            for node in nodes:
                if isinstance(node, ManagedNode):
                    node.start()  # autostart: configure (exit 2 on a bad parameter), activate
        except ParameterException as exc:  # rclpy's own checks (use_sim_time:=5, ...)
            raise ConfigError(_first_line(exc)) from None
        for node in nodes:
            executor.add_node(node)
        if last_words:
            nodes[0].create_timer(WAKE_PERIOD_S, lambda: None,
                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
        spin(executor)
    except (ConfigError, ScenarioError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except (NodeFailedError, HazardCoreError) as exc:
        # HazardCoreError here is a run-time failure of the model (a non-finite state, a
        # covariance that lost definiteness), each naming its step: one line, exit 1
        print(f"{name}: error: {exc}", file=sys.stderr)
        code = EXIT_FAILURE
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if ok() and not _interrupted.is_set():
            raise
        # SIGINT shut the context down while the executor was between its checks (an rclpy
        # race that raises from the wait), or its KeyboardInterrupt landed inside rclpy's C++
        # message conversion and came out as a RuntimeError ("Unable to convert call argument
        # '0'"): either way a clean stop, not a failure.
    finally:
        for node in nodes:
            if last_words and ok():
                _say_last_words(node)
            node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    if _interrupted.is_set() and os.getppid() != parent:
        # An orphan stopped by its parent's death (PR_SET_PDEATHSIG): node and context are
        # shut down; skip the interpreter's teardown (0.3-0.9 s here, mostly Fast DDS
        # freeing its participant) so that it is gone at once.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
