"""The batch loop from the command line, and its tracking metrics as JSON.

The closed loop without ROS, on the values the nodes would read from the YAML.

    python -m pam_joint_control.graph.run_batch --duration 10 --duty-map paper
"""

from __future__ import annotations

import argparse
import json

from pam_joint_control.analysis.metrics import joint_metrics
from pam_joint_control.graph.bringup import parse_overrides
from pam_joint_control.schema.config_file import add_parameter_file_arguments, parameter_files_from
from pam_joint_control.schema.scenarios import SCENARIOS
from pam_joint_sim.batch import run_from_config


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description="Closed loop without ROS, on the nodes' YAML parameters."
    )
    add_parameter_file_arguments(parser)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument(
        "--scenario",
        choices=["fig7_torque_stiffness", "impedance_stiffness", "impedance_tracking"],
        default="fig7_torque_stiffness",
    )
    parser.add_argument("--duty-map", choices=("averaging", "paper"), default=None)
    parser.add_argument(
        "--set", action="append", metavar="NODE:PARAM=VALUE", help="parameter override"
    )
    arguments = parser.parse_args(argv)
    files = parameter_files_from(arguments)  # --config, then each --params-file
    overrides = parse_overrides(arguments.set)
    for node, values in SCENARIOS[arguments.scenario].items():
        overrides.setdefault(node, {}).update(values)
    if arguments.duty_map:
        overrides.setdefault("smc_1", {})["duty_map"] = arguments.duty_map
    result = run_from_config(list(files), arguments.duration, overrides)
    metrics = joint_metrics(result, 1.0, 1.0 / 400.0)
    metrics["batch_rtf"] = arguments.duration / result.wall_s
    print(json.dumps(metrics, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
