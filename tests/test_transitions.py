"""hazard run's lifecycle requests survive a lost service response (rmw_fastrtps drops one when
the server has not yet matched the client's response reader): the node's state tells whether
the transition happened (hazard_bringup.transitions._Request). Fake clients, no ROS."""

from __future__ import annotations

from typing import Any

import pytest
from lifecycle_msgs.msg import State

from hazard_bringup import transitions
from hazard_bringup.transitions import _Request


class Future:
    def __init__(self) -> None:
        self.value: Any = None

    def done(self) -> bool:
        return self.value is not None

    def result(self) -> Any:
        return self.value


class Answer:
    def __init__(self, success: bool = True, state: int = 0) -> None:
        self.success = success
        self.current_state = State(id=state)


class Client:
    """Records each call; the test answers (or loses) them."""

    def __init__(self) -> None:
        self.calls: list[Future] = []

    def call_async(self, _req: Any) -> Future:
        self.calls.append(Future())
        return self.calls[-1]


@pytest.fixture(autouse=True)
def no_retry_delay(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(transitions, "RETRY_S", -1.0)  # ask get_state at the first poll


def test_an_answered_request_is_its_answer() -> None:
    change, get = Client(), Client()
    ok, refused = _Request(change, get, "configure"), _Request(change, get, "activate")
    change.calls[0].value, change.calls[1].value = Answer(True), Answer(False)
    assert ok.poll() and ok.result is True
    assert refused.poll() and refused.result is False
    assert get.calls == []


def test_a_lost_answer_of_a_transition_taken_is_found_by_the_state() -> None:
    change, get = Client(), Client()
    req = _Request(change, get, "configure")
    assert not req.poll()  # unanswered: get_state asked
    assert len(get.calls) == 1
    get.calls[0].value = Answer(state=State.PRIMARY_STATE_INACTIVE)
    assert req.poll() and req.result is True
    assert len(change.calls) == 1  # not asked twice


def test_a_lost_request_is_sent_again_and_a_transition_under_way_is_waited_for() -> None:
    change, get = Client(), Client()
    req = _Request(change, get, "activate")
    assert not req.poll()
    get.calls[0].value = Answer(state=State.TRANSITION_STATE_ACTIVATING)  # under way: wait
    assert not req.poll() and len(change.calls) == 1
    assert not req.poll() and len(get.calls) == 2  # asked again
    get.calls[1].value = Answer(state=State.PRIMARY_STATE_INACTIVE)  # never got it: again
    assert not req.poll() and len(change.calls) == 2
    change.calls[1].value = Answer(True)
    assert req.poll() and req.result is True
