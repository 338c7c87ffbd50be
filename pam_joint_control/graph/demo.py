"""Quick start: the paper's Fig. 7 experiment through the real node graph, recorded and scored.

On the physical plant (the default) the controller first gets its parameters the way it would on
a rig: graph/plant_identification.py calibrates the force model and identifies tau on the
plant (batch loop, sensor noise included) and writes ``<out>/identified_controller.yaml``, which
every controller then loads after the package YAML (``--params-file``); ``--no-identify`` runs
on the YAML's model instead. Then it starts the graph in lockstep (separate processes), records
every topic to
``<out>/bag`` (rosbag2, mcap), then computes the metrics from the bag alone,
prints them, writes ``<out>/metrics.json`` and draws the figures
``<out>/*.png``, through the same code as ``pam_joint_inspect metrics`` and
``plot`` (so the inspector on the bag reproduces metrics.json exactly).
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

from pam_joint_control.analysis.bag_reader import BagError, read_bag
from pam_joint_control.analysis.plots import write_figures
from pam_joint_control.analysis.run_metrics import run_metrics, run_signals
from pam_joint_control.graph.bringup import argument_parser, run_to_end, spec_from_arguments


def format_metrics(metrics: dict) -> str:
    width = max(len(k) for k in metrics)
    lines = []
    for key, value in metrics.items():
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        lines.append(f"  {key:<{width}}  {shown}")
    return "\n".join(lines)


def fresh_folder(out: Path) -> Path:
    """Return ``out``, emptied (replaced if it existed)."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    return out


def run_and_score(spec, out: Path, progress: bool = True, fresh: bool = True):
    """Run ``spec`` recording to ``out/bag``; (metrics, figure paths, graph wall s).

    ``out`` is replaced first unless not ``fresh``. Writes out/metrics.json and the figures.
    Raises RuntimeError if the graph did not finish cleanly, BagError if the bag cannot be
    scored.
    """
    if fresh:
        fresh_folder(out)
    spec.log_dir, spec.record = out / "logs", out / "bag"
    started = time.monotonic()
    run_to_end(spec)
    graph_s = time.monotonic() - started
    bag = read_bag(spec.record, progress=progress)
    metrics = run_metrics(bag)
    figures = write_figures(run_signals(bag), out)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics, figures, graph_s


# Simulator parameters that belong to one run, not to the plant: the identification's own
# experiments set them themselves.
RUN_ONLY_SIMULATOR_PARAMETERS = {
    "clock_mode",
    "duration_s",
    "joint_locked",
    "locked_angle_rad",
    "min_subscribers",
    "min_joint_states_subscribers",
    "min_analysis_subscribers",
    "summary_path",
    "safe_valve_state",
}


def identify_into(spec, out: Path) -> Path:
    """Identify the spec's plant (plant_identification); write and return the parameter file."""
    from pam_joint_control.graph.plant_identification import (
        comparison_rows,
        format_comparison,
        identify_plant,
        true_values,
        write_identified_parameters,
    )

    files = spec.parameter_files()
    # The plant the graph will run, less what the run's scenario and clock decide.
    plant = {
        key: value
        for key, value in spec.overrides.get("plant_simulator", {}).items()
        if key not in RUN_ONLY_SIMULATOR_PARAMETERS
    }
    started = time.monotonic()
    identified = identify_plant(files, plant)
    path = write_identified_parameters(
        out / "identified_controller.yaml", identified, "the physical plant"
    )
    print(f"demo: identified the plant in {time.monotonic() - started:.1f} s (batch loop):")
    print(format_comparison(comparison_rows(identified, true_values(files, plant))))
    return path


def main(argv=None) -> int:
    parser = argument_parser(__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=Path("runs/latest"), help="run folder (replaced)"
    )
    parser.add_argument(
        "--no-identify",
        action="store_true",
        help="physical plant: run the controller on the YAML's model, not on identified values",
    )
    parser.set_defaults(duration=10.0)
    arguments = parser.parse_args(argv)
    out = arguments.out
    spec = spec_from_arguments(arguments)
    plant = spec.overrides.get("plant_simulator", {}).get("plant_model", "ideal")
    print(
        f"demo: {spec.scenario}, {spec.duration_s:g} s simulated, {spec.clock_mode}, "
        f"duty map {spec.duty_map or 'averaging'}, {plant} plant; logs in {out / 'logs'}"
    )
    fresh_folder(out)
    try:
        if plant == "physical" and not arguments.no_identify:
            # Before the user's own files: a value they set there wins over the identified one.
            spec.params_files = (identify_into(spec, out), *spec.params_files)
        metrics, figures, graph_s = run_and_score(spec, out, fresh=False)
    except (RuntimeError, BagError, ValueError) as error:
        print(f"demo: {error}", file=sys.stderr)
        return 1
    print(format_metrics(metrics))
    print(f"demo: graph ran {graph_s:.1f} s wall including start-up and shutdown")
    print(f"demo: wrote {out / 'metrics.json'}, {spec.record} and {len(figures)} figures in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
