"""A node never waits silently (issue 10, point 3): missing inputs are named every few seconds.

The rule is :meth:`StampSync.missing` (the keys the oldest pending stamp lacks); the observer
and the guidance started alone on a domain of their own say which topics they wait for.
"""

from __future__ import annotations

from typing import Any

import pytest

from hazard_msgs_py.sync import StampSync


def test_missing_names_what_the_oldest_pending_stamp_lacks() -> None:
    sync: StampSync[int] = StampSync(["a", "b", "field"])
    assert sync.missing() == ["a", "b", "field"]  # nothing yet: everything
    sync.add("a", 20, 1)
    sync.add("b", 10, 1)
    assert sync.missing() == ["a", "field"]  # stamp 10 is the oldest pending
    sync.add("a", 10, 1)
    sync.add("field", 10, 1)  # completes 10
    assert sync.missing() == ["b", "field"]


def test_skip_to_drops_history_and_pending_stamps_up_to_it() -> None:
    sync: StampSync[int] = StampSync(["a"])
    sync.add("a", 10, 1)
    sync.skip_to(30)
    assert sync.last_done == 30
    assert sync.add("a", 20, 1) == []  # history now
    assert sync.add("a", 40, 2) == [(40, {"a": 2})]
    sync.skip_to(10)  # never moves back
    assert sync.last_done == 40


@pytest.mark.ros
@pytest.mark.parametrize("node, topics", [
    ("observer", ["/sensor_0/measurement", "/plant/field (the true field)"]),
    ("guidance", ["/sensor_0/measurement", "/observer/error"])])
def test_a_node_alone_says_which_inputs_it_waits_for(domain_id: int, launcher: Any,
                                                     node: str, topics: list[str]) -> None:
    from graph_helpers import p

    proc = launcher.node(node, domain_id, [*p("scenario", "paper"), *p("use_sim_time", True)])
    proc.wait_for_output(f"{node}: waiting 5 s for ", timeout=60)
    line = next(ln for ln in proc.output().splitlines() if f"{node}: waiting 5 s" in ln)
    for topic in topics:
        assert topic in line, line
    assert "no stamp completed yet" in line, line
