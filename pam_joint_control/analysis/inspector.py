"""pam_joint_inspect: look at recorded runs without ros2 bag.

    pam_joint_inspect info BAG                 topics, types, counts, rates, duration, storage
    pam_joint_inspect metrics BAG [--json F]   the metrics of metrics.json, from the bag alone
    pam_joint_inspect plot BAG [--out DIR]     PNG figures (Fig. 6/7 style, pressures, duties,
                                               angle)
    pam_joint_inspect export BAG --csv DIR     one CSV per topic, time in seconds
    pam_joint_inspect compare BAG1 BAG2 [...]  metrics side by side and an overlay plot
    pam_joint_inspect identify BAG [--muscle 1] [--out DIR]
                                               Bode plot and first-order-plus-delay fit of an
                                               open-loop run
    pam_joint_inspect calibrate BAG [BAG ...] [--write FILE]
                                               eq 1's b, n, L0 and the friction loop from
                                               static calibration runs; FILE: a parameter YAML
                                               the controllers load (--params-file)
    pam_joint_inspect stiffness BAG [BAG ...] [--start S] [--frequency HZ]
                                               dynamic stiffness -dT/dtheta of imposed-angle
                                               sine runs: frequency, |K|, phase, one row a bag

Bad input (not a bag, a bag of another graph, a missing topic) is one line on
stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from pam_joint_control.analysis.bag_reader import BagError, read_bag
from pam_joint_control.analysis.run_metrics import run_metrics, run_signals
from pam_joint_control.schema.config_file import add_parameter_file_arguments


def format_table(rows, headers) -> str:
    cells = [headers] + [[str(c) for c in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _shown(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def command_info(arguments) -> int:
    bag = read_bag(arguments.bag, progress=True)
    receive = [series.receive_ns for series in bag.topics.values() if series.receive_ns.size]
    start = min(r.min() for r in receive) if receive else 0
    end = max(r.max() for r in receive) if receive else 0
    duration_s = (end - start) * 1e-9
    rows = []
    for name in sorted(bag.topics):
        count = bag.topics[name].receive_ns.size
        rate = f"{count / duration_s:.1f}" if duration_s > 0 and count > 1 else "-"
        rows.append((name, bag.types[name], count, rate))
    print(f"bag:       {bag.path}")
    print(f"storage:   {bag.storage}")
    print(f"duration:  {duration_s:.3f} s (receive time)")
    print(f"messages:  {sum(r[2] for r in rows)}")
    print(f"run:       {json.dumps({k: v for k, v in bag.description.items() if k != 'model'})}")
    print(format_table(rows, ("topic", "type", "count", "rate [Hz]")))
    return 0


def command_metrics(arguments) -> int:
    metrics = run_metrics(read_bag(arguments.bag, progress=True))
    print(format_table([(k, _shown(v)) for k, v in metrics.items()], ("metric", "value")))
    if arguments.json:
        Path(arguments.json).write_text(json.dumps(metrics, indent=2) + "\n")
    return 0


def command_plot(arguments) -> int:
    from tqdm import tqdm

    from pam_joint_control.analysis.plots import run_figures, write_figures

    run = run_signals(read_bag(arguments.bag, progress=True))
    out = Path(arguments.out) if arguments.out else Path(arguments.bag).resolve().parent
    with tqdm(
        total=len(run_figures(run)), unit="figure", desc="plotting", leave=False
    ) as progress:
        paths = write_figures(run, out, progress)
    for path in paths:
        print(path)
    return 0


def command_export(arguments) -> int:
    bag = read_bag(arguments.bag, progress=True)
    out = Path(arguments.csv)
    out.mkdir(parents=True, exist_ok=True)
    for name, series in sorted(bag.topics.items()):
        path = out / (name.strip("/").replace("/", "__") + ".csv")
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["receive_time_s", "stamp_s", *series.fields])
            for receive, stamp, row in zip(series.receive_ns, series.stamp_ns, series.values):
                writer.writerow(
                    [
                        f"{receive * 1e-9:.9f}",
                        f"{stamp * 1e-9:.9f}",
                        *(repr(float(v)) for v in row),
                    ]
                )
        print(path)
    return 0


def command_compare(arguments) -> int:
    from pam_joint_control.analysis.plots import figure_comparison

    bags = [Path(b) for b in arguments.bags]
    labels = [str(b) for b in bags]
    if len(set(labels)) != len(labels):
        raise BagError("the same bag is given twice")
    runs, metrics = {}, {}
    for label, path in zip(labels, bags):
        bag = read_bag(path, progress=True)
        runs[label], metrics[label] = run_signals(bag), run_metrics(bag)
    keys = list(dict.fromkeys(k for m in metrics.values() for k in m))
    print(
        format_table(
            [(k, *(_shown(metrics[label].get(k, "-")) for label in labels)) for k in keys],
            ("metric", *labels),
        )
    )
    out = Path(arguments.out) if arguments.out else Path(".")
    out.mkdir(parents=True, exist_ok=True)
    figure = figure_comparison(runs)
    path = out / "comparison.png"
    figure.savefig(path)
    print(path)
    return 0


def command_identify(arguments) -> int:
    import matplotlib.pyplot as plt

    from pam_joint_control.analysis.identify_bag import identify_run
    from pam_joint_control.analysis.report_figures import DPI, figure_bode

    result = identify_run(read_bag(arguments.bag, progress=True), arguments.muscle)
    summary = result.summary()
    rows = []
    for name, unit in (("pressure", "Pa/u"), ("force", "N/u")):
        rows.append(
            (
                name,
                f"{summary[f'{name}_gain']:.5g} {unit}",
                f"{summary[f'{name}_time_constant_s'] * 1e3:.2f}",
                f"{summary[f'{name}_delay_s'] * 1e3:.3f}",
                f"{100 * summary[f'{name}_fit_rms_relative_error']:.2f} %",
            )
        )
    print(
        f"muscle {result.muscle}: {len(summary['frequencies_hz'])} frequencies "
        f"{min(summary['frequencies_hz']):.3g}-{max(summary['frequencies_hz']):.3g} Hz, "
        f"control period {result.control_period_s * 1e3:.3g} ms"
    )
    print(format_table(rows, ("output", "gain K", "tau [ms]", "delay [ms]", "fit error")))
    print(
        "the delay includes the loop's own share (PWM latching), "
        "about 0.6 ms at 1 kHz control and 400 Hz PWM"
    )
    out = Path(arguments.out) if arguments.out else Path(arguments.bag).resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    (out / "identification.json").write_text(json.dumps(summary, indent=2) + "\n")
    figure = figure_bode(result, f"Identification of muscle {result.muscle} from {arguments.bag}")
    figure.savefig(out / "identification_bode.png", dpi=DPI)
    plt.close(figure)
    print(out / "identification.json")
    print(out / "identification_bode.png")
    return 0


def command_stiffness(arguments) -> int:
    from pam_joint_control.analysis.dynamic_stiffness import STIFFNESS_TOPICS, stiffness_from_bag

    rows = []
    for path in arguments.bags:
        bag = read_bag(path, STIFFNESS_TOPICS, progress=True)
        k = stiffness_from_bag(bag, arguments.start, arguments.frequency)
        rows.append(
            (
                path,
                f"{k.frequency_hz:.4g}",
                f"{k.magnitude_nm_per_rad:.4g}",
                f"{k.phase_deg:.2f}",
                f"{k.storage_nm_per_rad:.4g}",
                f"{k.loss_nm_per_rad:.4g}",
                f"{k.angle_amplitude_rad:.4g}",
                k.periods,
            )
        )
    headers = (
        "bag",
        "frequency [Hz]",
        "|K| [N m/rad]",
        "phase [deg]",
        "storage [N m/rad]",
        "loss [N m/rad]",
        "angle amplitude [rad]",
        "periods",
    )
    print(format_table(rows, headers))
    return 0


def argument_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pam_joint_inspect",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.splitlines()[2:]),
    )
    commands = parser.add_subparsers(dest="command", required=True)
    info = commands.add_parser("info", help="topics, types, counts, rates, duration, storage")
    info.add_argument("bag", type=Path)
    info.set_defaults(run=command_info)
    metrics = commands.add_parser("metrics", help="tracking metrics from the bag alone")
    metrics.add_argument("bag", type=Path)
    metrics.add_argument("--json", type=Path, help="also write them to this JSON file")
    metrics.set_defaults(run=command_metrics)
    plot = commands.add_parser("plot", help="PNG figures of the run")
    plot.add_argument("bag", type=Path)
    plot.add_argument("--out", type=Path, help="folder for the PNGs (default: beside the bag)")
    plot.set_defaults(run=command_plot)
    export = commands.add_parser("export", help="one CSV per topic")
    export.add_argument("bag", type=Path)
    export.add_argument("--csv", type=Path, required=True, help="folder for the CSV files")
    export.set_defaults(run=command_export)
    compare = commands.add_parser("compare", help="metrics side by side and an overlay plot")
    compare.add_argument("bags", type=Path, nargs="+", metavar="BAG")
    compare.add_argument("--out", type=Path, help="folder for comparison.png (default: here)")
    compare.set_defaults(run=command_compare)
    identify = commands.add_parser(
        "identify",
        help="frequency response and first-order-plus-delay fit of an "
        "open-loop stepped-sine run (scenario fig5_identification)",
    )
    identify.add_argument("bag", type=Path)
    identify.add_argument(
        "--muscle", type=int, choices=(1, 2), default=1, help="the muscle that was excited"
    )
    identify.add_argument(
        "--out",
        type=Path,
        help="folder for identification.json and the Bode PNG (default: beside the bag)",
    )
    identify.set_defaults(run=command_identify)
    calibrate = commands.add_parser(
        "calibrate",
        help="fit eq 1's b, n, an offset of L0 and the braid friction loop from static "
        "calibration runs (scenario static_calibration, one bag per locked angle)",
    )
    calibrate.add_argument("bags", type=Path, nargs="+", metavar="BAG")
    add_parameter_file_arguments(calibrate)  # the model whose L0 and r give the lengths
    calibrate.add_argument("--write", type=Path, help="parameter YAML to write the fit to")
    calibrate.set_defaults(run=command_calibrate)
    stiffness = commands.add_parser(
        "stiffness",
        help="dynamic stiffness -dT/dtheta (restoring positive) of runs whose joint angle is "
        "imposed as a sine: encoder angle against the load cells' torque r (F1 - F2)",
    )
    stiffness.add_argument("bags", type=Path, nargs="+", metavar="BAG")
    stiffness.add_argument(
        "--start",
        type=float,
        default=1.0,
        help="seconds from the first stamp before the fit starts (default 1.0)",
    )
    stiffness.add_argument(
        "--frequency",
        type=float,
        help="the imposed frequency [Hz] (default: found from the angle's spectrum)",
    )
    stiffness.set_defaults(run=command_stiffness)
    return parser


def command_calibrate(arguments) -> int:
    from pam_joint_control.analysis.calibration import calibrate_runs
    from pam_joint_control.analysis.identify_bag import ramp_run_from_bag
    from pam_joint_control.schema.config_file import (
        parameter_files,
        parameters_for,
        write_parameter_file,
    )
    from pam_joint_control.schema.node_parameters import ALLOCATOR

    model = parameters_for("allocator", ALLOCATOR, list(parameter_files(arguments)))
    runs = [ramp_run_from_bag(read_bag(bag, progress=True)) for bag in arguments.bags]
    fit = calibrate_runs(runs, model["working_length_m"], model["pulley_radius_m"])
    rows = [
        ("braid_length_m", f"{fit.braid_length_m:.5g}", f"{model['braid_length_m']:.5g}"),
        ("braid_turns", f"{fit.braid_turns:.5g}", f"{model['braid_turns']:.5g}"),
        ("working_length_m", f"{fit.working_length_m:.5g}", f"{model['working_length_m']:.5g}"),
        ("hysteresis_ratio", f"{fit.hysteresis_ratio:.4g}", "-"),
    ]
    print(f"{len(runs)} runs, {fit.samples} samples, RMS residual {fit.rms_residual_n:.3g} N")
    print(format_table(rows, ("parameter", "fitted", "model before")))
    if arguments.write:
        notes = [
            f"Force model calibrated by pam_joint_inspect calibrate from {len(runs)} bags; "
            f"braid friction h {fit.hysteresis_ratio:.4f} (not modelled by the controller).",
            "Load after the package YAML: --params-file this file.",
        ]
        print(write_parameter_file(arguments.write, {"/**": fit.controller_parameters()}, notes))
    return 0


def main(argv=None) -> int:
    arguments = argument_parser().parse_args(argv)
    if arguments.command == "compare" and len(arguments.bags) < 2:
        print("pam_joint_inspect compare: give at least two bags", file=sys.stderr)
        return 2
    try:
        return arguments.run(arguments)
    except (
        BagError,
        FileNotFoundError,
        NotADirectoryError,
        PermissionError,
        KeyError,
        ValueError,
    ) as error:
        print(f"pam_joint_inspect {arguments.command}: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
