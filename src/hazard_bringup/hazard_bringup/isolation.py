"""How ``hazard run`` keeps a run apart from other ROS graphs on the same machine.

Two layers, both cheap and both local:

* **Domain check.** A participant of Fast DDS on ROS domain D binds UDP ports in the RTPS range
  of D (RTPS 2.2, section 9.6.1.1, with the default PB = 7400, DG = 250, PG = 2):
  ``7400 + 250 D`` (+0 discovery multicast, +1 user multicast) and, for participant id p,
  ``7400 + 250 D + 10 + 2 p`` (discovery unicast) and ``... + 11 + 2 p`` (user unicast).
  :func:`domain_ports_in_use` reads the bound ports from ``/proc/net/udp`` and
  ``/proc/net/udp6`` (about 0.1 ms), so a randomly chosen domain that already has participants
  on this machine is skipped (:func:`pick_free_domain`). It sees every process of this network
  namespace, of any user; it does not see participants on other machines (with
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``), in other network namespaces, or using only Fast
  DDS's shared-memory transport (a custom profile); an unrelated socket that happens to sit in
  the range only makes a free domain look busy, which costs nothing but another pick.
* **Partition.** Every data writer and reader of a run is put in one DDS partition of its own
  (:func:`new_partition`, a random name), through the default ``data_writer`` / ``data_reader``
  profiles of the Fast DDS XML file that :func:`write_profile` writes and that every process of
  the run loads (``FASTRTPS_DEFAULT_PROFILES_FILE``). Endpoints in different partitions never
  match: a stray graph on the same domain (a killed run's nodes, a second run that picked the
  same domain at the same moment) cannot deliver a message to this run, nor receive one, and its
  nodes are not listed by ``get_node_names`` (ROS's ``ros_discovery_info`` topic is partitioned
  too). ``get_publishers_info_by_topic`` still lists the stray endpoints (endpoint discovery is
  not partitioned), as ``_NODE_NAME_UNKNOWN_``. A partition is no authentication: any process
  that uses the same name, or the wildcard ``*``, matches (only SROS2 authenticates).
"""

from __future__ import annotations

import random
import re
import uuid
from collections.abc import Iterable, Sequence
from importlib import resources
from pathlib import Path
from xml.sax.saxutils import escape

PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN = 7400, 250, 2
UNICAST_OFFSET = 10  # discovery unicast of participant 0 (d1); user unicast is d3 = d1 + 1
UDP_TABLES = ("/proc/net/udp", "/proc/net/udp6")
RANDOM_DOMAINS = (100, 230)
"""Inclusive range of the domains :func:`pick_free_domain` chooses from."""
PARTITION_PATTERN = re.compile(r"[A-Za-z0-9_.-]{1,100}")
"""Allowed partition names: no DDS wildcards (``*``, ``?``, ``[``), which would match others."""
PROFILE_TEMPLATE = "fastdds_discovery.xml"


class IsolationError(RuntimeError):
    """No free domain could be found, or a partition name is not allowed."""


def domain_port_range(domain: int) -> range:
    """The UDP ports (a ``range``) that RTPS assigns to ROS domain ``domain`` (0..232)."""
    lo = PORT_BASE + DOMAIN_GAIN * domain
    return range(lo, min(lo + DOMAIN_GAIN, 65536))


def bound_udp_ports(tables: Iterable[str] = UDP_TABLES) -> set[int]:
    """Local UDP ports with a socket bound, from the kernel's tables (``/proc/net/udp*``);
    a table that cannot be read is skipped."""
    ports: set[int] = set()
    for table in tables:
        try:
            with open(table, encoding="ascii", errors="replace") as fh:
                lines = fh.readlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ":" in fields[1]:
                try:
                    ports.add(int(fields[1].rsplit(":", 1)[1], 16))
                except ValueError:
                    continue
    return ports


def domain_ports_in_use(domain: int, bound: set[int] | None = None) -> list[int]:
    """The bound UDP ports in ``domain``'s RTPS range, sorted (empty: no participant seen)."""
    ports = bound_udp_ports() if bound is None else bound
    return sorted(p for p in domain_port_range(domain) if p in ports)


def participant_ids(domain: int, ports: Sequence[int]) -> list[int]:
    """RTPS participant ids of ``domain`` whose discovery or user unicast port is among
    ``ports`` (ports of other domains are ignored)."""
    base = PORT_BASE + DOMAIN_GAIN * domain + UNICAST_OFFSET
    span = domain_port_range(domain)
    return sorted({(p - base) // PARTICIPANT_GAIN for p in ports if p >= base and p in span})


def describe_domain_use(domain: int, ports: Sequence[int]) -> str:
    """One phrase: how many participants the bound ``ports`` of ``domain`` suggest, and which
    ports, e.g. ``"2 participant(s) (UDP ports 17910, 17911, 17912, 17913)"``."""
    ids = participant_ids(domain, ports)
    shown = ", ".join(str(p) for p in ports[:8]) + (", ..." if len(ports) > 8 else "")
    who = f"{len(ids)} participant(s)" if ids else "a multicast listener"
    return f"{who} (UDP ports {shown})"


def pick_free_domain(rng: random.Random | None = None, lo: int = RANDOM_DOMAINS[0],
                     hi: int = RANDOM_DOMAINS[1], tries: int = 64,
                     bound: set[int] | None = None) -> int:
    """A random domain in ``lo..hi`` with no bound port in its RTPS range on this machine
    (``bound``: the bound UDP ports, read from the kernel when None).

    Raises IsolationError after ``tries`` busy picks (every domain in use, or the range full of
    other sockets)."""
    pick = rng or random.SystemRandom()
    bound = bound_udp_ports() if bound is None else bound
    candidates = list(range(lo, hi + 1))
    pick.shuffle(candidates)
    for domain in candidates[:tries]:
        if not domain_ports_in_use(domain, bound):
            return domain
    raise IsolationError(f"no free ROS domain in {lo}..{hi}: {tries} random picks all have "
                         "participants on this machine; give one with --domain-id")


def new_partition() -> str:
    """A partition name of one run: ``hazard_run_`` and 16 random hex digits."""
    return f"hazard_run_{uuid.uuid4().hex[:16]}"


def partition_problem(name: str) -> str | None:
    """Why ``name`` cannot be a run's partition, or None."""
    if PARTITION_PATTERN.fullmatch(name) is None:
        return "allowed 1-100 characters of A-Z a-z 0-9 _ . - (no wildcards), or none"
    return None


def profile_xml(partition: str | None) -> str:
    """The run's Fast DDS XML profiles: the packaged participant profile (fast discovery
    announcements) and, with ``partition``, default data writer and reader profiles that put
    every endpoint in it."""
    text = (resources.files("hazard_bringup") / PROFILE_TEMPLATE).read_text(encoding="utf-8")
    if partition is None:
        return text
    if partition_problem(partition) is not None:
        raise IsolationError(f"partition {partition!r}: {partition_problem(partition)}")
    qos = (f"    <qos><partition><names><name>{escape(partition)}</name></names></partition>"
           "</qos>\n")
    endpoints = (
        "  <!-- hazard run: every endpoint of this run in its own partition -->\n"
        f'  <data_writer profile_name="hazard_run_writer" is_default_profile="true">\n{qos}'
        "  </data_writer>\n"
        f'  <data_reader profile_name="hazard_run_reader" is_default_profile="true">\n{qos}'
        "  </data_reader>\n")
    head, sep, tail = text.rpartition("</profiles>")
    if not sep:
        raise IsolationError(f"{PROFILE_TEMPLATE}: no </profiles> element")
    return head + endpoints + sep + tail


def write_profile(path: Path, partition: str | None) -> Path:
    """Write :func:`profile_xml` to ``path``; returns ``path``."""
    path.write_text(profile_xml(partition), encoding="utf-8")
    return path
