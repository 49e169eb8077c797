"""Managed nodes (issue 10, point 5): configure validates and builds, activate starts the
outputs, deactivate stops them (the guidance first sends a zero command), cleanup destroys
what configure built; a lifecycle manager drives them over the standard services.

The mixin is tested in-process on a small node; the observer and the guidance as processes
with ``autostart:=false``, driven by the test as a lifecycle manager would.
"""

from __future__ import annotations

from typing import Any

import pytest

pytestmark = pytest.mark.filterwarnings(
    r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")


def _rclpy_context(domain: int) -> Any:
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    return ctx


def test_a_managed_node_is_silent_until_active_and_builds_afresh(domain_id: int) -> None:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.lifecycle import TransitionCallbackReturn
    from std_msgs.msg import Float64

    from hazard_msgs_py.lifecycle import ManagedNode
    from hazard_msgs_py.runtime import ConfigError

    ticks: list[str] = []
    builds: list[int] = []
    fail = {"now": False}

    class Node(ManagedNode):
        def build(self) -> None:
            if fail["now"]:
                raise ConfigError("parameter 'x' = 1: allowed 2")
            builds.append(1)
            self.pub = self.create_publisher(Float64, "out", 10)
            self.create_timer(0.005, lambda: ticks.append("tick"))

        def on_deactivating(self) -> None:
            ticks.append("last words")

    ctx = _rclpy_context(domain_id)
    node = Node("managed", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)

    def spin(n: int = 10) -> None:
        for _ in range(n):
            ex.spin_once(timeout_sec=0.01)

    try:
        assert node.autostart and not node.active
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert type(node.pub).__name__ == "LifecyclePublisher"
        spin()
        assert ticks == []  # configured, inactive: the timer does nothing
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        spin()
        assert ticks.count("tick") > 0
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert ticks[-1] == "last words"
        n = len(ticks)
        spin()
        assert len(ticks) == n  # inactive again
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert node._entities == []
        fail["now"] = True
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert isinstance(node.config_error, ConfigError)
        fail["now"] = False
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert len(builds) == 2
    finally:
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()


def _change(probe: Any, node: str, transition: int, procs: Any) -> bool:
    from lifecycle_msgs.srv import ChangeState

    client = probe.node.create_client(ChangeState, f"/{node}/change_state")
    probe.spin_until(client.service_is_ready, 60, f"{node}'s change_state service", procs)
    req = ChangeState.Request()
    req.transition.id = transition
    future = client.call_async(req)
    probe.spin_until(future.done, 60, f"{node} to answer transition {transition}", procs)
    probe.node.destroy_client(client)
    return bool(future.result().success)


def _state(probe: Any, node: str, procs: Any) -> str:
    from lifecycle_msgs.srv import GetState

    client = probe.node.create_client(GetState, f"/{node}/get_state")
    probe.spin_until(client.service_is_ready, 60, f"{node}'s get_state service", procs)
    future = client.call_async(GetState.Request())
    probe.spin_until(future.done, 60, f"{node}'s state", procs)
    probe.node.destroy_client(client)
    return str(future.result().current_state.label)


@pytest.mark.ros
def test_a_lifecycle_manager_brings_the_observer_up_and_down(domain_id: int, launcher: Any,
                                                             probe: Any) -> None:
    from lifecycle_msgs.msg import Transition
    from sensor_msgs.msg import PointCloud2

    from graph_helpers import p
    from hazard_msgs_py import qos
    from hazard_msgs_py.names import Topics

    proc = launcher.node("observer", domain_id, [*p("scenario", "paper"), *p("intake", "stamped"),
                                                 *p("autostart", False)])
    est = probe.record(Topics.OBSERVER_ESTIMATE, PointCloud2, qos.FIELDS)
    assert _state(probe, "observer", [proc]) == "unconfigured"
    assert _change(probe, "observer", Transition.TRANSITION_CONFIGURE, [proc])
    assert _state(probe, "observer", [proc]) == "inactive"
    probe.spin_until(lambda: est.subscription.get_publisher_count() > 0, 60,
                     "the estimate publisher", [proc])
    for _ in range(30):  # 0.3 s inactive: nothing goes out
        probe.executor.spin_once(timeout_sec=0.01)
    assert est.messages == []
    assert _change(probe, "observer", Transition.TRANSITION_ACTIVATE, [proc])
    probe.spin_until(lambda: len(est.messages) >= 5, 60, "estimates once active", [proc])
    assert _change(probe, "observer", Transition.TRANSITION_DEACTIVATE, [proc])
    n = len(est.messages)
    for _ in range(30):
        probe.executor.spin_once(timeout_sec=0.01)
    assert len(est.messages) <= n + 1  # at most one already on its way
    assert _change(probe, "observer", Transition.TRANSITION_CLEANUP, [proc])
    assert _state(probe, "observer", [proc]) == "unconfigured"
    assert _change(probe, "observer", Transition.TRANSITION_CONFIGURE, [proc])  # afresh
    assert proc.running()


@pytest.mark.ros
def test_a_bad_parameter_fails_configure_with_one_line_and_the_node_stays(
        domain_id: int, launcher: Any, probe: Any) -> None:
    from lifecycle_msgs.msg import Transition

    from graph_helpers import p

    proc = launcher.node("observer", domain_id, [*p("scenario", "paper"), *p("intake", "sideways"),
                                                 *p("autostart", False)])
    assert not _change(probe, "observer", Transition.TRANSITION_CONFIGURE, [proc])
    assert _state(probe, "observer", [proc]) == "unconfigured"
    errors = [ln for ln in proc.output().splitlines() if "error:" in ln]
    assert len(errors) == 1 and "'intake'" in errors[0] and "grid" in errors[0], errors


@pytest.mark.ros
def test_deactivating_the_guidance_sends_every_vehicle_a_zero(domain_id: int, launcher: Any,
                                                              probe: Any) -> None:
    from geometry_msgs.msg import TwistStamped
    from lifecycle_msgs.msg import Transition

    from graph_helpers import p
    from hazard_msgs_py import qos
    from hazard_msgs_py.names import Topics

    proc = launcher.node("guidance", domain_id, [*p("scenario", "paper"),
                                                 *p("min_command_subscribers", 0)])
    cmd = probe.record(Topics.cmd_vel("sensor_0"), TwistStamped, qos.COMMANDS)
    probe.spin_until(lambda: cmd.subscription.get_publisher_count() > 0, 60,
                     "the guidance's cmd_vel", [proc])
    assert _state(probe, "guidance", [proc]) == "active"  # autostart
    assert _change(probe, "guidance", Transition.TRANSITION_DEACTIVATE, [proc])
    probe.spin_until(lambda: len(cmd.messages) >= 1, 30, "the zero command", [proc])
    zero = cmd.messages[-1].twist
    assert (zero.linear.x, zero.linear.y, zero.angular.z) == (0.0, 0.0, 0.0)
    assert _state(probe, "guidance", [proc]) == "inactive"


@pytest.mark.ros
def test_hazard_run_drives_the_transitions(tmp_path: Any, domain_id: int,
                                          launcher: Any) -> None:
    import json

    from graph_helpers import hazard_executable, ros_env

    proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--policy", "binary",
                                     "--duration", "0.5", "--json", "--domain-id",
                                     str(domain_id), "--log-dir", str(tmp_path)],
                          ros_env(domain_id))
    assert proc.wait(120) == 0, proc.stderr()[-3000:]
    run = json.loads(proc.stdout())["runs"]["binary"]
    assert run["mass"]["m"], run  # the run went through
    for node in ("plant", "observer", "guidance"):  # each waited for hazard run to configure
        log = (tmp_path / "binary" / f"{node}.log").read_text()
        assert "unconfigured; waiting for a lifecycle manager" in log, log[-1500:]
