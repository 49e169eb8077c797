"""Managed nodes (ROS 2 lifecycle, ``rclpy.lifecycle``) for the plant, observer and guidance.

A :class:`ManagedNode` starts *unconfigured*. Its transitions, driven by ``autostart`` (the
default, so ``ros2 run`` works as before), by ``hazard run``, or by a vehicle stack's lifecycle
manager over the standard ``<node>/change_state`` service:

* **configure**: :meth:`ManagedNode.build` validates the parameters into the scenario and
  builds the model, its publishers, subscriptions and timers. A bad parameter fails the
  transition with one error line naming it (with ``autostart`` the process exits 2, as before).
* **activate**: inputs are taken and outputs published from now on.
* **deactivate**: :meth:`ManagedNode.on_deactivating` runs first (the guidance sends every
  vehicle a zero command), then inputs are ignored and nothing is published; the model keeps
  its state, so a later activate resumes.
* **cleanup**: everything :meth:`build` made is destroyed; configure builds it afresh.
* **shutdown**: as deactivate (when active), then cleanup.

Everything a node creates after construction is managed: its publishers are
``LifecyclePublisher``s (activated with the node), and its subscription and timer callbacks
do nothing while the node is not active (a message that arrives then is dropped). The
lifecycle's own services and the parameter services are not: ``ros2 param`` and
``ros2 lifecycle`` work in every state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from hazard_core.errors import ScenarioError

__all__ = ["ManagedNode"]


class ManagedNode(LifecycleNode):
    """A lifecycle node whose configure is :meth:`build` (module docstring)."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        self._managing = False
        super().__init__(name, **kwargs)
        self.autostart = bool(self.declare_parameter(
            "autostart", True, ParameterDescriptor(
                description="Configure and activate at start (false: wait for a lifecycle "
                "manager, or hazard run, to drive the transitions)", read_only=True)).value)
        self.active = False
        self.config_error: Exception | None = None
        """Why the last configure failed (None if it did not)."""
        self._entities: list[tuple[str, Any]] = []
        self._autostarting = False
        self._managing = True

    # ------------------------------------------------------------------ what nodes override
    def build(self) -> None:
        """Validate the parameters and build the model, endpoints and timers (configure)."""
        raise NotImplementedError

    def on_deactivating(self) -> None:
        """Called while still active, before a deactivate or shutdown takes effect."""

    # ------------------------------------------------------------------ managed endpoints
    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:
        if not self._managing:  # rclpy's own (parameter events) while the node is built
            return super().create_publisher(*args, **kwargs)
        pub = self.create_lifecycle_publisher(*args, **kwargs)
        if self.active:
            pub.on_activate(None)
        self._entities.append(("publisher", pub))
        return pub

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], None],
                            *args: Any, **kwargs: Any) -> Any:
        if not self._managing:
            return super().create_subscription(msg_type, topic, callback, *args, **kwargs)

        def gated(msg: Any) -> None:
            if self.active:
                callback(msg)

        sub = super().create_subscription(msg_type, topic, gated, *args, **kwargs)
        self._entities.append(("subscription", sub))
        return sub

    def create_timer(self, timer_period_sec: float, callback: Callable[[], Any] | None,
                     *args: Any, **kwargs: Any) -> Any:
        if not self._managing or callback is None:
            return super().create_timer(timer_period_sec, callback,  # type: ignore[arg-type]
                                        *args, **kwargs)
        fn = callback

        def gated() -> None:
            if self.active:
                fn()

        timer = super().create_timer(timer_period_sec, gated, *args, **kwargs)
        self._entities.append(("timer", timer))
        return timer

    def _teardown(self) -> None:
        for kind, entity in reversed(self._entities):
            if kind == "publisher":
                self.destroy_lifecycle_publisher(entity)
            elif kind == "subscription":
                self.destroy_subscription(entity)
            else:
                self.destroy_timer(entity)
        self._entities.clear()

    # ------------------------------------------------------------------ transitions
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.config_error = None
        try:
            self.build()
        except Exception as exc:  # a bad parameter, or a foreign publisher already there
            # (the peer check in fail mode): the transition fails, naming it
            from hazard_msgs_py.runtime import ConfigError, NodeFailedError

            if not isinstance(exc, (ConfigError, NodeFailedError, ScenarioError,
                                    ParameterException)):
                raise
            self.config_error = exc
            if not self._autostarting:  # with autostart, run() prints it (exit 2)
                self.get_logger().error(f"{self.get_name()}: error: {exc}")
            self._teardown()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # activates the lifecycle publishers
        self.active = result == TransitionCallbackReturn.SUCCESS
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.on_deactivating()
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self.on_deactivating()
            self.active = False
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def start(self) -> None:
        """With ``autostart``: configure and activate now. Raises the configure error."""
        if not self.autostart:
            self.get_logger().info(f"{self.get_name()}: unconfigured; waiting for a lifecycle "
                                   "manager (autostart false)")
            return
        self._autostarting = True
        try:
            self.trigger_configure()
        finally:
            self._autostarting = False
        if self.config_error is not None:
            raise self.config_error
        self.trigger_activate()
