"""The recorder under a 1 kHz publisher: stopped mid-run, it loses nothing sent before.

It is stopped by SIGINT or SIGTERM. "In flight" is bounded at 50 ms: every message published more
than 50 ms before the signal must be in the bag; those published later may or may not be.
"""

import json
import signal
import subprocess
import sys
import time

import pytest

from pam_joint_control.analysis.bag_reader import read_bag

IN_FLIGHT_S = 0.050
NAMESPACE = "/recorder_test"

PUBLISHER = (
    r"""
import json, sys, time
import rclpy
from rclpy.node import Node
from pam_joint_msgs_py import qos
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import JOINT_SETPOINT
rclpy.init(args=["--ros-args", "-r", "__ns:=%s"])
node = Node("test_publisher")
publisher = create_publisher(node, JOINT_SETPOINT)
while publisher.get_subscription_count() == 0:
    time.sleep(0.01)
print("publishing", flush=True)
sent = []
start = time.monotonic()
next_due = start
while time.monotonic() - start < float(sys.argv[1]):
    index = len(sent)
    publisher.publish(JOINT_SETPOINT.layout.serialize("""
    r"""index * 1_000_000, (float(index), 0.0, 0.0, 0.0)))
    sent.append(time.time_ns())
    next_due += 0.001
    time.sleep(max(0.0, next_due - time.monotonic()))
open(sys.argv[2], "w").write(json.dumps(sent))
node.destroy_node()
rclpy.shutdown()
""" % NAMESPACE
)


def _recorder(bag, *extra):
    command = [
        sys.executable,
        "-m",
        "pam_joint_control.nodes.recorder",
        "--ros-args",
        "-r",
        f"__ns:={NAMESPACE}",
        "-p",
        f"bag_path:={bag}",
        "-p",
        "topics:=joint_setpoint",
        *extra,
    ]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_stopped_mid_run_the_bag_holds_everything_sent_before(tmp_path, signum):
    bag = tmp_path / "bag"
    recorder = _recorder(bag)
    publisher = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, "4.0", str(tmp_path / "sent.json")],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert publisher.stdout.readline().strip() == "publishing"  # matched with the recorder
    time.sleep(2.0)  # 2 s of the 4 s of 1 kHz publishing
    signalled_ns = time.time_ns()
    recorder.send_signal(signum)
    # How fast it stops is the bringup's grace period's business (and the bench's), not a pass
    # mark here: on a loaded machine the drain alone can take a second or more.
    output, _ = recorder.communicate(timeout=30)
    assert publisher.wait(timeout=30) == 0
    assert recorder.returncode == 0, output
    assert "recorder: closed" in output

    sent = json.loads((tmp_path / "sent.json").read_text())
    before = [i for i, t in enumerate(sent) if t < signalled_ns - IN_FLIGHT_S * 1e9]
    assert len(before) > 1000  # the signal really came mid-run
    recorded = read_bag(bag).series(f"{NAMESPACE}/joint_setpoint")
    indices = set(recorded.column("torque_nm").astype(int))
    missing = [i for i in before if i not in indices]
    assert missing == [], (
        f"{len(missing)} of {len(before)} messages sent before the signal are missing"
    )


def test_refuses_to_overwrite_unless_told(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    recorder = _recorder(bag)
    output, _ = recorder.communicate(timeout=30)
    assert recorder.returncode != 0 and "exists" in output and "overwrite:=true" in output
    recorder = _recorder(bag, "-p", "overwrite:=true", "-p", "storage:=sqlite3")
    for line in recorder.stdout:  # the bag is open once it says so
        if "recording 1 topics" in line:
            break
    recorder.send_signal(signal.SIGINT)
    output, _ = recorder.communicate(timeout=10)
    assert recorder.returncode == 0, output
    assert read_bag(bag, ["joint_setpoint"]).storage == "sqlite3"
