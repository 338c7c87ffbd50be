"""Launch one pam_joint graph with a full ROS 2 install: the bringup's graph, one process a node.

Usage: `ros2 launch pam_joint pam_joint.launch.py scenario:=fig6_force record:=/tmp/bag`
(`--show-args` lists every argument with its choices).

Every graph choice of `python -m pam_joint_control.graph.bringup` is an argument here, with the
same choices (test/unit/test_packaging.py checks them against the bringup's argument_parser);
control_law and joint_name stand for the bringup's `--set smc_i:control_law=...` and
`--set <node>:joint_name=...`. The parameters each node gets are the bringup's own for the same
choices (pam_joint_control/graph/launch_parameters.py, called at launch time): the package YAML,
params_file, then the scenario's overrides and the graph's values (use_sim_time and input_sync
exact in lockstep, latest in real time; the simulator's subscriber counts). As the bringup does,
the recorder (with record set) starts first, the controllers next, and the plant simulator once
the recorder says it matched every controller publisher (volatile topics: what is sent before a
reader matched is lost to it). The graph shuts down when the simulator ends (a lockstep run of
duration_s) or the recorder does. The ROS-free equivalent, as on the project's own machines:
`python -m pam_joint_control.graph.bringup`.
"""

from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit, OnProcessIO
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "pam_joint"

# (name, default, choices or None for any, description). An empty default leaves the choice to
# the YAMLs and the scenario, as the bringup's option left out does.
ARGUMENTS = (
    ("namespace", "", None, "namespace of the joint (one joint per namespace)"),
    (
        "params_file",
        "",
        None,
        "extra parameter YAML after the package's, e.g. identified controller parameters; "
        "later files win",
    ),
    (
        "clock_mode",
        "lockstep",
        ("lockstep", "realtime"),
        "lockstep: the simulator owns /clock and waits for every step's duties (input_sync "
        "exact); realtime: wall clock, the newest inputs (input_sync latest)",
    ),
    ("duration_s", "0.0", None, "simulated seconds (0: until stopped)"),
    (
        "scenario",
        "fig7_torque_stiffness",
        (
            "fig5_identification",
            "fig6_force",
            "fig7_torque_stiffness",
            "impedance_stiffness",
            "impedance_tracking",
            "static_calibration",
            "stiffness_rig",
        ),
        "the experiment (pam_joint_control/schema/scenarios.py)",
    ),
    ("duty_map", "", ("", "averaging", "paper"), "duty map of both smc ('': the YAML's)"),
    (
        "control_law",
        "",
        ("", "sliding_mode", "pid", "paper_sliding_mode", "open_loop"),
        "control law of both smc ('': the YAML's or the scenario's)",
    ),
    (
        "plant_model",
        "",
        ("", "ideal", "physical"),
        "the simulator's plant ('': params_file's plant_model, else physical)",
    ),
    (
        "safe_valve_state",
        "",
        ("", "vent", "hold"),
        "the simulator's valves without commands and on a stop ('': the YAML's, vent)",
    ),
    (
        "joint_name",
        "",
        None,
        "this joint's name in sensor_msgs/JointState ('': the namespace's last part)",
    ),
    ("record", "", None, "bag folder to record every topic to ('': no recording)"),
)

# The graph's nodes in start order: (node name, executable). The bringup's nodes (CONTROLLER_NODES,
# SIMULATOR, RECORDER); a scenario that needs no allocator (open loop) starts none.
NODES = (
    ("recorder", "recorder"),
    ("reference_generator", "reference_generator"),
    ("allocator", "allocator"),
    ("smc_1", "smc"),
    ("smc_2", "smc"),
    ("plant_simulator", "plant_simulator"),
)
SIMULATOR = "plant_simulator"
RECORDER = "recorder"
# What the recorder logs once every awaited publisher matched (nodes/recorder.py).
RECORDER_READY = "publishers matched"


def _start_on_recorder_ready(recorder, simulator):
    """Return the handler that starts ``simulator`` once ``recorder`` logs RECORDER_READY."""
    state = {"tail": "", "started": False}

    def on_output(event):
        if state["started"]:
            return None
        # A line may come in two chunks: keep the end of the previous one.
        text = state["tail"] + event.text.decode(errors="replace")
        state["tail"] = text[-len(RECORDER_READY) :]
        if RECORDER_READY not in text:
            return None
        state["started"] = True
        return [simulator]

    return RegisterEventHandler(
        OnProcessIO(target_action=recorder, on_stdout=on_output, on_stderr=on_output)
    )


def _shutdown_when_exits(node, reason: str):
    return RegisterEventHandler(
        OnProcessExit(target_action=node, on_exit=[EmitEvent(event=Shutdown(reason=reason))])
    )


def _graph(context):
    """Return the graph's actions for the arguments' values (launch time: the package is there)."""
    from pam_joint_control.graph.launch_parameters import node_parameter_files

    arguments = {name: LaunchConfiguration(name).perform(context) for name, *_ in ARGUMENTS}
    parameter_files = node_parameter_files(arguments)
    nodes = {
        name: Node(
            package=PACKAGE,
            executable=executable,
            name=name,
            namespace=arguments["namespace"],
            parameters=parameter_files[name],
            output="screen",
        )
        for name, executable in NODES
        if name in parameter_files
    }
    simulator = nodes.pop(SIMULATOR)
    actions = list(nodes.values())
    actions.append(_shutdown_when_exits(simulator, "the plant simulator ended"))
    if RECORDER in nodes:
        actions.append(_shutdown_when_exits(nodes[RECORDER], "the recorder ended"))
        actions.append(_start_on_recorder_ready(nodes[RECORDER], simulator))
    else:
        actions.append(simulator)
    return actions


def generate_launch_description():
    declared = [
        DeclareLaunchArgument(
            name, default_value=default, choices=list(choices), description=text
        )
        if choices
        else DeclareLaunchArgument(name, default_value=default, description=text)
        for name, default, choices, text in ARGUMENTS
    ]
    return LaunchDescription([*declared, OpaqueFunction(function=_graph)])
