"""QoS profiles as rosbag2 (Jazzy, metadata version 9) writes them, and back.

A profile is a plain dict ``{history, depth, reliability, durability, deadline, lifespan,
liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions}``; policies are the
rmw strings (``keep_last``, ``reliable``, ``transient_local``, ``automatic``...), durations
``{sec, nsec}``. The MCAP channel metadata ``offered_qos_profiles`` holds the YAML of a list
of them; ``metadata.yaml`` holds the list itself.
"""

from __future__ import annotations

from typing import Any

import yaml
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

__all__ = ["from_yaml", "offer_for_playback", "profile_dict", "to_yaml"]

_INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE as rosbag2 writes it
_POLICIES: dict[str, Any] = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}


def _duration(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def profile_dict(qos: QoSProfile) -> dict[str, Any]:
    """A profile dict of an rclpy QoSProfile (e.g. a publisher's, from endpoint info)."""
    out: dict[str, Any] = {}
    for key in ("history", "depth", "reliability", "durability", "deadline", "lifespan",
                "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"):
        value = getattr(qos, key)
        if key in _POLICIES:
            out[key] = value.name.lower() if value.name != "UNKNOWN" else "unknown"
        elif isinstance(value, Duration):
            ns = value.nanoseconds
            out[key] = _duration(_INFINITE_NS if ns < 0 or ns > _INFINITE_NS else ns)
        elif key == "depth":
            out[key] = int(value)
        else:
            out[key] = bool(value)
    return out


def to_yaml(profiles: list[dict[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string."""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False) if profiles \
        else ""


def from_yaml(text: str) -> list[dict[str, Any]]:
    """Profiles from channel metadata (versions <= 8 used integers; both are accepted)."""
    if not text.strip():
        return []
    data = yaml.safe_load(text)
    return [p for p in data if isinstance(p, dict)] if isinstance(data, list) else []


def _policy(kind: str, value: Any, default: Any) -> Any:
    enum = _POLICIES[kind]
    try:
        if isinstance(value, int):
            return enum(value)
        return enum[str(value).upper()]
    except (KeyError, ValueError):
        return default


def offer_for_playback(profiles: list[dict[str, Any]], depth: int) -> QoSProfile:
    """The QoS a player offers for a topic: the recorded reliability and durability when all
    recorded publishers agree (else rosbag2's default, reliable and volatile), KEEP_LAST
    ``depth``, so late subscribers of a TRANSIENT_LOCAL topic get the played history."""
    rel = {_policy("reliability", p.get("reliability"), None) for p in profiles}
    dur = {_policy("durability", p.get("durability"), None) for p in profiles}
    reliability = rel.pop() if len(rel) == 1 and None not in rel else ReliabilityPolicy.RELIABLE
    durability = dur.pop() if len(dur) == 1 and None not in dur else DurabilityPolicy.VOLATILE
    if reliability not in (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT):
        reliability = ReliabilityPolicy.RELIABLE
    if durability not in (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL):
        durability = DurabilityPolicy.VOLATILE
    profile: QoSProfile = QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
        durability=durability)
    return profile
