"""What ``ros2 launch pam_joint pam_joint.launch.py`` gives each node: the bringup's own choices.

The launch file (launch/pam_joint.launch.py) calls :func:`node_parameter_files` at launch time,
with the package installed. Its arguments become the bringup's command line, which the bringup
parses and checks as its own (argument_parser, spec_from_arguments: scenario, plant model, every
``--set`` checked against the node's schema), and the bringup writes each node's parameter files
as it does for its own processes (the package YAML, the extra params file, then one file of the
node's scenario overrides and graph values, input_sync included). So a launched graph and a
bringup graph of the same choices run on the same parameters.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from pam_joint_control.graph.bringup import (
    CONTROLLER_NODES,
    CONTROLLERS,
    RECORDER,
    SIMULATOR,
    SIMULATORS,
    Bringup,
    argument_parser,
    node_schema,
    spec_from_arguments,
)

# The launch arguments this module reads, with what an empty value means.
LAUNCH_ARGUMENTS = (
    "namespace",
    "params_file",  # '': the package YAML alone
    "clock_mode",
    "duration_s",
    "scenario",
    "duty_map",  # '': the YAML's (or the scenario's)
    "control_law",  # '': the YAML's (or the scenario's)
    "plant_model",  # '': the params file's plant_model, else physical (the bringup's rule)
    "safe_valve_state",  # '': the YAML's
    "joint_name",  # '': each node's default (the namespace's last part)
    "record",  # '': no recorder
)
SMC_NODES = tuple(name for name, _module in CONTROLLER_NODES if name.startswith("smc_"))


def _yaml_string(text: str) -> str:
    """Return ``text`` as a single-quoted YAML scalar (so 'true' or '1' stays a string)."""
    return "'" + text.replace("'", "''") + "'"


def bringup_argv(arguments: dict) -> list:
    """Return the bringup command line that makes the graph the launch ``arguments`` describe.

    ``arguments`` maps every name of LAUNCH_ARGUMENTS to its (string) value.
    """
    missing = [name for name in LAUNCH_ARGUMENTS if name not in arguments]
    if missing:
        raise ValueError(f"launch arguments missing: {missing}")
    argv = [
        "--clock-mode",
        arguments["clock_mode"],
        "--duration",
        arguments["duration_s"],
        "--scenario",
        arguments["scenario"],
        "--namespace",
        arguments["namespace"],
    ]
    if arguments["params_file"]:
        argv += ["--params-file", arguments["params_file"]]
    for option, name in (
        ("--duty-map", "duty_map"),
        ("--plant-model", "plant_model"),
        ("--safe-valve-state", "safe_valve_state"),
    ):
        if arguments[name]:
            argv += [option, arguments[name]]
    if arguments["control_law"]:
        for node in SMC_NODES:
            argv += ["--set", f"{node}:control_law={arguments['control_law']}"]
    if arguments["joint_name"]:
        for node, _module in (*CONTROLLER_NODES, SIMULATOR):
            if "joint_name" in node_schema(node):
                argv += ["--set", f"{node}:joint_name={_yaml_string(arguments['joint_name'])}"]
    return argv


def _spec(argv: list, record: str, folder: Path):
    """Return the bringup's GraphSpec for ``argv``, or ValueError with the bringup's reason."""
    parser = argument_parser()
    parser.exit_on_error = False
    try:
        parsed = parser.parse_args([*argv, "--log-dir", str(folder)])
        parsed.record = Path(record) if record else None
        return spec_from_arguments(parsed)
    except (SystemExit, argparse.ArgumentError) as error:  # the bringup's refusal
        raise ValueError(f"pam_joint launch arguments refused: {error}") from None


def parameter_files_of(ros_args: list) -> list:
    """Return the ``--params-file`` values of a node's ROS arguments, in order."""
    return [value for flag, value in zip(ros_args, ros_args[1:]) if flag == "--params-file"]


def node_parameter_files(arguments: dict, folder: Path | None = None) -> dict:
    """Return {node name: [parameter files]} for the nodes this graph starts, in start order.

    The recorder first (only when ``record`` is set), the controllers the scenario needs (no
    allocator in open loop), the simulator last. The node-specific files are written to
    ``folder`` (default: a new temporary folder, as launch_ros does with its own). Raises
    ValueError with the bringup's reason for arguments it refuses.
    """
    folder = Path(folder or tempfile.mkdtemp(prefix="pam_joint_launch_"))
    spec = _spec(bringup_argv(arguments), arguments["record"], folder)
    bringup = Bringup(spec)
    (namespace,) = spec.namespaces()
    nodes = [(*RECORDER, bringup.recorder_values(namespace))] if spec.record else []
    nodes += [(name, module, None) for name, module in bringup.controller_nodes()]
    nodes.append((*SIMULATOR, None))
    return {
        name: parameter_files_of(bringup.node_process(name, module, namespace, extra).ros_args)
        for name, module, extra in nodes
    }


# The deployment launch file's arguments: the single-joint file's but clock_mode (real time: the
# layout steps several plants on the wall clock) and joint_name (each joint is named after its
# namespace, joint_<k>), plus how many joints.
DEPLOYMENT_LAUNCH_ARGUMENTS = (
    *(name for name in LAUNCH_ARGUMENTS if name not in ("clock_mode", "joint_name")),
    "joints",
)


def deployment_launch_files(arguments: dict, folder: Path | None = None) -> dict:
    """Return what the deployment launch file starts: the bringup's own ``--deployment`` layout.

    ``{"recorders": {namespace: [parameter files]}, "controllers": NODES.json,
    "plant_simulators": NODES.json}``: one recorder per joint when ``record`` is set (a bag per
    joint, in record/<its namespace>), then the two composed.py processes. Raises ValueError with
    the bringup's reason for arguments it refuses.
    """
    missing = [name for name in DEPLOYMENT_LAUNCH_ARGUMENTS if name not in arguments]
    if missing:
        raise ValueError(f"launch arguments missing: {missing}")
    single = {**arguments, "clock_mode": "realtime", "joint_name": ""}
    argv = [*bringup_argv(single), "--joints", arguments["joints"], "--deployment"]
    folder = Path(folder or tempfile.mkdtemp(prefix="pam_joint_launch_"))
    bringup = Bringup(_spec(argv, arguments["record"], folder))
    recorders = {}
    if bringup.spec.record:
        for namespace in bringup.spec.namespaces():
            process = bringup.node_process(
                *RECORDER, namespace, bringup.recorder_values(namespace)
            )
            recorders[namespace] = parameter_files_of(process.ros_args)
    controllers, plants = bringup.deployment_processes()
    return {
        "recorders": recorders,
        CONTROLLERS: controllers.command[-1],
        SIMULATORS: plants.command[-1],
    }
