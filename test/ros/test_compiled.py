"""The compiled kernels compute exactly what their Python source computes."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pam_joint_control.core.kernels import JIT_ENABLED

# A short closed loop of each law and duty map, its columns printed as exact hex floats.
RUN = (
    """
import json, sys
from pam_joint_control.schema.config_file import default_config
from pam_joint_control.schema.scenarios import SCENARIOS
from pam_joint_control.core.kernels import JIT_ENABLED
from pam_joint_sim.batch import run_from_config
law, duty_map, scenario, duration = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
overrides = {node: dict(values) for node, values in SCENARIOS[scenario].items()}
overrides.setdefault("smc_1", {}).update(control_law=law, duty_map=duty_map, """
    """pid_derivative_time_s=0.002)
result = run_from_config(default_config(), duration, overrides)
print(json.dumps({"time_s": [v.hex() for v in result.time_s],
                  **{name: [v.hex() for v in column] for name, column in result.columns.items()},
                  "projected": result.projected_steps, "jit": JIT_ENABLED}))
"""
)


def _run(law: str, duty_map: str, scenario: str, jit: bool) -> dict:
    environment = {**os.environ, "PAM_JOINT_JIT": "1" if jit else "0"}
    completed = subprocess.run(
        [sys.executable, "-c", RUN, law, duty_map, scenario, "0.06"],
        env=environment,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return json.loads(completed.stdout)


@pytest.mark.skipif(
    not JIT_ENABLED, reason="numba missing or PAM_JOINT_JIT=0: nothing compiled to compare"
)
@pytest.mark.parametrize(
    "law, duty_map, scenario",
    [
        ("sliding_mode", "averaging", "fig7_torque_stiffness"),
        ("pid", "paper", "fig7_torque_stiffness"),
        ("sliding_mode", "averaging", "fig6_force"),  # force targets
        ("sliding_mode", "averaging", "impedance_tracking"),  # impedance setpoints
    ],
)
def test_compiled_batch_loop_equals_the_interpreted_one_bit_for_bit(law, duty_map, scenario):
    compiled, interpreted = (
        _run(law, duty_map, scenario, True),
        _run(law, duty_map, scenario, False),
    )
    assert compiled.pop("jit") is True and interpreted.pop("jit") is False  # the switch did switch
    assert compiled.keys() == interpreted.keys()
    for name in compiled:
        assert compiled[name] == interpreted[name], name
    duties = np.array([float.fromhex(v) for v in compiled["inlet_1"]])
    assert duties.max() > 0.0  # the loop did drive the valves
