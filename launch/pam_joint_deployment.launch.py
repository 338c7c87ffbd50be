"""Launch the layout a robot runs: every joint's controllers in one process, every plant in one.

Usage: `ros2 launch pam_joint pam_joint_deployment.launch.py joints:=3 record:=/tmp/bags`
(`--show-args` lists every argument with its choices).

The bringup's `--deployment` layout, on the wall clock at 1 kHz: joints joint_1 ... joint_<N>
(under `namespace` if set), each with its reference generator, allocator and both smc, all in one
process (`composed`, pam_joint_control/graph/composed.py), and the N plant simulators in another,
stepped on one grid as one valve driver serves every joint. The processes, their nodes and every
node's parameter files are the bringup's own for the same choices
(pam_joint_control/graph/launch_parameters.py, called at launch time). With `record` set, one
recorder per joint starts first (a bag per joint: record/joint_1, or record/arm_joint_1 under
namespace arm), and the simulators once every recorder says it matched every controller
publisher. The launch shuts down when the simulators' process ends (a run of duration_s) or a
recorder does. Without ros2 launch:
`python -m pam_joint_control.graph.bringup --deployment --joints N --clock-mode realtime`.
"""

from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit, OnProcessIO
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "pam_joint"

# (name, default, choices or None for any, description), as in pam_joint.launch.py.
ARGUMENTS = (
    ("joints", "2", None, "how many joints: joint_1 ... joint_<N>"),
    ("namespace", "", None, "namespace the joints' namespaces go under"),
    (
        "params_file",
        "",
        None,
        "extra parameter YAML after the package's, e.g. identified controller parameters; "
        "later files win",
    ),
    ("duration_s", "0.0", None, "seconds of wall clock (0: until stopped)"),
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
        "the experiment of every joint (pam_joint_control/schema/scenarios.py)",
    ),
    ("duty_map", "", ("", "averaging", "paper"), "duty map of every smc ('': the YAML's)"),
    (
        "control_law",
        "",
        ("", "sliding_mode", "pid", "paper_sliding_mode", "open_loop"),
        "control law of every smc ('': the YAML's or the scenario's)",
    ),
    (
        "plant_model",
        "",
        ("", "ideal", "physical"),
        "the simulators' plant ('': params_file's plant_model, else physical)",
    ),
    (
        "safe_valve_state",
        "",
        ("", "vent", "hold"),
        "the simulators' valves without commands and on a stop ('': the YAML's, vent)",
    ),
    ("record", "", None, "folder of one bag per joint ('': no recording)"),
)
COMPOSED_EXECUTABLE = "composed"
CONTROLLERS = "controllers"
SIMULATORS = "plant_simulators"
RECORDER = "recorder"
# What the recorder logs once every awaited publisher matched (nodes/recorder.py).
RECORDER_READY = "publishers matched"


def _start_when_every_recorder_is_ready(recorders, simulators):
    """Return the handlers that start ``simulators`` once each recorder logged RECORDER_READY."""
    waiting = {id(recorder) for recorder in recorders}
    tails = {}

    def on_output(recorder):
        def handle(event):
            if id(recorder) not in waiting:
                return None
            # A line may come in two chunks: keep the end of the previous one.
            text = tails.get(id(recorder), "") + event.text.decode(errors="replace")
            tails[id(recorder)] = text[-len(RECORDER_READY) :]
            if RECORDER_READY not in text:
                return None
            waiting.discard(id(recorder))
            return None if waiting else [simulators]

        return handle

    return [
        RegisterEventHandler(
            OnProcessIO(
                target_action=recorder,
                on_stdout=on_output(recorder),
                on_stderr=on_output(recorder),
            )
        )
        for recorder in recorders
    ]


def _shutdown_when_exits(node, reason: str):
    return RegisterEventHandler(
        OnProcessExit(target_action=node, on_exit=[EmitEvent(event=Shutdown(reason=reason))])
    )


def _graph(context):
    """Return the layout's actions for the arguments' values (at launch: the package is there)."""
    from pam_joint_control.graph.launch_parameters import deployment_launch_files

    arguments = {name: LaunchConfiguration(name).perform(context) for name, *_ in ARGUMENTS}
    files = deployment_launch_files(arguments)
    recorders = [
        Node(
            package=PACKAGE,
            executable=RECORDER,
            name=RECORDER,
            namespace=namespace,
            parameters=parameter_files,
            output="screen",
        )
        for namespace, parameter_files in files["recorders"].items()
    ]
    controllers, simulators = (
        Node(
            package=PACKAGE,
            executable=COMPOSED_EXECUTABLE,
            name=process,
            arguments=[files[process]],
            output="screen",
        )
        for process in (CONTROLLERS, SIMULATORS)
    )
    actions = [*recorders, controllers]
    actions.append(_shutdown_when_exits(simulators, "the plant simulators ended"))
    for recorder in recorders:
        actions.append(_shutdown_when_exits(recorder, "a recorder ended"))
    if recorders:
        actions += _start_when_every_recorder_is_ready(recorders, simulators)
    else:
        actions.append(simulators)
    return actions


def generate_launch_description():
    declared = [
        DeclareLaunchArgument(name, default_value=default, choices=list(choices), description=text)
        if choices
        else DeclareLaunchArgument(name, default_value=default, description=text)
        for name, default, choices, text in ARGUMENTS
    ]
    return LaunchDescription([*declared, OpaqueFunction(function=_graph)])
