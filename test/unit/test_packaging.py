"""Packaging checked against the code: package.xml's dependencies, and the launch file's graph.

package.xml must declare the rosdep key of every package the installed code imports (the imports
found with ast, functions included); the launch file (read as data: `launch` is not installable
here) must offer every graph choice of the bringup with the bringup's choices, start the
bringup's nodes with the recorder first, and its nodes get the bringup's parameters.
"""

import ast
import json
import os
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest
from ruamel.yaml import YAML

from pam_joint_control.graph import launch_parameters
from pam_joint_control.graph.bringup import (
    CONTROLLER_NODES,
    CONTROLLERS,
    RECORDER,
    SIMULATOR,
    SIMULATORS,
    argument_parser,
)
from pam_joint_control.schema.node_parameters import SMC

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("pam_joint_control", "pam_joint_sim", "pam_joint_msgs_py")
LAUNCH_FILE = ROOT / "launch" / "pam_joint.launch.py"
DEPLOYMENT_LAUNCH_FILE = ROOT / "launch" / "pam_joint_deployment.launch.py"

# Top-level import name -> rosdep key, for what is not a ROS package of the same name.
ROSDEP_KEY_OF_LIBRARY = {
    "numpy": "python3-numpy",
    "numba": "python3-numba",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "joblib": "python3-joblib",
    "ruamel": "python3-ruamel.yaml",
    "rosbags": "python3-rosbags-pip",
    "scipy": "python3-scipy",
    "pytest": "python3-pytest",
    "hypothesis": "python3-hypothesis",
    "psutil": "python3-psutil",
}
# ROS packages, imported by their own name (the rosdep key is the name).
ROS_PACKAGES = {
    "rclpy",
    "rcl_interfaces",
    "std_msgs",
    "sensor_msgs",
    "rosgraph_msgs",
    "diagnostic_msgs",
    "trajectory_msgs",
    "lifecycle_msgs",
    "builtin_interfaces",
    "launch",
    "launch_ros",
    "ament_index_python",
}
# Imports package.xml leaves out on purpose, with the reason.
NOT_DECLARED = {
    "distributed": "optional: only with --scheduler tcp://HOST:PORT (experiments/batch_jobs.py), "
    "a Dask cluster the user brings",
    "mcap": "tests only, pip only (setup.py extras 'test'): no rosdep key",
    "mcap_ros2": "tests only, pip only (setup.py extras 'test'): no rosdep key",
}
# Folders whose imports are not runtime dependencies, with the reason.
NOT_RUNTIME = {
    "pam_joint_control/bench": "benchmarks (make bench), run from the source tree with "
    "requirements-bench.txt",
}
# Declared without an import, with the reason.
DECLARED_WITHOUT_IMPORT = {"ros2launch": "the `ros2 launch` command the launch file is for"}


def _top_level_imports(path: Path) -> set:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return {
        name
        for name in names
        if name not in sys.stdlib_module_names and not name.startswith("pam_joint")
    }


def _imports_under(paths) -> dict:
    """Return {top-level import: [files importing it]} of the third-party imports of ``paths``."""
    found = {}
    for path in paths:
        for name in _top_level_imports(path):
            found.setdefault(name, []).append(str(path.relative_to(ROOT)))
    return found


def _rosdep_keys(imports: dict) -> set:
    unknown = {
        name: files
        for name, files in imports.items()
        if not (name in ROS_PACKAGES or name in ROSDEP_KEY_OF_LIBRARY or name in NOT_DECLARED)
    }
    assert not unknown, f"imports without a rosdep key here (add one, or a reason): {unknown}"
    return {
        name if name in ROS_PACKAGES else ROSDEP_KEY_OF_LIBRARY[name]
        for name in imports
        if name not in NOT_DECLARED
    }


def _declared(tag: str) -> set:
    root = ElementTree.parse(ROOT / "package.xml").getroot()
    return {element.text.strip() for element in root.iter(tag)}


def _runtime_sources() -> list:
    sources = [LAUNCH_FILE]
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            relative = path.relative_to(ROOT).as_posix()
            if not any(relative.startswith(folder + "/") for folder in NOT_RUNTIME):
                sources.append(path)
    return sources


def test_package_xml_declares_every_runtime_import_and_nothing_else():
    required = _rosdep_keys(_imports_under(_runtime_sources()))
    declared = _declared("exec_depend") | _declared("depend")
    assert required - declared == set(), "runtime imports package.xml does not declare"
    stale = declared - required - set(DECLARED_WITHOUT_IMPORT)
    assert stale == set(), "declared, but nothing installed imports it"


def test_package_xml_declares_what_the_tests_import():
    sources = list((ROOT / "test").rglob("*.py"))
    tests = _imports_under(sources)
    for own in {path.stem for path in sources}:  # conftest.py and the tests' helper modules
        tests.pop(own, None)
    runtime = _rosdep_keys(_imports_under(_runtime_sources()))
    bench = _rosdep_keys(
        _imports_under(path for folder in NOT_RUNTIME for path in (ROOT / folder).rglob("*.py"))
    )
    needed = _rosdep_keys(tests) - runtime
    assert needed - _declared("test_depend") == set()
    # What only the benchmarks need is no dependency of the package, but a test may use it.
    assert (_declared("test_depend") - needed) & (bench - runtime) == set()


def test_the_known_gap_of_the_issue_is_closed():
    """diagnostic_msgs (every node's /diagnostics) was missing from package.xml."""
    assert "diagnostic_msgs" in _declared("exec_depend")


# --- the launch file, read as data ------------------------------------------------------------


def _launch_module(path: Path = LAUNCH_FILE) -> ast.Module:
    return ast.parse(path.read_text())


def _launch_constant(name: str, path: Path = LAUNCH_FILE):
    for node in _launch_module(path).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(target, ast.Name) and target.id == name for target in node.targets
        ):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{path.name} defines no {name}")


def _launch_arguments(path: Path = LAUNCH_FILE) -> dict:
    """Return {name: (default, choices or None)} of a launch file's ARGUMENTS."""
    return {
        name: (default, tuple(choices) if choices else None)
        for name, default, choices, _description in _launch_constant("ARGUMENTS", path)
    }


# The bringup's option (argparse dest) each launch argument stands for.
BRINGUP_OPTION_OF_ARGUMENT = {
    "namespace": "namespace",
    "params_file": "params_file",
    "clock_mode": "clock_mode",
    "duration_s": "duration",
    "scenario": "scenario",
    "duty_map": "duty_map",
    "plant_model": "plant_model",
    "safe_valve_state": "safe_valve_state",
}
# Bringup options the launch file does not offer, with the reason.
NOT_IN_LAUNCH = {
    "help": "argparse's",
    "config": "params_file layers over the package YAML, as --params-file does",
    "joints": "one joint per launch; several in pam_joint_deployment.launch.py",
    "log_dir": "ros2 launch keeps its own logs",
    "set": "per-node values go in params_file; control_law and joint_name are arguments",
    "on_node_exit": "the launch ends with the simulator; respawning is the launch user's choice",
    "composed": "one process per node, as ros2 launch starts them",
    "composed_controllers": "one process per node, as ros2 launch starts them",
    "deployment": "pam_joint_deployment.launch.py starts that layout",
    "shared_joint_states": "several joints on one /joint_states: several launches with remaps",
}


def _bringup_options() -> dict:
    return {action.dest: action for action in argument_parser()._actions}


def test_every_graph_choice_of_the_bringup_is_a_launch_argument_with_its_choices():
    arguments = _launch_arguments()
    options = _bringup_options()
    unaccounted = set(options) - set(BRINGUP_OPTION_OF_ARGUMENT.values()) - set(NOT_IN_LAUNCH)
    assert unaccounted == set(), "bringup options neither in the launch file nor excluded"
    for argument, dest in BRINGUP_OPTION_OF_ARGUMENT.items():
        option = options[dest]
        default, choices = arguments[argument]
        if option.default is None or option.default == "":
            assert default == "", argument  # left out: the YAMLs' and the scenario's choice
        elif isinstance(option.default, float):
            assert float(default) == option.default, argument
        else:
            assert default == option.default, argument
        if option.choices is None:
            assert choices is None, argument
        else:
            allowed = tuple(option.choices)
            if option.default is None:
                allowed = ("", *allowed)
            assert sorted(choices) == sorted(allowed), argument
            assert default in choices


def test_the_launch_only_arguments():
    arguments = _launch_arguments()
    assert arguments["control_law"] == ("", ("", *SMC.specs["control_law"].choices))
    assert arguments["joint_name"] == ("", None)
    assert arguments["record"] == ("", None)  # '': no recorder
    # The helper reads exactly the launch file's arguments.
    assert set(arguments) == set(launch_parameters.LAUNCH_ARGUMENTS)


def _console_scripts() -> dict:
    """Return {executable: module} of setup.py's console_scripts."""
    setup = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(setup):
        if isinstance(node, ast.keyword) and node.arg == "entry_points":
            entries = ast.literal_eval(node.value)["console_scripts"]
            return {
                entry.split("=")[0].strip(): entry.split("=")[1].strip().split(":")[0]
                for entry in entries
            }
    raise AssertionError("setup.py has no console_scripts")


def test_the_launch_file_starts_the_bringup_s_nodes_recorder_first():
    nodes = _launch_constant("NODES")
    names = [name for name, _executable in nodes]
    assert names == [RECORDER[0], *(name for name, _ in CONTROLLER_NODES), SIMULATOR[0]]
    modules = dict((*CONTROLLER_NODES, SIMULATOR, RECORDER))
    scripts = _console_scripts()
    for name, executable in nodes:
        assert scripts[executable] == modules[name], name
    assert _launch_constant("SIMULATOR") == SIMULATOR[0]
    assert _launch_constant("RECORDER") == RECORDER[0]


def test_the_simulator_waits_for_the_recorder_s_own_log_line():
    ready = _launch_constant("RECORDER_READY")
    recorder_source = (ROOT / "pam_joint_control" / "nodes" / "recorder.py").read_text()
    assert ready and ready in recorder_source
    calls = {
        node.func.id
        for node in ast.walk(_launch_module())
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
    }
    assert {"node_parameter_files", "_start_on_recorder_ready", "OpaqueFunction"} <= calls


def test_the_launch_files_import_only_launch_and_the_package():
    assert _top_level_imports(LAUNCH_FILE) == {"launch", "launch_ros"}
    assert _top_level_imports(DEPLOYMENT_LAUNCH_FILE) == {"launch", "launch_ros"}


# --- what the launch file gives each node: the bringup's parameters ---------------------------


def _arguments(**values) -> dict:
    arguments = {name: default for name, (default, _) in _launch_arguments().items()}
    arguments.update(values)
    return arguments


def _node_values(files: list, node: str) -> dict:
    """Return the values the files set for ``node``, later files winning (as rcl does)."""
    values = {}
    for path in files:
        sections = YAML(typ="safe").load(Path(path).read_text())
        for key in ("/**", f"/**/{node}"):
            values.update((sections.get(key) or {}).get("ros__parameters", {}))
    return values


def test_a_recorded_open_loop_scenario_starts_no_allocator_and_the_recorder_first(tmp_path):
    files = launch_parameters.node_parameter_files(
        _arguments(scenario="fig5_identification", record=str(tmp_path / "bag")), tmp_path
    )
    assert list(files) == ["recorder", "reference_generator", "smc_1", "smc_2", "plant_simulator"]
    recorder = _node_values(files["recorder"], "recorder")
    assert recorder["bag_path"] == str(tmp_path / "bag")
    assert set(recorder["wait_for_publishers"].split(",")) == {
        f"muscle_{i}/{leaf}" for i in (1, 2) for leaf in ("excitation", "valve_duty")
    }
    # The scenario's overrides reach the nodes (schema/scenarios.py's fig5_identification).
    assert _node_values(files["smc_1"], "smc_1")["control_law"] == "open_loop"
    assert _node_values(files["reference_generator"], "reference_generator")["mode"] == "open_loop"
    simulator = _node_values(files["plant_simulator"], "plant_simulator")
    assert simulator["joint_locked"] is True
    assert simulator["min_subscribers"] == 2  # the smc and the recorder


def test_lockstep_pairs_by_stamp_and_real_time_does_not(tmp_path):
    for clock_mode, exact in (("lockstep", True), ("realtime", False)):
        files = launch_parameters.node_parameter_files(
            _arguments(clock_mode=clock_mode, duration_s="2.5"), tmp_path / clock_mode
        )
        assert "recorder" not in files
        assert list(files)[-1] == "plant_simulator"
        for name, _module in CONTROLLER_NODES:
            values = _node_values(files[name], name)
            assert values["use_sim_time"] is exact, name
            assert (values.get("input_sync", "latest") == "exact") is exact, name
        simulator = _node_values(files["plant_simulator"], "plant_simulator")
        assert simulator["clock_mode"] == clock_mode
        assert simulator["duration_s"] == 2.5


def test_the_choices_reach_their_nodes(tmp_path):
    params_file = tmp_path / "extra.yaml"
    params_file.write_text("/**/smc_1:\n  ros__parameters:\n    switching_gain: 0.2\n")
    files = launch_parameters.node_parameter_files(
        _arguments(
            control_law="pid",
            joint_name="true",  # a name YAML would read as a bool
            plant_model="ideal",
            safe_valve_state="hold",
            duty_map="paper",
            params_file=str(params_file),
        ),
        tmp_path / "files",
    )
    assert files["smc_1"][:2] == [str(ROOT / "config" / "pam_joint.yaml"), str(params_file)]
    for smc in ("smc_1", "smc_2"):
        values = _node_values(files[smc], smc)
        assert values["control_law"] == "pid" and values["duty_map"] == "paper"
    assert _node_values(files["smc_1"], "smc_1")["switching_gain"] == 0.2
    for name in ("reference_generator", "allocator", "smc_1", "smc_2", "plant_simulator"):
        assert _node_values(files[name], name)["joint_name"] == "true", name
    simulator = _node_values(files["plant_simulator"], "plant_simulator")
    assert simulator["plant_model"] == "ideal" and simulator["safe_valve_state"] == "hold"


def test_the_plant_model_left_out_is_the_bringup_s_physical(tmp_path):
    files = launch_parameters.node_parameter_files(_arguments(), tmp_path)
    assert _node_values(files["plant_simulator"], "plant_simulator")["plant_model"] == "physical"


@pytest.mark.parametrize(
    "values, named",
    [({"control_law": "bogus"}, "bogus"), ({"scenario": "nope"}, "nope")],
)
def test_arguments_the_bringup_refuses_are_refused_with_its_reason(tmp_path, values, named):
    with pytest.raises(ValueError, match=named):
        launch_parameters.node_parameter_files(_arguments(**values), tmp_path)


def test_the_launch_leaves_the_users_discovery_environment_alone(tmp_path, monkeypatch):
    """Launched nodes inherit the launch process's environment: it must stay the user's."""
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    launch_parameters.node_parameter_files(_arguments(), tmp_path)
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in os.environ
    assert "ROS_LOCALHOST_ONLY" not in os.environ


# --- the deployment launch file: the bringup's --deployment layout ----------------------------


def test_the_deployment_launch_offers_the_single_joint_choices_but_the_clock_and_the_name():
    deployment = _launch_arguments(DEPLOYMENT_LAUNCH_FILE)
    single = _launch_arguments()
    assert set(deployment) == set(launch_parameters.DEPLOYMENT_LAUNCH_ARGUMENTS)
    assert set(deployment) == set(single) - {"clock_mode", "joint_name"} | {"joints"}
    for name in set(deployment) & set(single):
        assert deployment[name] == single[name], name  # the choices checked above for the bringup


def test_the_deployment_launch_starts_the_bringup_s_two_processes():
    constant = {
        name: _launch_constant(name, DEPLOYMENT_LAUNCH_FILE)
        for name in ("COMPOSED_EXECUTABLE", "CONTROLLERS", "SIMULATORS", "RECORDER")
    }
    scripts = _console_scripts()
    assert scripts[constant["COMPOSED_EXECUTABLE"]] == "pam_joint_control.graph.composed"
    assert scripts[constant["RECORDER"]] == RECORDER[1]
    assert (constant["CONTROLLERS"], constant["SIMULATORS"]) == (CONTROLLERS, SIMULATORS)
    recorder_source = (ROOT / "pam_joint_control" / "nodes" / "recorder.py").read_text()
    assert _launch_constant("RECORDER_READY", DEPLOYMENT_LAUNCH_FILE) in recorder_source
    calls = {
        node.func.id
        for node in ast.walk(_launch_module(DEPLOYMENT_LAUNCH_FILE))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
    }
    assert {"deployment_launch_files", "_start_when_every_recorder_is_ready"} <= calls


def _deployment_arguments(**values) -> dict:
    arguments = {
        name: default for name, (default, _) in _launch_arguments(DEPLOYMENT_LAUNCH_FILE).items()
    }
    arguments.update(values)
    return arguments


def test_the_deployment_launch_gives_every_joint_its_nodes_in_two_processes(tmp_path):
    files = launch_parameters.deployment_launch_files(
        _deployment_arguments(joints="3", namespace="arm", record=str(tmp_path / "bags")),
        tmp_path / "files",
    )
    namespaces = ["/arm/joint_1", "/arm/joint_2", "/arm/joint_3"]
    assert list(files["recorders"]) == namespaces
    for namespace, recorder in files["recorders"].items():
        values = _node_values(recorder, "recorder")
        assert values["bag_path"] == str(tmp_path / "bags" / namespace[1:].replace("/", "_"))
    controllers = json.loads(Path(files[CONTROLLERS]).read_text())
    plants = json.loads(Path(files[SIMULATORS]).read_text())
    named = [f"__node:={name}" for name, _module in CONTROLLER_NODES]
    assert [(e["ros_args"][2], e["ros_args"][4]) for e in controllers] == [
        (node, f"__ns:={namespace}") for namespace in namespaces for node in named
    ]
    assert [e["module"] for e in plants] == [SIMULATOR[1]] * 3
    for entry in controllers + plants:
        node = entry["ros_args"][2].split(":=")[1]
        values = _node_values(launch_parameters.parameter_files_of(entry["ros_args"]), node)
        if node == SIMULATOR[0]:
            assert values["clock_mode"] == "realtime"
            assert values["min_subscribers"] == 2  # its controllers and its joint's recorder
        else:
            assert values["use_sim_time"] is False and values.get("input_sync") is None, node



def test_the_deployment_launch_refuses_what_the_bringup_refuses(tmp_path):
    with pytest.raises(ValueError, match="invalid int value"):
        launch_parameters.deployment_launch_files(_deployment_arguments(joints="two"), tmp_path)
