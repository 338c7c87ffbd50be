"""The README's generated tables are the code's: topics and every node's parameters."""
from pathlib import Path

import pytest

from pam_joint_control.node_parameters import ALLOCATOR, REFERENCE_GENERATOR, SMC
from pam_joint_msgs_py.topics import markdown_table
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()


def test_topic_table_is_current():
    assert markdown_table() in README, "regenerate: python -m pam_joint_msgs_py.topics"


@pytest.mark.parametrize("schema", [REFERENCE_GENERATOR, ALLOCATOR, SMC, PLANT_SIMULATOR])
def test_parameter_tables_are_current(schema):
    assert schema.markdown_table() in README, "regenerate: python -m pam_joint_control.node_parameters"
