"""Run a whole graph to its end from a test: start, wait for the simulator to finish, stop."""

import time

from pam_joint_control.graph.bringup import Bringup, GraphSpec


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
