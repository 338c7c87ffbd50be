"""The recorder under a 1 kHz publisher: stopped mid-run, it loses nothing sent before.

It is stopped by SIGINT or SIGTERM. "In flight" is bounded at 50 ms: every message published more
than 50 ms before the signal must be in the bag; those published later may or may not be.
"""

import json
import signal
import subprocess
import sys
import time

import numpy as np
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
profile = qos.CONTROL
if len(sys.argv) > 3:   # a writer history this deep: a reader that falls further behind loses
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    profile = QoSProfile(depth=int(sys.argv[3]), reliability=ReliabilityPolicy.RELIABLE)
publisher = create_publisher(node, JOINT_SETPOINT, profile)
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


def test_messages_lost_on_purpose_are_counted_as_sequence_gaps(tmp_path):
    """A writer that keeps 5 messages, at 1 kHz, and the recorder stopped (SIGSTOP) for 3 s.

    The writer overwrites what the stopped reader has not taken, so messages are lost on purpose;
    every message between the first and the last one recorded is then either in the bag or
    counted as a sequence gap, and the bag's own are in order.
    """
    bag = tmp_path / "bag"
    recorder = _recorder(bag)
    publisher = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, "5.0", str(tmp_path / "sent.json"), "5"],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert publisher.stdout.readline().strip() == "publishing"  # matched with the recorder
    time.sleep(0.5)  # some recorded first (not a synchronisation)
    recorder.send_signal(signal.SIGSTOP)
    time.sleep(3.0)  # 3000 messages for a writer that keeps five
    recorder.send_signal(signal.SIGCONT)
    assert publisher.wait(timeout=30) == 0
    recorder.send_signal(signal.SIGINT)
    output, _ = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, output
    (closed,) = [line for line in output.splitlines() if line.startswith("recorder: closed")]
    gaps = int(closed.split(" messages, ")[1].split(" sequence gaps")[0])
    indices = read_bag(bag).series(f"{NAMESPACE}/joint_setpoint").column("torque_nm").astype(int)
    assert (np.diff(indices) > 0).all()
    assert gaps >= 500, closed  # more than the transport buffers hold
    # Between the first and the last recorded (a loaded machine may lose some before the first
    # too, where no number before it says so), each is in the bag or counted.
    assert indices.size + gaps == indices[-1] - indices[0] + 1, (indices.size, gaps, indices[-1])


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
