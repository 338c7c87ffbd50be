"""A node given an invalid start-up parameter refuses to start; nodes honour the ROS environment.

Each node kind is started as a process, as the bringup and ``ros2 run`` start it. An invalid value
(out of range, wrong type, a string outside its choices) must end it with exit code 2 and one line
that names the parameter, the value and what is allowed; an integer for a float parameter must be
accepted. The environment tests never start DDS with the discovery range unset: a node is started
with ROS_AUTOMATIC_DISCOVERY_RANGE=OFF (no discovery at all), and run_node with the variable unset
runs with rclpy.init replaced, so that it never reaches the middleware.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pam_joint_control.ros.node_runtime import EXIT_INVALID_PARAMETERS, discovery_in_effect

ROOT = Path(__file__).resolve().parents[2]
# Generous bounds (not timing assertions): a node that hangs instead of refusing fails the test.
EXIT_TIMEOUT_S = 120.0
START_TIMEOUT_S = 120.0

MODULES = {
    "reference_generator": "pam_joint_control.nodes.reference_generator",
    "allocator": "pam_joint_control.nodes.allocator",
    "smc": "pam_joint_control.nodes.muscle_force_controller",
    "plant_simulator": "pam_joint_control.nodes.plant_simulator",
    "recorder": "pam_joint_control.nodes.recorder",
}


def node_command(kind: str, overrides: dict) -> list:
    command = [sys.executable, "-m", MODULES[kind], "--ros-args"]
    for name, value in overrides.items():
        command += ["-p", f"{name}:={value}"]
    return command


def node_env(**changes) -> dict:
    """Return the test session's environment (loopback, its own domain), with ``changes``."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.update(changes)
    return env


# (node kind, overrides, for each invalid parameter the words its line must hold: the parameter
# with the value given, and what is allowed, as declared in schema/node_parameters.py and
# pam_joint_sim/simulator_parameters.py).
INVALID = [
    # Out of range: rate_hz is declared in [1, 10000] Hz.
    ("reference_generator", {"rate_hz": "0.5"}, [("rate_hz=0.5", "[1, 10000] Hz")]),
    # A string outside its choices.
    (
        "allocator",
        {"mode": "torque_only"},
        [("mode='torque_only'", "one of 'torque_stiffness', 'muscle_force'")],
    ),
    # Two at once, both named in the one line: a bool for a float, an int out of its range.
    (
        "smc",
        {"switching_gain": "true", "muscle_index": "3"},
        [
            ("switching_gain=True", "expected float; allowed [0, 1]"),
            ("muscle_index=3", "[1, 2]"),
        ],
    ),
    # A wrong type (a word for a number), and an integer out of a float's range.
    (
        "plant_simulator",
        {"duration_s": "soon", "clock_period_s": "5"},
        [("duration_s='soon'", "expected float"), ("clock_period_s=5.0", "outside [")],
    ),
    ("recorder", {"storage": "zip"}, [("storage='zip'", "one of 'mcap', 'sqlite3'")]),
]


@pytest.mark.parametrize(
    ("kind", "overrides", "expected"), INVALID, ids=[case[0] for case in INVALID]
)
def test_an_invalid_start_up_value_ends_the_node_with_one_line_and_exit_code_2(
    kind, overrides, expected
):
    finished = subprocess.run(
        node_command(kind, overrides),
        cwd=ROOT,
        env=node_env(),
        capture_output=True,
        text=True,
        timeout=EXIT_TIMEOUT_S,
    )
    output = finished.stdout + finished.stderr
    lines = [line for line in output.splitlines() if line.strip()]
    assert finished.returncode == EXIT_INVALID_PARAMETERS, output
    assert len(lines) == 1, output  # no traceback, no start-up log: the node never ran
    for named, allowed in expected:
        assert named in lines[0] and allowed in lines[0], lines[0]
    assert "not starting" in lines[0]
    assert "discovery range" not in output  # log_start comes after a complete construction


def test_a_params_file_is_judged_the_same_way(tmp_path):
    """As the bringup starts nodes: the YAML's integer for a float is valid, its 5 out of range."""
    params = tmp_path / "smc.yaml"
    params.write_text("smc:\n  ros__parameters:\n    time_constant_s: 1\n    switching_gain: 5\n")
    finished = subprocess.run(
        [sys.executable, "-m", MODULES["smc"], "--ros-args", "--params-file", str(params)],
        cwd=ROOT,
        env=node_env(),
        capture_output=True,
        text=True,
        timeout=EXIT_TIMEOUT_S,
    )
    lines = [line for line in (finished.stdout + finished.stderr).splitlines() if line.strip()]
    assert finished.returncode == EXIT_INVALID_PARAMETERS and len(lines) == 1, lines
    assert "switching_gain=5.0 outside [0, 1]" in lines[0]
    assert "time_constant_s" not in lines[0]


def wait_for_line(path: Path, text: str, process, timeout_s: float) -> str:
    """Poll ``path`` (the process's output) until a line holds ``text``; return that line."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for line in path.read_text().splitlines():
            if text in line:
                return line
        assert process.poll() is None, f"exited {process.returncode}:\n{path.read_text()}"
        time.sleep(0.05)
    raise AssertionError(f"no line with {text!r} within {timeout_s} s:\n{path.read_text()}")


@pytest.mark.parametrize(
    ("kind", "overrides"),
    [
        ("plant_simulator", {"duration_s": "1"}),
        ("allocator", {"setpoint_hold_s": "1", "safe_stiffness_nm_per_rad": "3"}),
    ],
    ids=["plant_simulator", "allocator"],
)
def test_an_integer_for_a_float_starts_the_node_and_sigint_ends_it_with_0(
    kind, overrides, tmp_path, ros_domain_id
):
    """With discovery OFF the node meets no one: nothing leaves the process."""
    log = tmp_path / "node.log"
    with log.open("w") as handle:
        process = subprocess.Popen(
            node_command(kind, overrides),
            cwd=ROOT,
            env=node_env(ROS_AUTOMATIC_DISCOVERY_RANGE="OFF"),
            stdout=handle,
            stderr=subprocess.STDOUT,
        )
    try:
        line = wait_for_line(log, "discovery range", process, START_TIMEOUT_S)
        # What it uses: the session's domain, and the range it was given (rcl's name for it).
        assert f"ROS_DOMAIN_ID {ros_domain_id}, discovery range OFF" in line
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=EXIT_TIMEOUT_S) == 0, log.read_text()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    # Accepted as it is, not refused and replaced by the default (an ERROR line, before).
    for level in ("[WARN]", "[ERROR]", "[FATAL]"):
        assert level not in log.read_text(), log.read_text()


# run_node with the discovery variables unset, stopped at rclpy.init (which would start DDS): it
# prints what the environment held when the middleware would have started.
RUN_NODE_WITHOUT_DDS = """
import json, os
from pam_joint_control.ros import node_runtime

assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in os.environ
assert "ROS_LOCALHOST_ONLY" not in os.environ
seen = {}


def init_without_dds(*args, **kwargs):
    seen["discovery_range_at_init"] = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    seen["localhost_only_at_init"] = os.environ.get("ROS_LOCALHOST_ONLY")
    raise RuntimeError("stopped before the middleware")


node_runtime.rclpy.init = init_without_dds


class NeverBuilt:
    def __init__(self):
        raise AssertionError("run_node went past rclpy.init")


seen["code"] = node_runtime.run_node(NeverBuilt, args=[])
seen["discovery_range_after"] = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
print(json.dumps(seen))
"""


def test_run_node_leaves_an_unset_discovery_range_unset():
    env = node_env()
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    env.pop("ROS_LOCALHOST_ONLY", None)
    finished = subprocess.run(
        [sys.executable, "-c", RUN_NODE_WITHOUT_DDS],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=EXIT_TIMEOUT_S,
    )
    assert finished.returncode == 0, finished.stderr
    seen = json.loads(finished.stdout.splitlines()[-1])
    assert seen == {
        "discovery_range_at_init": None,
        "localhost_only_at_init": None,
        "code": 1,  # rclpy.init failed: a start-up error
        "discovery_range_after": None,
    }
    assert "ROS did not start: stopped before the middleware" in finished.stderr


@pytest.mark.parametrize(
    ("environ", "expected"),
    [
        # rcl (Jazzy) rcl_get_automatic_discovery_range: unset or empty is SUBNET.
        ({}, "SUBNET (ROS_AUTOMATIC_DISCOVERY_RANGE unset)"),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": ""}, "SUBNET (ROS_AUTOMATIC_DISCOVERY_RANGE unset)"),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}, "OFF"),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, "SUBNET"),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}, "SYSTEM_DEFAULT"),
        # Case matters; rcl warns "assuming localhost only".
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}, "LOCALHOST (ROS_AUTOMATIC_DISCOVERY_RANGE="),
        # rcl_init: localhost_only enabled wins over the range and the static peers.
        (
            {"ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
            "LOCALHOST (ROS_LOCALHOST_ONLY=1",
        ),
        ({"ROS_LOCALHOST_ONLY": "0"}, "SUBNET (ROS_AUTOMATIC_DISCOVERY_RANGE unset)"),
        (
            {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "192.168.1.7"},
            "LOCALHOST, static peers 192.168.1.7",
        ),
    ],
)
def test_the_start_line_says_the_discovery_range_rcl_derives(environ, expected):
    assert discovery_in_effect(environ).startswith(expected)
