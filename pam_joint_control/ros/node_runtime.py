"""The main() every node shares: init, spin, stop on SIGINT/SIGTERM, always clean up.

rclpy's own signal handling is turned off so that SIGTERM (what process
managers send) and SIGINT (Ctrl-C) take the same path: a flag the spin loop
sees within ``poll_s`` (a HotLoop node's within its service period, 0.1 s, when
no message wakes it sooner), after which the node's ``shutdown()`` runs (valves
safe, bag closed), the node is destroyed and the context shut down (one process
of the DDS domain at a time: one_middleware_teardown_at_a_time).

A node honours the user's ROS environment (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE,
ROS_STATIC_PEERS, ROS_LOCALHOST_ONLY) and logs, at start, the domain and discovery range it really
uses; only orchestration (the bringup, the composed graph, the bench, the Makefile, the tests)
defaults discovery to loopback, with default_loopback_environment.

Exit codes of run_node: 0 after a stop or a finished run, EXIT_INVALID_PARAMETERS (2) when a
start-up parameter is invalid (one line names every invalid parameter, its value and what is
allowed; no traceback), EXIT_START_UP_ERROR (1) on any other error, also one in the teardown
(close_nodes goes on past it and prints it).
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import gc
import os
import signal
import sys
import tempfile
import time
import traceback
from typing import NoReturn

try:
    import fcntl
except ImportError:  # not POSIX: no teardown lock (see one_middleware_teardown_at_a_time)
    fcntl = None

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from pam_joint_control.ros.declared_parameters import InvalidStartupParameters
from pam_joint_control.ros.managed_node import ManagedNode
from pam_joint_control.schema.parameters import InvalidParameters
from pam_joint_msgs_py.endpoints import contract_publishers

EXIT_START_UP_ERROR = 1
EXIT_INVALID_PARAMETERS = 2


class StopFlag:
    def __init__(self):
        self.requested = False
        self.signal_name = ""

    def __call__(self, signum, _frame):
        self.requested = True
        self.signal_name = signal.Signals(signum).name


def default_loopback_environment() -> None:
    """Keep DDS discovery on this machine unless the user chose otherwise.

    For orchestration only (bringup, composed graph, bench, tests), never in a node: a node on one
    machine and its peer on another must be able to meet when the user says so.
    """
    if (
        "ROS_AUTOMATIC_DISCOVERY_RANGE" not in os.environ
        and "ROS_LOCALHOST_ONLY" not in os.environ
    ):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def dump_stacks_on_request_and_crash() -> None:
    """On SIGUSR1, and on a fatal signal, write every thread's Python stack to stderr (the log).

    Even while the main thread is stuck in C: the bringup asks for it before it kills a node that
    outlived its grace period, so a hang says where it was; and a crash says what the node was
    doing. A crash after the teardown, in exit()'s destructors, comes after faulthandler is off:
    exit_process ends the process before them.
    """
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    faulthandler.enable(all_threads=True)


def settle_garbage_collector() -> None:
    """Collect once, then move every object alive into the permanent generation (gc.freeze).

    What start-up made stays for the whole run (imports, numba's compiled kernels, the nodes): a
    great many objects, which every full collection would walk again, a pause in the control loop
    many control periods long; frozen, a full collection walks only what the run itself keeps.
    """
    gc.collect()
    gc.freeze()


DISCOVERY_RANGES = ("OFF", "LOCALHOST", "SUBNET", "SYSTEM_DEFAULT")


def discovery_in_effect(environ=None) -> str:
    """Return the discovery range rcl (Jazzy) derives from ``environ``, and why, in words.

    As rcl_init does: ROS_LOCALHOST_ONLY=1 (deprecated) wins and ignores the range and the static
    peers; ROS_AUTOMATIC_DISCOVERY_RANGE unset or empty is SUBNET; a value other than the four
    (case matters) is LOCALHOST; ROS_STATIC_PEERS adds peers to any range but OFF.
    """
    environ = os.environ if environ is None else environ
    if environ.get("ROS_LOCALHOST_ONLY") == "1":
        return "LOCALHOST (ROS_LOCALHOST_ONLY=1; ROS_AUTOMATIC_DISCOVERY_RANGE ignored)"
    value = environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    if not value:
        discovery = "SUBNET (ROS_AUTOMATIC_DISCOVERY_RANGE unset)"
    elif value in DISCOVERY_RANGES:
        discovery = value
    else:
        discovery = f"LOCALHOST (ROS_AUTOMATIC_DISCOVERY_RANGE={value!r} is not one of them)"
    peers = environ.get("ROS_STATIC_PEERS", "")
    if peers and value != "OFF":
        discovery += f", static peers {peers}"
    return discovery


def log_start(node) -> None:
    """Log the DDS domain the node's context uses and its discovery range, before its loop starts.

    rclpy's first log call in a process costs tens of milliseconds (finding its caller's source);
    made at start, it cannot stall a 1 kHz loop the first time a bad message is rejected.
    """
    domain = node.context.get_domain_id()
    source = "" if os.environ.get("ROS_DOMAIN_ID") else " (ROS_DOMAIN_ID unset)"
    node.get_logger().info(
        f"ROS_DOMAIN_ID {domain}{source}, discovery range {discovery_in_effect()}"
    )


def refuse_to_start(error: InvalidParameters, label: str) -> int:
    """Say in one line, no traceback, which start-up parameters are invalid; return the exit code.

    Through the half-built node's logger when there is one (console and log file, node named),
    else on stderr after ``label``.
    """
    node = getattr(error, "node", None)
    if node is not None:
        node.get_logger().fatal(str(error))
    else:
        print(f"{label}: {error}", file=sys.stderr, flush=True)
    return EXIT_INVALID_PARAMETERS


def run_node(node_class, args=None, poll_s: float = 0.05) -> int:
    """Create ``node_class()``, spin it until a signal, ``run()`` returns, or shutdown.

    A node may define ``run(executor, stop)`` to drive its own loop (the
    lockstep simulator), or a ``hot`` HotLoop that serves it; otherwise it is
    spun. Returns the exit code (see the module's docstring). The ROS environment is the user's:
    nothing here changes it.
    """
    stop = StopFlag()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    dump_stacks_on_request_and_crash()
    node = None
    unfinished = []  # a node whose construction failed: destroyed, never shut down
    code = 0
    try:
        try:
            rclpy.init(
                args=args if args is not None else sys.argv,
                signal_handler_options=SignalHandlerOptions.NO,
            )
        except Exception as error:  # unparsable --ros-args, say: the user's input, no traceback
            print(f"{node_class.__name__}: ROS did not start: {error}", file=sys.stderr)
            return EXIT_START_UP_ERROR
        node = node_class()
        log_start(node)
        if isinstance(node, ManagedNode):
            node.start_managed(stop)  # autostart: configured and active, as a plain node
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if hasattr(node, "hot"):
            node.hot.serve_clock_of(node)
        settle_garbage_collector()
        if hasattr(node, "run"):
            code = node.run(executor, stop) or 0
        elif hasattr(node, "hot"):
            node.hot.run(executor, stop)
        else:
            while not stop.requested and rclpy.ok():
                executor.spin_once(timeout_sec=poll_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except InvalidParameters as error:  # the user's values: one line naming them, no traceback
        code = refuse_to_start(error, node_class.__name__)
        if isinstance(error, InvalidStartupParameters) and error.node is not node:
            unfinished.append(error.node)
    except Exception as error:  # any other error: where it happened, then one line
        message = f"{node_class.__name__}: {error}"
        traceback.print_exc()
        if node is not None:
            node.get_logger().fatal(message)
        else:
            print(message, file=sys.stderr)
        code = EXIT_START_UP_ERROR
    finally:
        torn_down = close_nodes(
            [node] if node is not None else [], ack_budget_for(stop), unfinished
        )
    return code if torn_down or code else EXIT_START_UP_ERROR


def exit_process(code: int) -> NoReturn:
    """End this node process now with ``code``, skipping the interpreter's and C's exit handlers.

    Called once its nodes are torn down (close_nodes): everything the process owed is written, its
    participant deleted, rclpy's logging finished. What is left to run is exit()'s destruction of
    the libraries' static objects, and there, most likely, Fast DDS 2.14 can crash: its own threads
    outlive them (seen: a controller exited -11 after its summary line and its teardown, dmesg
    showing a segfault at address 0 in libfastrtps.so on one of its threads; faulthandler, switched
    off near the end of Python's finalization, printed nothing). The graph then reports a node that
    failed, and a finished experiment fails with it. os._exit ends the process before that;
    Python's and C's buffers are flushed first. Skipped too: atexit handlers (none of ours; a
    coverage tool's would lose its data).
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # a closed or broken stream: nothing left to save
            stream.flush()
    with contextlib.suppress(Exception):  # no C library to load (not POSIX): no buffers to flush
        ctypes.CDLL(None).fflush(None)
    os._exit(code)


# How long a process that ends waits for its readers to acknowledge what it published. On a stop (a
# signal) every node ends at once and readers that exit are unmatched: a short wait. A run that
# ended by itself (a lockstep simulator, a composed graph) may have a reader far behind: a recorder
# at nice 10 can trail a composed lockstep graph by seconds of wall time at the end of a run, and
# with 0.5 s the bag lost the end of a short run now and then. Readers that keep up acknowledge at
# once.
STOP_ACK_BUDGET_S = 0.5
FINISHED_ACK_BUDGET_S = 5.0


def ack_budget_for(stop: StopFlag) -> float:
    return STOP_ACK_BUDGET_S if stop.requested else FINISHED_ACK_BUDGET_S


def close_nodes(nodes, ack_budget_s: float = STOP_ACK_BUDGET_S, unfinished=()) -> bool:
    """Call each node's ``shutdown()``, then destroy the nodes and shut the context down.

    In between, wait up to ``ack_budget_s`` in all for the readers to acknowledge what was
    published (a process that ends while the middleware still delivers loses its last messages to a
    slower reader, say a recorder). ``unfinished`` nodes (their construction failed, e.g.
    InvalidStartupParameters.node) are only destroyed, with the others.

    A step that raises is printed with its traceback and the rest still runs: one node's failing
    shutdown must not leave another's bag open or the participant alive. Returns whether every step
    went through.
    """
    clean = True

    def attempt(what: str, step) -> None:
        nonlocal clean
        try:
            step()
        except Exception:
            clean = False
            print(f"teardown: {what} failed:", file=sys.stderr)
            traceback.print_exc()

    for node in nodes:
        if hasattr(node, "shutdown"):
            attempt(f"{node.get_name()}.shutdown()", node.shutdown)
    deadline = time.monotonic() + ack_budget_s
    for node in nodes:
        for publisher in contract_publishers(node):
            attempt(
                f"waiting for the readers of {publisher.topic_name}",
                lambda: publisher.wait_for_all_acked(
                    Duration(seconds=max(deadline - time.monotonic(), 0.0))
                ),
            )
    with one_middleware_teardown_at_a_time():
        for node in (*nodes, *unfinished):
            attempt(f"destroying {node.get_name()}", node.destroy_node)
        attempt("shutting rclpy down", rclpy.try_shutdown)
    return clean


# The middleware teardown lock: how long a process waits for it before it tears down anyway (a
# holder stuck for another reason must not keep the rest of the graph alive), and how long it lets
# the previous holder's departure (its endpoints and participant going away) reach it before it
# deletes its own participant.
TEARDOWN_LOCK_WAIT_S = 3.0
TEARDOWN_SETTLE_S = 0.02


def teardown_lock_path() -> str:
    return os.path.join(
        tempfile.gettempdir(),
        f"pam_joint_dds_teardown_domain_{os.environ.get('ROS_DOMAIN_ID', '0')}.lock",
    )


@contextlib.contextmanager
def one_middleware_teardown_at_a_time(wait_s: float = TEARDOWN_LOCK_WAIT_S):
    """Hold this DDS domain's teardown lock while the nodes and the participant are destroyed.

    Fast DDS 2.14 (Jazzy's) can hang for good deleting a participant while one of the participant's
    discovery callbacks is in flight: rmw_destroy_node -> destroy_participant ->
    DomainParticipant::set_listener spins on the steady clock, while the reception thread inside
    DomainParticipantImpl::MyRTPSParticipantListener::onWriterDiscovery (a remote writer removed)
    waits on a mutex for good (seen in gdb on hung nodes; pinning every thread of the process to
    one CPU did not free it; Fast-DDS#6513 reports the same spin). Such callbacks come from the
    other participants' endpoints going away, so when a whole graph stops at once (Ctrl-C to the
    process group, SIGTERM from a process manager) every participant deletes itself in a storm of
    them, and nodes hung in full test suites. One teardown at a time, the others wait with their
    endpoints in place, and the deleting participant has nothing to discover: with this lock, full
    suites run the same way no longer hung.

    A node of another package tearing down at the same moment can still cause it; then the
    bringup's grace period, its stack dump and its kill remain. The lock is a file lock; yields
    whether it was held (False after ``wait_s``).
    """
    try:
        lock_file = open(teardown_lock_path(), "a") if fcntl is not None else None
    except OSError:  # no writable temporary folder, another user's lock file: tear down as before
        lock_file = None
    if lock_file is None:
        yield False
        return
    with lock_file:  # closing it releases the lock
        held = _lock_within(lock_file, wait_s)
        time.sleep(TEARDOWN_SETTLE_S)
        yield held


def _lock_within(lock_file, wait_s: float) -> bool:
    """Lock ``lock_file`` exclusively within ``wait_s``; False if another process kept it."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            fcntl.flock(lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)
