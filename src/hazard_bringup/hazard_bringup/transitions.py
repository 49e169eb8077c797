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

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState

__all__ = ["ORDER", "TransitionError", "bring_up"]

ORDER = ("observer", "guidance", "plant")
"""Activation order: the plant last (it starts stepping once active)."""


class TransitionError(RuntimeError):
    """A node did not take a transition (one line naming it)."""


RETRY_S = 2.0
"""A request unanswered this long is followed by a ``get_state`` (wall s): rmw_fastrtps drops a
service response when the server has not yet matched the client's response reader ("failed to
send response (timeout)"; seen on a loaded machine, with the node configured and hazard run
waiting in vain), so the node's state tells whether the transition happened."""

_STEPS = {  # transition: (its id, the state it starts from, the state it ends in)
    "configure": (Transition.TRANSITION_CONFIGURE, State.PRIMARY_STATE_UNCONFIGURED,
                  State.PRIMARY_STATE_INACTIVE),
    "activate": (Transition.TRANSITION_ACTIVATE, State.PRIMARY_STATE_INACTIVE,
                 State.PRIMARY_STATE_ACTIVE),
}


class _Request:
    """One node's transition until it is known done: a change_state request and, while it is
    unanswered past :data:`RETRY_S`, get_state requests; a node still in the start state gets
    the change_state again, one already in the end state counts as done."""

    def __init__(self, change: Any, get: Any, label: str) -> None:
        self.change, self.get, self.label = change, get, label
        self.tid, self.start, self.end = _STEPS[label]
        self.result: bool | None = None  # success, once known
        self.future: Any = None  # the change_state request in flight
        self.query: Any = None  # the get_state request in flight, if any
        self.asked = 0.0
        self._send()

    def _send(self) -> None:
        req = ChangeState.Request()
        req.transition.id = self.tid
        self.future, self.asked, self.query = self.change.call_async(req), time.monotonic(), None

    def poll(self) -> bool:
        """Whether the outcome is known (:attr:`result`)."""
        if self.result is not None:
            return True
        if self.future.done():
            self.result = bool(self.future.result().success)
            return True
        if self.query is not None and self.query.done():
            state = self.query.result().current_state.id
            self.query = None
            if state == self.end:  # it took the transition; its answer was lost
                self.result = True
                return True
            if state == self.start:  # the request was lost: again
                self._send()
                return False
        if time.monotonic() - self.asked > RETRY_S and self.query is None:
            self.query, self.asked = self.get.call_async(GetState.Request()), time.monotonic()
        return False


def _all_known(requests: Sequence[_Request]) -> bool:
    return all([r.poll() for r in requests])  # a list: every request is polled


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
    getters = {n: node.create_client(GetState, f"{n}/get_state") for n in ordered}
    every = [*clients.values(), *getters.values()]
    try:
        if not _wait(spin, lambda: all(c.service_is_ready() for c in every), deadline, alive):
            missing = [n for n in ordered if not (clients[n].service_is_ready()
                                                  and getters[n].service_is_ready())]
            raise TransitionError(f"no lifecycle service of node(s) {', '.join(missing)} "
                                  f"after {timeout:g} s")
        for client in clients.values() if shared else ():
            servers = node.count_services(client.srv_name)
            if servers > 1:  # a request would go to whichever answers first
                raise TransitionError(f"{servers} nodes serve {client.srv_name}: a second "
                                      "graph (a leftover run?) on this ROS domain")
        for label in _STEPS:
            requests: dict[str, _Request] = {}
            for n in ordered:
                requests[n] = _Request(clients[n], getters[n], label)
                # activate one at a time, in order
                if label == "activate" and not _wait(spin, requests[n].poll, deadline, alive):
                    raise TransitionError(f"node '{n}' did not answer {label} in time")
            if not _wait(spin, partial(_all_known, list(requests.values())), deadline, alive):
                late = [n for n, r in requests.items() if r.result is None]
                raise TransitionError(f"node(s) {', '.join(late)} did not answer {label} "
                                      f"within {timeout:g} s")
            refused = [n for n, r in requests.items() if not r.result]
            if refused:
                raise TransitionError(f"node '{refused[0]}' refused to {label} (its log "
                                      "names the reason)")
    finally:
        for client in every:
            node.destroy_client(client)
    return time.monotonic() - t0
