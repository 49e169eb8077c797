"""Who may publish what: each input topic's expected publisher, and a check of the live graph.

The graph is fixed by the scenario: the plant publishes ``/clock``, the field and every
sensor's measurement and odometry; the observer its estimate, error and L2 error; the guidance
every ``cmd_vel``; all three their own status on ``/diagnostics``
(:func:`graph_publishers`). A node (or ``hazard run``'s monitor) checks the publishers of each
of its inputs (:func:`inputs`) as ``get_publishers_info_by_topic`` reports them (node name,
namespace, GID): :func:`check_topic` returns a :class:`PeerProblem` for

* a publisher of a node that is not the topic's expected one (``foreign``), e.g. a test tool,
  a stray script or a forger on the same ROS domain; and
* a second publisher of an expected node (``second``): a leftover graph's plant is named
  ``plant`` too. Two endpoints are told apart by their GIDs.

The rule for replay: a node's input may instead come from the bag player (node
``player``, :data:`PLAYER`), but the topic still has at most as many publishers as expected
sources. So a player is the one legitimate source of a replayed topic, and a player beside a
live plant is a problem. This costs nothing in strength: a node name is not authenticated
(anyone may call a process ``plant``), so the check's force is the count, and the names sort
accidents (a wrong tool, a stale graph) from the graph itself. Only SROS2 (DDS security,
not built into the Fast DDS of these wheels) authenticates a publisher.

An endpoint whose node is not known (``_NODE_NAME_UNKNOWN_``: discovered before its node's
graph information, or in another Fast DDS partition, whose data cannot reach us) is not a
problem; it is counted (:attr:`PeerCheck.unidentified`) and checked again at the next poll.

Nothing here imports rclpy or needs ``rclpy.init()`` except :class:`PeerWatch`, the small
timer that polls a node's graph and reports through the node's
:class:`~hazard_msgs_py.runtime.RejectionReporter`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Final, Protocol

from hazard_msgs_py.names import Topics

__all__ = ["MODES", "PLAYER", "POLL_S", "Endpoint", "PeerCheck", "PeerProblem", "Rule",
           "check_topic", "graph_publishers", "inputs", "resolved"]

PLANT: Final = "plant"
OBSERVER: Final = "observer"
GUIDANCE: Final = "guidance"
MONITOR: Final = "monitor"
PLAYER: Final = "player"
"""The node name of ``hazard bag play`` (hazard_bag.player_node): a replay's source."""
ANY: Final = "*"
"""A source that is any one node in any namespace: an external vehicle's odometry (the plant's
``vehicles: external``), whatever its stack names its node. One publisher only: a second one
is ``second``."""
UNKNOWN_NODE: Final = "_NODE_NAME_UNKNOWN_"
"""What rmw reports for an endpoint whose node it does not know (yet)."""
POLL_S: Final = 0.5
"""How often (wall s) a node checks the publishers of its inputs: ~0.1 ms per topic."""
MODES: Final = ("fail", "warn", "off")
"""The ``peer_check`` setting: ``fail`` (exit 1 naming the publisher: ``hazard run``),
``warn`` (an error on /diagnostics and in the log, keep going), ``off`` (no check)."""


@dataclass(frozen=True, slots=True)
class Endpoint:
    """One publisher as the graph reports it: its node's name and namespace, and its GID
    (hex)."""

    node: str
    namespace: str
    gid: str

    @classmethod
    def from_info(cls, info: Any) -> Endpoint:
        """From an rclpy ``TopicEndpointInfo``."""
        return cls(str(info.node_name), str(info.node_namespace),
                   bytes(info.endpoint_gid).hex())

    @property
    def fqn(self) -> str:
        """``/namespace/name``."""
        return self.namespace.rstrip("/") + "/" + self.node

    @property
    def short_gid(self) -> str:
        """The GID's 16 significant bytes (the DDS GUID: participant prefix and entity id;
        rmw pads the rest with zeros), in hex."""
        return self.gid[:32]


@dataclass(frozen=True, slots=True)
class Rule:
    """Who may publish ``topic``: one publisher per name in ``sources``; a ``stand_in``
    (the bag player) may replace one of them."""

    topic: str
    sources: tuple[str, ...]
    stand_in: str | None = None
    shared: bool = False
    """A topic every graph on the domain publishes (``/diagnostics``, absolute by convention):
    publishers of nodes in other namespaces are other graphs' and are not checked."""


@dataclass(frozen=True, slots=True)
class PeerProblem:
    """An unexpected publisher on ``topic``: ``kind`` foreign or second."""

    topic: str
    kind: str
    endpoint: Endpoint
    others: tuple[Endpoint, ...] = ()
    """For ``second``: the publishers kept as the topic's sources (the first of each node)."""
    expected: tuple[str, ...] = ()

    @property
    def key(self) -> tuple[str, str, str]:
        """Identity of the problem (topic, kind, GID): reported once."""
        return self.topic, self.kind, self.endpoint.gid

    def __str__(self) -> str:
        ep = self.endpoint
        if self.kind == "foreign":
            want = " and ".join(f"'{n}'" for n in self.expected)
            return (f"{self.topic}: publisher of foreign node '{ep.fqn}' (gid {ep.short_gid});"
                    f" only {want} may publish it")
        same = [o for o in self.others if o.node == ep.node]
        if same:
            gids = ", ".join(o.short_gid for o in (*same, ep))
            return (f"{self.topic}: {1 + len(same)} publishers of node '{ep.fqn}' (gids "
                    f"{gids}): a second graph (a leftover run?) on this ROS domain")
        beside = ", ".join(f"'{o.fqn}'" for o in self.others)
        return (f"{self.topic}: publisher of '{ep.fqn}' (gid {ep.short_gid}) beside {beside}:"
                " one source only (a replay into a live graph?)")


def graph_publishers(sensors: Sequence[str], external: bool = False,
                     batch: bool = False) -> dict[str, tuple[str, ...]]:
    """Every topic of the graph with these sensors -> the node(s) that publish it;
    ``external``: the vehicles publish their own odometry (:data:`ANY`); ``batch``: the plant
    publishes ``plant/readings`` too."""
    out: dict[str, tuple[str, ...]] = {
        **({Topics.PLANT_READINGS: (PLANT,)} if batch else {}),
        Topics.CLOCK: (PLANT,), Topics.PLANT_FIELD: (PLANT,),
        Topics.OBSERVER_ESTIMATE: (OBSERVER,), Topics.OBSERVER_ERROR: (OBSERVER,),
        Topics.OBSERVER_L2_ERROR: (OBSERVER,), Topics.OBSERVER_VARIANCE: (OBSERVER,),
        Topics.DIAGNOSTICS: (PLANT, OBSERVER, GUIDANCE),
    }
    for s in sensors:
        out[Topics.measurement(s)] = (PLANT,)
        out[Topics.odom(s)] = (ANY,) if external else (PLANT,)
        out[Topics.cmd_vel(s)] = (GUIDANCE,)
    return out


def inputs(node: str, sensors: Sequence[str], sim_time: bool = True,
           external: bool = False, batch: bool = False) -> tuple[Rule, ...]:
    """The rules of ``node``'s input topics (``plant``, ``observer``, ``guidance``, or
    ``monitor``: every topic of the graph, without the player's stand-in).

    ``sim_time``: the node follows ``/clock`` (use_sim_time), so /clock is an input.
    ``external``: external vehicles (the plant's ``vehicles: external``): the plant's inputs
    are every ``<sensor>/odom`` instead of cmd_vel, and any one publisher may send each.
    ``batch``: the readings come on ``plant/readings`` (``intake`` batch; the monitor checks
    it too) instead of every ``<sensor>/measurement``.

    Raises:
        ValueError: an unknown ``node``.
    """
    pubs = graph_publishers(sensors, external, batch)
    if node == MONITOR:
        return tuple(Rule(t, src, shared=t == Topics.DIAGNOSTICS) for t, src in pubs.items())
    readings = [Topics.PLANT_READINGS] if batch else [*map(Topics.measurement, sensors)]
    if node == PLANT:
        topics = [(Topics.odom if external else Topics.cmd_vel)(s) for s in sensors]
    elif node == OBSERVER:
        topics = [*readings, Topics.PLANT_FIELD]
    elif node == GUIDANCE:
        topics = [*readings, Topics.OBSERVER_ERROR]
    else:
        raise ValueError(f"unknown node {node!r}: allowed {PLANT}, {OBSERVER}, {GUIDANCE}, "
                         f"{MONITOR}")
    if sim_time and node != PLANT:
        topics.append(Topics.CLOCK)
    return tuple(Rule(t, pubs[t], PLAYER if pubs[t] != (ANY,) else None) for t in topics)


def resolved(rules: Iterable[Rule], resolve: Callable[[str], str]) -> tuple[Rule, ...]:
    """The rules with each topic as the node resolves it (its namespace and remapping rules:
    ``Node.resolve_topic_name`` of :meth:`Topics.relative`), the name the graph lists."""
    return tuple(replace(r, topic=resolve(Topics.relative(r.topic))) for r in rules)


def check_topic(rule: Rule, endpoints: Iterable[Endpoint],
                namespace: str = "/") -> tuple[list[PeerProblem], int]:
    """The problems of one topic's publishers, and how many were unidentified.

    A publisher is expected when its node is one of ``rule.sources`` (or the stand-in) in
    ``namespace``; each expected node may have one publisher, and the topic at most
    ``len(rule.sources)`` of them (a stand-in takes a source's place). Any other publisher
    is ``foreign``; one beyond those counts is ``second``. A rule whose sources are
    ``(ANY,)`` takes any one publisher, of any node in any namespace (the lowest GID is kept);
    each further one is ``second``.
    """
    if rule.sources == (ANY,):
        known = sorted((e for e in endpoints if e.node != UNKNOWN_NODE), key=lambda e: e.gid)
        unknown = sum(1 for e in endpoints if e.node == UNKNOWN_NODE)
        return ([PeerProblem(rule.topic, "second", ep, tuple(known[:1]), rule.sources)
                 for ep in known[1:]], unknown)
    allowed = set(rule.sources) | ({rule.stand_in} if rule.stand_in else set())
    ns = namespace.rstrip("/") or "/"
    problems: list[PeerProblem] = []
    unidentified = 0
    seen: dict[str, list[Endpoint]] = {}
    for ep in sorted(endpoints, key=lambda e: e.gid):
        if ep.node == UNKNOWN_NODE:
            unidentified += 1
            continue
        if rule.shared and (ep.namespace.rstrip("/") or "/") != ns:
            continue  # another graph's status on the shared /diagnostics
        if ep.node not in allowed or (ep.namespace.rstrip("/") or "/") != ns:
            problems.append(PeerProblem(rule.topic, "foreign", ep, expected=rule.sources))
            continue
        seen.setdefault(ep.node, []).append(ep)
    kept: list[Endpoint] = []
    for name in sorted(seen, key=lambda n: n == rule.stand_in):  # the graph's own first
        for ep in seen[name]:
            if len(kept) < len(rule.sources) and all(k.node != name for k in kept):
                kept.append(ep)
            else:
                problems.append(PeerProblem(rule.topic, "second", ep, tuple(kept),
                                            rule.sources))
    return problems, unidentified


class PeerCheck:
    """The rules of one node and the problems seen so far (pure: the graph comes from the
    ``lookup`` function given to :meth:`poll`)."""

    def __init__(self, rules: Sequence[Rule], namespace: str = "/") -> None:
        self.rules = tuple(rules)
        self.namespace = namespace
        self.current: list[PeerProblem] = []
        """The problems of the latest poll."""
        self.reported: set[tuple[str, str, str]] = set()
        self.unidentified = 0
        """Unidentified publishers at the latest poll (see the module docstring)."""

    def poll(self, lookup: Callable[[str], Sequence[Endpoint]]) -> list[PeerProblem]:
        """Check every rule's topic with ``lookup(topic)`` (its publishers); returns the
        problems not reported before (each topic, kind and GID once)."""
        current: list[PeerProblem] = []
        unidentified = 0
        for rule in self.rules:
            problems, unknown = check_topic(rule, lookup(rule.topic), self.namespace)
            current += problems
            unidentified += unknown
        self.current, self.unidentified = current, unidentified
        new = [p for p in current if p.key not in self.reported]
        self.reported.update(p.key for p in new)
        return new

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(r.topic for r in self.rules)


class _Reporter(Protocol):
    def report_peers(self, problems: Sequence[str]) -> None: ...


class PeerWatch:
    """Polls a node's input publishers at start and every :data:`POLL_S` wall seconds (a
    steady timer: it runs before /clock starts, and costs no work per message).

    New problems are logged as errors and the current ones go into the node's status on
    /diagnostics (``reporter.report_peers``). With ``mode`` ``fail`` the first problem raises
    ``failure(line)`` out of the timer, so the node exits 1 naming it; ``off`` checks nothing.
    """

    def __init__(self, node: Any, rules: Sequence[Rule], mode: str, reporter: _Reporter,
                 failure: Callable[[str], Exception]) -> None:
        from rclpy.clock import Clock
        from rclpy.clock_type import ClockType

        if mode not in MODES:
            raise ValueError(f"peer_check {mode!r}: allowed {', '.join(MODES)}")
        self.mode = mode
        self.check = PeerCheck(resolved(rules, node.resolve_topic_name), node.get_namespace())
        self._node = node
        self._reporter = reporter
        self._failure = failure
        self._shown: tuple[str, ...] = ()
        self._timer = None
        if mode != "off":
            self._timer = node.create_timer(POLL_S, self.poll,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.poll()  # whoever is there already

    def _lookup(self, topic: str) -> list[Endpoint]:
        return [Endpoint.from_info(i) for i in self._node.get_publishers_info_by_topic(topic)]

    def poll(self) -> list[PeerProblem]:
        """Check now (also called by a node right before it starts); returns new problems.

        Raises:
            the ``failure`` exception in mode ``fail`` when there is a problem.
        """
        if self.mode == "off":
            return []
        new = self.check.poll(self._lookup)
        lines = tuple(str(p) for p in self.check.current)
        if lines != self._shown:
            self._shown = lines
            self._reporter.report_peers(lines)
        for p in new:
            self._node.get_logger().error(f"unexpected publisher: {p}")
        if self.mode == "fail" and self.check.current:
            raise self._failure(f"unexpected publisher: {self.check.current[0]} "
                                "(peer_check fail)")
        return new

