"""rclpy glue: the managed (lifecycle) state machine of the controllers and the valve driver.

One place for what every state means; a node only asks ``self.active`` before it commands
anything, and may define ``lifecycle_changed(active)`` for what it does on the way in and out:

- unconfigured, inactive, finalized: no commands. A controller publishes nothing on its command
  topics (reference generator: no setpoint; allocator: no targets; smc: no valve_duty, not even
  a safe one), so the valve driver's command watchdog puts that muscle in its safe state, as for
  a dead controller. One exception, on the way out: an smc that leaves the active state
  (deactivate, shutdown, error) publishes one safe duty (its safe_valve_state's), stamped with its
  last step's stamp, so that its last duty does not stand on the valves until the driver's
  watchdog fires (the driver applies a no-inlet command at an equal stamp: plant_simulator).
- the valve driver (plant_simulator): from configure on its valves are commanded to
  safe_valve_state; inactive, it puts every valve in safe_valve_state at once, validates, then
  ignores (counts) the duty commands, and keeps publishing its sensors. Before its first
  activation it publishes nothing: its time (in lockstep the graph's /clock) starts there.
- active: as before the lifecycle existed; an smc starts afresh at each activation (no previous
  stamp, a new force loop: no integral from before).

The node builds everything (parameters, endpoints, compiled kernels) in its constructor, so
configure has nothing left to allocate: it only marks the node ready to be activated; cleanup
returns it to unconfigured. A shutdown transition leaves the node in the no-command state and ends
the process (the StopFlag that run_node and composed give ``start_managed``).

``autostart`` (a read-only parameter in each node's schema, default true) makes a node configure
and activate itself at start, so ``ros2 run`` and ``python -m`` run as before; the bringup sets it
false and drives the transitions itself (graph/lifecycle_manager.py). The lifecycle services are
ordinary services in the node's default callback group; change_state and get_state
(``prompt_services``) are also in the HotLoop's wait set, so a transition is served as soon as it
arrives, between two messages of the 1 kHz path, not when the loop next answers the node's other
services (every HotLoop.SERVICE_PERIOD_S): a deactivated valve driver has its valves safe within
one control period of the request. The other lifecycle services wait for that.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn
from rclpy.node import Node

SUCCESS = TransitionCallbackReturn.SUCCESS


class ManagedNode(LifecycleNodeMixin, Node):
    """A Node with the managed lifecycle. ``active``: whether it may command (publish commands)."""

    def __init__(self, node_name: str, **kwargs):
        Node.__init__(self, node_name, **kwargs)
        self.active = False
        self.stop_on_shutdown = None  # a StopFlag: the shutdown transition ends the process
        LifecycleNodeMixin.__init__(self)

    def start_managed(self, stop=None) -> str:
        """Once the node is built: configure and activate it when ``autostart`` is true.

        Returns the state it is left in.
        """
        self.stop_on_shutdown = stop
        if self.get_parameter("autostart").value:
            self.trigger_configure()
            self.trigger_activate()
        else:
            self.get_logger().info(
                f"unconfigured: waiting for configure and activate on "
                f"{self.get_fully_qualified_name().rstrip('/')}/change_state"
            )
        return self.lifecycle_state

    @property
    def prompt_services(self) -> tuple:
        """The lifecycle services a HotLoop serves at once (see the module's docstring)."""
        return (self._service_change_state, self._service_get_state)

    @property
    def lifecycle_state(self) -> str:
        return self._state_machine.current_state[1]

    def lifecycle_changed(self, active: bool) -> None:
        """Act on becoming active (True) or on ceasing to command (False); nothing by default."""

    def _set_active(self, active: bool, why: str) -> None:
        was_active, self.active = self.active, active
        if active != was_active:
            self.lifecycle_changed(active)
        self.get_logger().info(f"{why}: {'commanding' if active else 'no commands'}")

    def on_configure(self, state) -> TransitionCallbackReturn:
        self.get_logger().info("configured (inactive)")
        return SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self._set_active(True, "activated")
        return SUCCESS

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._set_active(False, "deactivated")
        return SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self.get_logger().info("cleaned up (unconfigured)")
        return SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._set_active(False, "shut down (finalized)")
        if self.stop_on_shutdown is not None:
            self.stop_on_shutdown.requested = True
            self.stop_on_shutdown.signal_name = "lifecycle shutdown"
        return SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self._set_active(False, "error in a transition (unconfigured)")
        return SUCCESS
