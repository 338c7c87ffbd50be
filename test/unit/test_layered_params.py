"""Extra parameter YAMLs layered on the package's, as rcl reads several --params-file.

Files are read in order, a later one winning for the same section and parameter; sections then
apply ``/**``, ``/**/<node>``, ``<node>``, ``/<node>``. The bringup's node command lines and the
batch runner read the same files in the same order.
"""

import json
from pathlib import Path

import pytest

from pam_joint_control.schema.config_file import load_sections, parameters_for
from pam_joint_control.schema.node_parameters import SMC

CONFIG = Path(__file__).resolve().parents[2] / "config" / "pam_joint.yaml"


def _write(path: Path, sections: dict) -> Path:
    """Write {section: {parameter: value}} as a ROS parameter YAML, sections in order."""
    lines = []
    for section, values in sections.items():
        lines += [f"{section}:", "  ros__parameters:"]
        lines += [f"    {name}: {value!r}" for name, value in values.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def layers(tmp_path):
    """Two files laid out like the package's (``/**`` first); (earlier, later)."""
    earlier = _write(
        tmp_path / "earlier.yaml",
        {
            "/**": {"switching_gain": 0.1, "integral_time_s": 0.02},
            "/**/smc_1": {"time_constant_s": 0.2, "smoothing_factor_per_pa": 0.0002},
        },
    )
    later = _write(
        tmp_path / "later.yaml",
        {
            "/**": {"switching_gain": 0.3, "time_constant_s": 0.4},
            "/**/smc_1": {"smoothing_factor_per_pa": 0.0005},
        },
    )
    return earlier, later


def test_a_later_file_wins_in_the_same_section(layers):
    smc = parameters_for("smc_1", SMC, list(layers))
    assert smc["smoothing_factor_per_pa"] == 0.0005  # later.yaml's /**/smc_1
    assert smc["switching_gain"] == 0.3  # later.yaml's /**
    assert smc["integral_time_s"] == 0.02  # only earlier.yaml sets it
    # The files in the other order: the other one wins.
    swapped = parameters_for("smc_1", SMC, tuple(reversed(layers)))
    assert swapped["smoothing_factor_per_pa"] == 0.0002 and swapped["switching_gain"] == 0.1


def test_an_earlier_node_section_beats_a_later_wildcard(layers):
    """Rcl ranks by section: earlier.yaml's /**/smc_1 time_constant_s beats later.yaml's /**."""
    assert parameters_for("smc_1", SMC, list(layers))["time_constant_s"] == 0.2
    # smc_2 has no /**/smc_2 section: the later /** applies.
    assert parameters_for("smc_2", SMC, list(layers))["time_constant_s"] == 0.4


def test_overrides_beat_every_file(layers):
    smc = parameters_for(
        "smc_1", SMC, list(layers), {"time_constant_s": 0.5, "smoothing_factor_per_pa": 0.001}
    )
    assert smc["time_constant_s"] == 0.5 and smc["smoothing_factor_per_pa"] == 0.001
    assert smc["switching_gain"] == 0.3


def test_a_single_path_reads_as_before(layers):
    earlier, _ = layers
    assert load_sections(earlier) == {
        "/**": {"switching_gain": 0.1, "integral_time_s": 0.02},
        "/**/smc_1": {"time_constant_s": 0.2, "smoothing_factor_per_pa": 0.0002},
    }
    smc = parameters_for("smc_1", SMC, earlier)
    assert smc["time_constant_s"] == 0.2 and smc["switching_gain"] == 0.1
    assert parameters_for("smc_1", SMC, str(earlier)) == smc
    assert parameters_for("smc_1", SMC, [earlier]) == smc
    # The package YAML alone: Table I's tau and lambda, smc_2's own index.
    package = parameters_for("smc_2", SMC, CONFIG)
    assert package["time_constant_s"] == 0.1 and package["switching_gain"] == 0.1
    assert package["muscle_index"] == 2
    assert parameters_for("smc_2", SMC, (CONFIG,)) == package


def test_the_batch_runner_reads_the_extra_file_for_the_controller_only(tmp_path):
    from pam_joint_sim.batch import resolved_parameters

    extra = _write(tmp_path / "identified.yaml", {"/**/smc_1": {"time_constant_s": 0.05}})
    reference, controller, plant = resolved_parameters([CONFIG, extra])
    assert controller["time_constant_s"] == 0.05
    assert controller["switching_gain"] == 0.1 and controller["muscle_index"] == 1
    # The plant keeps the package YAML's values.
    assert plant["plant_fill_time_constant_s"] == 0.1
    assert plant["plant_vent_time_constant_s"] == 0.1
    assert plant["plant_supply_pressure_pa"] == 400000.0
    assert plant["plant_valve_open_delay_s"] == 0.00045
    alone = resolved_parameters(CONFIG)
    assert plant == alone[2] and reference == alone[0]


def _params_files(ros_args: list) -> list:
    return [ros_args[i + 1] for i, arg in enumerate(ros_args) if arg == "--params-file"]


def test_every_node_gets_config_then_the_extra_files_then_its_overrides(tmp_path):
    from pam_joint_control.graph.bringup import Bringup, GraphSpec

    first = _write(tmp_path / "first.yaml", {"/**/smc_1": {"time_constant_s": 0.05}})
    second = _write(tmp_path / "second.yaml", {"/**": {"switching_gain": 0.2}})
    logs = tmp_path / "logs"
    bringup = Bringup(GraphSpec(config=CONFIG, params_files=(first, second), log_dir=logs))
    node = bringup.node_process("smc_1", "pam_joint_control.nodes.muscle_force_controller", "/")
    expected = [str(CONFIG), str(first), str(second), str(logs / "root_smc_1.params.yaml")]
    assert _params_files(node.ros_args) == expected
    assert node.command[-len(node.ros_args) :] == node.ros_args
    # Composed, each node's entry carries the same files.
    composed = bringup._composed("/")
    entries = json.loads(Path(composed.command[-1]).read_text())
    for entry in entries:
        files = _params_files(entry["ros_args"])
        assert files[:3] == [str(CONFIG), str(first), str(second)]
        assert files[3].startswith(str(logs / "root_")) and len(files) == 4


def test_the_command_lines_take_params_file_and_refuse_a_missing_one(tmp_path):
    from pam_joint_control.graph import run_batch
    from pam_joint_control.graph.bringup import (
        Bringup,
        GraphSpec,
        argument_parser,
        spec_from_arguments,
    )

    first = _write(tmp_path / "first.yaml", {"/**/smc_1": {"time_constant_s": 0.05}})
    second = _write(tmp_path / "second.yaml", {"/**": {"switching_gain": 0.2}})
    arguments = argument_parser().parse_args(
        ["--params-file", str(first), "--params-file", str(second)]
    )
    spec = spec_from_arguments(arguments)
    assert spec.config == CONFIG and spec.params_files == (first, second)
    assert spec_from_arguments(argument_parser().parse_args([])).params_files == ()

    missing = tmp_path / "missing.yaml"
    with pytest.raises(SystemExit, match="missing.yaml: no such file"):
        spec_from_arguments(argument_parser().parse_args(["--params-file", str(missing)]))
    with pytest.raises(SystemExit, match="missing.yaml: no such file"):
        run_batch.main(["--params-file", str(missing), "--duration", "0.01"])
    with pytest.raises(ValueError, match="missing.yaml: no such file"):
        Bringup(GraphSpec(params_files=(first, missing), log_dir=tmp_path / "logs"))
    assert not (tmp_path / "logs").exists()  # nothing was written, nothing started


def test_the_command_line_runs_the_physical_plant_unless_told_otherwise(tmp_path):
    """Default physical; a --params-file's plant_model or --plant-model decides otherwise."""
    from pam_joint_control.graph.bringup import argument_parser, spec_from_arguments

    def plant_of(*argv):
        spec = spec_from_arguments(argument_parser().parse_args(list(argv)))
        return spec.overrides["plant_simulator"]["plant_model"]

    chosen = tmp_path / "ideal.yaml"
    chosen.write_text("/**/plant_simulator:\n  ros__parameters:\n    plant_model: ideal\n")
    assert plant_of() == "physical"  # the package YAML's ideal does not count
    assert plant_of("--params-file", str(chosen)) == "ideal"
    assert plant_of("--params-file", str(chosen), "--plant-model", "physical") == "physical"
    assert plant_of("--plant-model", "ideal") == "ideal"
    assert plant_of("--set", "plant_simulator:plant_model=ideal") == "ideal"


def test_a_written_parameter_file_reads_back_exactly(tmp_path):
    """Floats to the last digit, bools, and strings YAML would otherwise read as something else."""
    from pam_joint_control.schema.config_file import write_parameter_file

    values = {"b": 0.21760281724504701, "on": True, "word": "yes", "colon": "a: b", "n": 3}
    path = write_parameter_file(tmp_path / "p.yaml", {"/**": values}, ["a note"])
    assert load_sections(path)["/**"] == values
