"""Graphs for the tests: run one to its end, or hold a lockstep one running to inject faults."""

import signal
import time

from pam_joint_control.graph.bringup import CONTROLLER_NODES, Bringup, GraphSpec


def run_to_end(spec: GraphSpec, timeout_s: float = 120.0) -> dict:
    """Run ``spec`` until its simulator finishes; assert it did and every node exited 0.

    Returns each node's exit code. ``timeout_s`` bounds a hang, it is no pass mark.
    """
    bringup = Bringup(spec)
    try:
        bringup.start()
        deadline = time.monotonic() + timeout_s
        reason = bringup.wait(lambda: time.monotonic() > deadline)
    finally:
        codes = bringup.stop()
    assert reason == "finished", reason
    assert all(code == 0 for code in codes.values()), codes
    return codes


_GRAPHS_STARTED: list = []


def stop_graphs_left_running() -> None:
    """Stop every Graph a test left running (call it from an autouse fixture).

    A test that fails before Graph.finish would leave its graph running, in this session's domain,
    beside the next test's graph (its stamps would reach every graph after it).
    """
    while _GRAPHS_STARTED:
        _GRAPHS_STARTED.pop().bringup.stop()


class Graph:
    """A recorded lockstep graph, each node its own process, running once its first step closed."""

    def __init__(self, tmp_path, duration_s: float, record: bool = True, **spec):
        self.bag = tmp_path / "bag"
        self.bringup = Bringup(
            GraphSpec(
                duration_s=duration_s,
                record=self.bag if record else None,
                log_dir=tmp_path / "logs",
                **spec,
            )
        )
        _GRAPHS_STARTED.append(self)
        self.bringup.start()
        # "stepping started" only says the graph matched: step 0 may be re-sent for seconds while
        # discovery completes, and a fault injected then would never meet a running loop
        self.wait_for_log("plant_simulator", "first lockstep step closed", 60.0)

    def node(self, name: str):
        return [p for p in self.bringup.processes if p.name == name][-1]

    def log(self, name: str) -> str:
        return self.node(name).log_path.read_text(errors="replace")

    def wait_for_log(self, name: str, text: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.log(name):
                return
            time.sleep(0.05)
        raise AssertionError(f"{name} never logged {text!r}: {self.bringup.tail(self.node(name))}")

    def pause(self, name: str, seconds: float) -> None:
        """Stop a node's process (SIGSTOP) for ``seconds``, then let it go on (SIGCONT)."""
        process = self.node(name).process
        process.send_signal(signal.SIGSTOP)
        time.sleep(seconds)
        process.send_signal(signal.SIGCONT)

    def restart(self, name: str) -> None:
        module = dict(CONTROLLER_NODES)[name]
        self.bringup._launch(self.bringup.node_process(name, module, "/"))

    def finish(self, timeout_s: float = 120.0) -> dict:
        simulator = self.node("plant_simulator")
        try:
            assert simulator.process.wait(timeout=timeout_s) == 0, self.bringup.tail(simulator)
        finally:
            codes = self.bringup.stop()
        return codes
