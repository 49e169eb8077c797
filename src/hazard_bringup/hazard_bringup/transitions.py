"""``hazard run`` as the graph's lifecycle manager: configure every node, then activate them.

The nodes start with ``autostart:=false`` (unconfigured, :mod:`hazard_msgs_py.lifecycle`).
:func:`bring_up` calls each node's standard ``<node>/change_state`` service
(``lifecycle_msgs/srv/ChangeState``), the way Nav2's lifecycle manager does: configure all
(each validates its parameters and builds its model, in parallel), then activate the observer
and the guidance before the plant, so the plant's first step finds its listeners active.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState

__all__ = ["ORDER", "TransitionError", "bring_up"]

ORDER = ("observer", "guidance", "plant")
"""Activation order: the plant last (it starts stepping once active)."""


class TransitionError(RuntimeError):
    """A node did not take a transition (one line naming it)."""


def _all_done(futures: Sequence[Any]) -> bool:
    return all(f.done() for f in futures)


def _wait(spin: Callable[[], None], done: Callable[[], bool], deadline: float,
          alive: Callable[[], str | None]) -> bool:
    while not done():
        dead = alive()
        if dead is not None:
            raise TransitionError(dead)
        if time.monotonic() > deadline:
            return False
        spin()
    return True


def bring_up(node: Any, spin: Callable[[], None], names: Sequence[str],
             alive: Callable[[], str | None], timeout: float = 30.0,
             shared: bool = False) -> float:
    """Configure, then activate, the nodes ``names`` (in :data:`ORDER`) through their
    change_state services, as seen from ``node`` (in the graph's namespace); ``spin`` runs
    one executor pass, ``alive`` names a node that has exited (or None); ``shared``: the run
    shares its DDS partition, so a second server of a node's service is another graph's (in a
    partition of its own, endpoints of other partitions are listed but never answer). Returns
    the seconds it took.

    Raises:
        TransitionError: a node exited, its service did not appear within ``timeout``, or it
            refused a transition (its own log line says why).
    """
    t0 = time.monotonic()
    deadline = t0 + timeout
    ordered = [n for n in ORDER if n in names] + [n for n in names if n not in ORDER]
    clients = {n: node.create_client(ChangeState, f"{n}/change_state") for n in ordered}
    try:
        if not _wait(spin, lambda: all(c.service_is_ready() for c in clients.values()),
                     deadline, alive):
            missing = [n for n, c in clients.items() if not c.service_is_ready()]
            raise TransitionError(f"no lifecycle service of node(s) {', '.join(missing)} "
                                  f"after {timeout:g} s")
        for client in clients.values() if shared else ():
            servers = node.count_services(client.srv_name)
            if servers > 1:  # a request would go to whichever answers first
                raise TransitionError(f"{servers} nodes serve {client.srv_name}: a second "
                                      "graph (a leftover run?) on this ROS domain")
        for label, tid in (("configure", Transition.TRANSITION_CONFIGURE),
                           ("activate", Transition.TRANSITION_ACTIVATE)):
            futures: dict[str, Any] = {}
            for n, client in clients.items():
                req = ChangeState.Request()
                req.transition.id = tid
                futures[n] = client.call_async(req)
                # activate one at a time, in order
                if label == "activate" and not _wait(spin, futures[n].done, deadline, alive):
                    raise TransitionError(f"node '{n}' did not answer {label} in time")
            if not _wait(spin, partial(_all_done, list(futures.values())), deadline, alive):
                late = [n for n, f in futures.items() if not f.done()]
                raise TransitionError(f"node(s) {', '.join(late)} did not answer {label} "
                                      f"within {timeout:g} s")
            refused = [n for n, f in futures.items() if not f.result().success]
            if refused:
                raise TransitionError(f"node '{refused[0]}' refused to {label} (its log "
                                      "names the reason)")
    finally:
        for client in clients.values():
            node.destroy_client(client)
    return time.monotonic() - t0
