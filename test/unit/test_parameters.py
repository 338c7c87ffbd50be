"""Schemas: validation with reasons, and the shipped YAML against the schemas."""

from pathlib import Path

import pytest

from pam_joint_control.schema.config_file import load_sections, parameters_for
from pam_joint_control.schema.node_parameters import (
    ALLOCATOR,
    MODEL,
    RECORDER,
    REFERENCE_GENERATOR,
    SMC,
)
from pam_joint_control.schema.parameters import ParameterSpec
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

CONFIG = Path(__file__).resolve().parents[2] / "config" / "pam_joint.yaml"
SCHEMAS = {
    "reference_generator": REFERENCE_GENERATOR,
    "allocator": ALLOCATOR,
    "smc_1": SMC,
    "smc_2": SMC,
    "plant_simulator": PLANT_SIMULATOR,
    "recorder": RECORDER,
}


def test_reason_names_parameter_value_and_range():
    spec = ParameterSpec("switching_gain", 0.1, "duty", "lambda", 0.0, 1.0)
    assert spec.check(0.5) == ""
    assert spec.check(1.5) == "switching_gain=1.5 outside [0, 1] duty"
    assert "not finite" in spec.check(float("nan"))
    assert "expected float" in spec.check("fast")
    assert spec.check(1) == ""  # an int is a valid float
    assert "expected int" in ParameterSpec("seed", 1, "-", "seed").check(True)
    assert "is not one of" in ParameterSpec(
        "duty_map", "paper", "", "map", choices=("paper", "x")
    ).check("y")


def test_every_default_is_valid():
    for schema in SCHEMAS.values():
        for spec in schema:
            assert spec.check(spec.default) == "", spec.name


def test_every_yaml_key_is_declared_and_valid():
    """Rcl silently ignores an undeclared key.

    Without this, a typo in the YAML would go unnoticed.
    """
    declared_anywhere = set().union(*(set(s.specs) for s in SCHEMAS.values()))
    for section, values in load_sections(CONFIG).items():
        node = section.split("/")[-1]
        if section == "/**":
            assert set(values) <= declared_anywhere, set(values) - declared_anywhere
            continue
        schema = SCHEMAS[node]
        assert set(values) <= set(schema.specs), (section, set(values) - set(schema.specs))
        for name, value in values.items():
            assert schema.check(name, value) == "", (section, name)


def test_config_gives_nodes_the_table_i_values():
    smc = parameters_for("smc_2", SMC, CONFIG)
    assert (
        smc["muscle_index"] == 2 and smc["switching_gain"] == 0.1 and smc["time_constant_s"] == 0.1
    )
    assert smc["supply_pressure_pa"] == 400e3 and smc["braid_turns"] == 1.4
    with pytest.raises(ValueError, match="switching_gain=2.0 outside"):
        parameters_for("smc_1", SMC, CONFIG, {"switching_gain": 2.0})


def test_model_parameters_are_read_only():
    assert all(spec.read_only for spec in MODEL)


def test_bringup_overrides_are_checked_before_anything_starts():
    from pam_joint_control.graph.bringup import parse_overrides

    overrides = parse_overrides(
        ["reference_generator:rate_hz=200", "smc_2:duty_map=paper", "other_node:anything=1"]
    )
    assert overrides["reference_generator"]["rate_hz"] == 200.0
    # rcl refuses an int for a double.
    assert isinstance(overrides["reference_generator"]["rate_hz"], float)
    assert overrides["smc_2"] == {"duty_map": "paper"} and overrides["other_node"] == {
        "anything": 1
    }
    for bad, reason in (
        ("allocator:setpoint_timeout_s=-1", "outside"),
        ("smc_1:no_such=1", "unknown parameter"),
        ("plant_simulator:clock_period_s=fast", "expected float"),
        ("recorder:storage=zip", "is not one of"),
    ):
        with pytest.raises(SystemExit, match=reason):
            parse_overrides([bad])
