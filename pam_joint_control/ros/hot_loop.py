"""A lean spin loop for the 1 kHz path, beside the ordinary executor.

rclpy's executor rebuilds its wait set from every entity and wraps each
callback in a task on every message, which costs more CPU per message than
the control law. The subscriptions of the control path join a
callback group that the executor never runs (:class:`HotPath`); HotLoop
waits on just those, takes every waiting message and calls its callback
directly. It also serves the node's use_sim_time /clock subscription
(:meth:`HotLoop.serve_clock_of`), so the node's clock follows every tick,
and a managed node's lifecycle change_state and get_state services
(ManagedNode.prompt_services), so a transition takes effect as soon as its
request arrives. It answers every other service of its nodes (parameters)
itself, each node once every ``service_period_s``, and spins the executor, for
what else it may hold, every EXECUTOR_PERIOD_S, when idle. Remapping,
namespaces and introspection see ordinary subscriptions on the node. In a
composed graph (all nodes in one process) :meth:`HotLoop.connect_in_process`
also routes messages between those nodes without the middleware, and one loop
serves every node's /clock (composed.py).

In a two-process ping-pong a hop costs much less CPU this way than through
SingleThreadedExecutor (see README, Performance).
"""

from __future__ import annotations

import collections
import contextlib
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message, serialize_message

from pam_joint_msgs_py.endpoints import contract_publishers, create_subscription
from pam_joint_msgs_py.topics import CLOCK


class HotPath(CallbackGroup):
    """A callback group the executor leaves alone (HotLoop serves it)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


# How often each node's services (parameters) are answered by the loop, a take per service (a few
# microseconds each), one node at a time. A parameter request can wait this long; the clock does
# not depend on it (serve_clock_of), nor a lifecycle transition (the loop's own wait set holds the
# node's prompt_services).
SERVICE_PERIOD_S = 0.1
# How often the executor is spun, when the loop is idle, for what else it may hold (the
# middleware's QoS event callbacks, a /clock subscription made at run time). A spin costs 0.3-0.6
# ms whatever it finds, mostly rcl_wait on every entity even with a zero timeout (measured in a
# composed controller process, one SingleThreadedExecutor per node or one for all); every 0.1 s,
# as it was spun for the services, it was ten chances a second to make a 1 kHz period late.
EXECUTOR_PERIOD_S = 1.0


class HotLoop:
    def __init__(
        self, node, service_period_s: float = SERVICE_PERIOD_S, poll_period_s: float | None = None
    ):
        """``poll_period_s``: instead of waking on every message, sleep this long between takes.

        For a node with no deadline, like the recorder: one wake-up per period instead of one per
        message, which on a 2-core machine leaves the CPU to the control chain; the middleware
        queues meanwhile.
        """
        self.node = node
        self.nodes = [node]  # this one's and the adopted loops' (their services are served here)
        self._node_services = None  # theirs but the prompt ones, node by node (node_services)
        self._next_node = 0  # whose services are answered next
        self.group = HotPath()
        self.subscriptions = []
        self.with_info = []
        # Services answered in this loop as soon as a request arrives (a managed node's lifecycle
        # change_state and get_state); the executor may answer them too, whoever takes it first.
        self.services = list(getattr(node, "prompt_services", ()))
        self._services_ready = False
        self.periodic = []  # [period_ns, next_due_ns, callback], added by every() or adopt()
        self._periodic_due_ns = 0  # the earliest next_due_ns of them (0: not known)
        self.service_period_ns = int(service_period_s * 1e9)
        self._service_interval_ns = self.service_period_ns  # between two nodes' turns
        self.executor_period_ns = int(EXECUTOR_PERIOD_S * 1e9)
        self.next_spin_ns = 0
        self.poll_period_ns = int(poll_period_s * 1e9) if poll_period_s else 0
        # Kept across run() calls: the lockstep simulator calls run() every step.
        self.next_service_ns = 0
        self._wait_set = None
        self._in_process = collections.deque()  # (readers, message) routed in this process
        # Indices of the subscriptions the last wait found ready; None: not known, take all.
        self._ready = None
        self._holding_handles = False

    def subscribe(
        self, topic, callback, profile=None, raw: bool = False, with_info: bool = False
    ):
        """Subscribe to a contract Topic; ``callback(message)`` runs in this loop.

        With ``with_info`` it is ``callback(message, info)``; ``info`` is the middleware's dict
        (received_timestamp, publication_sequence_number, ...). ``profile`` None: the one of the
        node's mode (endpoints.create_subscription; lockstep deep, real time the newest only).
        """
        subscription = create_subscription(
            self.node, topic, callback, profile, raw=raw, callback_group=self.group
        )
        self.serve(subscription, with_info)
        return subscription

    def serve(self, subscription, with_info: bool = False) -> None:
        """Take an existing subscription's messages in this loop too.

        The executor may also take them.
        """
        self.subscriptions.append(subscription)
        self.with_info.append(with_info)
        self._wait_set = None
        self._ready = None

    def serve_clock_of(self, node) -> int:
        """Serve ``node``'s use_sim_time /clock subscription (its TimeSource's) in this loop too.

        Returns how many. The executor runs one callback per spin: served only by it, every service
        period, a clock falls behind a lockstep simulator (a composed graph faster than real time
        had its nodes' clocks far behind in simulated time, refused fresh stamps as from the future
        and tripped sensor watchdogs). In the loop a clock follows each tick at once. A TimeSource
        made later (use_sim_time set at run time) is served by the executor only.
        """
        # Not a /clock subscription this loop serves already (the recorder records /clock in its
        # own loop).
        clocks = [
            subscription
            for subscription in node.subscriptions
            if subscription.topic_name == CLOCK.name and subscription not in self.subscriptions
        ]
        for subscription in clocks:
            self.serve(subscription)
        return len(clocks)

    def adopt(self, other: "HotLoop") -> None:
        """Serve ``other``'s subscriptions and periodic callbacks in this loop too.

        For nodes composed in one process and one thread: one wait set for all, no thread
        hand-offs.
        """
        self.subscriptions += other.subscriptions
        self.with_info += other.with_info
        self.periodic += other.periodic
        self.services += other.services
        self.nodes += other.nodes
        self._node_services = None
        other.subscriptions, other.with_info, other.periodic = [], [], []
        other.services, other.nodes = [], []
        self._periodic_due_ns = 0
        self._wait_set = None
        self._ready = None

    def connect_in_process(self, nodes) -> int:
        """Route the contract publishers of ``nodes`` straight to this loop's subscriptions.

        Each to the subscriptions of the same topic (see ContractPublisher: only while no other
        reader is matched). Returns how many were routed.

        A composed graph calls this once its loop has adopted every node's subscriptions: a message
        then costs a queue entry instead of a trip through the middleware, and lockstep runs at
        nearly the batch loop's speed.
        """
        readers = {}
        for subscription, with_info in zip(self.subscriptions, self.with_info):
            # What delivering to this reader needs, read once: a property per message is not free.
            readers.setdefault(subscription.topic_name, []).append(
                (subscription.callback, subscription.raw, subscription.msg_type, with_info)
            )
        routed = 0
        for node in nodes:
            for publisher in contract_publishers(node):
                local = readers.get(publisher.topic_name)
                if local:
                    publisher.route_in_process(len(local), self._queue_for(tuple(local)))
                    routed += 1
        return routed

    def _queue_for(self, readers: tuple):
        """Return ``deliver(message)`` for a publisher whose in-process readers are ``readers``.

        One queue entry per message, whatever the number of readers.
        """
        append = self._in_process.append

        def deliver(message) -> None:
            append((readers, message))

        return deliver

    def _take_in_process(self) -> int:
        """Call the callbacks of the messages routed in this process, in order.

        They may route more.
        """
        queue, taken = self._in_process, 0
        while queue:
            readers, message = queue.popleft()
            serialized = isinstance(message, bytes)
            decoded = None
            for callback, raw, msg_type, with_info in readers:
                if raw == serialized:
                    value = message
                elif raw:
                    value = serialize_message(message)
                else:
                    # One message to several readers (each composed node's TimeSource reads the
                    # same /clock bytes): decoded once. They share the object, which those readers
                    # only read.
                    if type(decoded) is not msg_type:
                        decoded = deserialize_message(message, msg_type)
                    value = decoded
                if with_info:
                    callback(
                        value,
                        {
                            "received_timestamp": time.time_ns(),
                            "publication_sequence_number": None,
                        },
                    )
                else:
                    callback(value)
                taken += 1
        return taken

    def every(self, period_s: float, callback) -> int:
        """Call ``callback()`` every ``period_s`` of monotonic time, on a fixed grid.

        No drift; a call late by whole periods skips them and keeps the grid. Returns the first due
        time (time.monotonic_ns()).
        """
        period_ns = int(round(period_s * 1e9))
        first_due_ns = time.monotonic_ns() + period_ns
        self.periodic.append([period_ns, first_due_ns, callback])
        self._periodic_due_ns = 0
        return first_due_ns

    def poll_every(self, period_s: float) -> None:
        """Wake for no message any more: sleep to the next periodic callback, at most ``period_s``.

        Every waiting message is taken at each wake-up, before the periodic callbacks due then;
        services are looked at each wake-up too.
        """
        self.poll_period_ns = int(round(period_s * 1e9))

    def take_all(self) -> int:
        """Call the callback of every waiting message; return how many."""
        return self._take(range(len(self.subscriptions)))

    def _take(self, indices) -> int:
        """Take the in-process queue, then every message waiting at subscriptions ``indices``."""
        taken = self._take_in_process() if self._in_process else 0
        subscriptions, with_info = self.subscriptions, self.with_info
        for index in indices:
            subscription = subscriptions[index]
            handle, msg_type, raw, callback = (
                subscription.handle,
                subscription.msg_type,
                subscription.raw,
                subscription.callback,
            )
            while True:
                result = handle.take_message(msg_type, raw)
                if result is None:
                    break
                if with_info[index]:
                    callback(*result)
                else:
                    callback(result[0])
                taken += 1
        return taken

    def serve_services(self, services=None) -> int:
        """Answer every request waiting at ``services`` (this loop's prompt ones); return how many.

        As the executor does (take, call, send the response), in this loop's thread.
        """
        if services is None:
            self._services_ready = False
            services = self.services
        served = 0
        for service in services:
            while True:
                request, header = service.handle.service_take_request(service.srv_type.Request)
                if header is None:
                    break
                service.send_response(
                    service.callback(request, service.srv_type.Response()), header
                )
                served += 1
        return served

    def _wait(self, timeout_ns: int) -> None:
        """Block until a subscription has a message, a service a request, or the timeout.

        Note which subscriptions have (``_ready``), and whether a service has
        (``_services_ready``).
        """
        if self.poll_period_ns or not (self.subscriptions or self.services):
            time.sleep(max(min(timeout_ns, self.poll_period_ns or timeout_ns), 0) * 1e-9)
            self._ready = None
            self._services_ready = bool(self.services)  # not waited on: look at each wake-up
            return
        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(
                len(self.subscriptions), 0, 0, 0, len(self.services), 0, self.node.context.handle
            )
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription in self.subscriptions:
            wait_set.add_subscription(subscription.handle)
        for service in self.services:
            wait_set.add_service(service.handle)
        wait_set.wait(max(timeout_ns, 0))
        self._ready = [
            i for i in range(len(self.subscriptions)) if wait_set.is_ready("subscription", i)
        ]
        if self.services:
            self._services_ready = any(
                wait_set.is_ready("service", i) for i in range(len(self.services))
            )

    @contextlib.contextmanager
    def holding_handles(self):
        """Keep the context and the subscriptions from being destroyed while this loop uses them.

        run() holds them for its own duration; a caller that runs the loop in short pieces (the
        lockstep simulator, once per step) holds them across all of them instead: taking eleven
        handles costs about as much as a control law. Re-entrant.
        """
        if self._holding_handles:
            yield
            return
        with contextlib.ExitStack() as handles:
            handles.enter_context(self.node.context.handle)
            node_services = [service for group in self.node_services() for service in group]
            for entity in (*self.subscriptions, *self.services, *node_services):
                handles.enter_context(entity.handle)
            self._holding_handles = True
            try:
                yield
            finally:
                self._holding_handles = False

    def run(self, executor, stop, until=None, timeout_s: float | None = None) -> bool:
        """Serve messages, periodic callbacks and the executor until stopped.

        Until ``stop``, ``until()`` or the timeout. Returns True when ``until()`` became true,
        False otherwise.
        """
        deadline_ns = None if timeout_s is None else time.monotonic_ns() + int(timeout_s * 1e9)
        if (
            self._holding_handles
        ):  # the lockstep simulator holds them across its steps: not again each step
            return self._serve(executor, stop, until, deadline_ns)
        with self.holding_handles():
            return self._serve(executor, stop, until, deadline_ns)

    def node_services(self) -> list:
        """Return, node by node, the services of every node served here but the prompt ones.

        Found once, at the first look.
        """
        if self._node_services is None:
            prompt = set(map(id, self.services))
            self._node_services = [
                [service for service in node.services if id(service) not in prompt]
                for node in self.nodes
            ]
        return self._node_services

    def _serve_nodes(self, executor, now_ns: int) -> None:
        """Answer the next node's waiting service requests; spin the executor if that is due.

        One node a time, the nodes in turn, each once every service period: a composed process of
        N joints holds 4 N nodes of about ten services each, a take apiece.
        """
        groups = self.node_services()
        if groups:
            self.serve_services(groups[self._next_node % len(groups)])
            self._next_node += 1
        self._service_interval_ns = self.service_period_ns // max(len(groups), 1)
        self.next_service_ns = now_ns + self._service_interval_ns
        if now_ns >= self.next_spin_ns:
            executor.spin_once(timeout_sec=0.0)
            self.next_spin_ns = now_ns + self.executor_period_ns

    def _serve(self, executor, stop, until, deadline_ns) -> bool:
        """run() with the handles held."""
        # The rcl context's own check: its handle is held, so rclpy's lock and guard around it are
        # not needed (rclpy's Context.ok showed up in profiles of a composed lockstep step, called
        # at every run()).
        context_ok = self.node.context.handle.ok
        if not context_ok():
            return False
        while not stop.requested:
            if until is not None and until():
                return True
            now_ns = time.monotonic_ns()
            if deadline_ns is not None and now_ns >= deadline_ns:
                return False
            if self._services_ready and self.serve_services():
                continue  # a transition may have changed what until() looks at
            if now_ns >= self.next_service_ns + self._service_interval_ns:
                # Overdue by a whole interval: this loop never idled meanwhile (a composed lockstep
                # graph returns to its simulator as soon as a step closed).
                self._serve_nodes(executor, now_ns)
            # Only what the last wait found ready (a Python take per idle subscription is not
            # free); anything that arrived since makes the next wait return at once. Before
            # periodic callbacks everything waiting is taken, so a watchdog never calls missing
            # what sits in the queue (after this whole machine stalled, say) and a real-time tick
            # steps with the newest duties.
            due = (
                [entry for entry in self.periodic if now_ns >= entry[1]]
                if now_ns >= self._periodic_due_ns
                else ()
            )
            everything = self._ready is None or due
            taken = self._take(range(len(self.subscriptions)) if everything else self._ready)
            self._ready = ()
            if due:
                for entry in due:
                    # The next grid point after now: periods fallen behind are skipped, the grid
                    # kept.
                    entry[1] += ((now_ns - entry[1]) // entry[0] + 1) * entry[0]
                    entry[2]()
                self._periodic_due_ns = 0
            if not self._periodic_due_ns:
                self._periodic_due_ns = min((entry[1] for entry in self.periodic), default=2**63)
            # What the periodic callbacks routed in process (a composed real-time tick's sensors)
            # is served now: waiting first left it queued until the next wake-up, up to a period
            # later.
            if taken or self._in_process:
                continue
            if now_ns >= self.next_service_ns:
                # When idle, after this wake-up's messages and ticks: an executor spin costs a
                # good share of a control period, and before them it held up a response.
                self._serve_nodes(executor, now_ns)
                continue  # what came meanwhile is served before the wait
            if (
                not context_ok()
            ):  # before each wait, not each message: a wait lasts at most service_period_s
                return False
            wake_ns = min(self.next_service_ns, self._periodic_due_ns)
            if deadline_ns is not None:
                wake_ns = min(wake_ns, deadline_ns)
            self._wait(wake_ns - time.monotonic_ns())
        return False
