"""Quick start: the paper's Fig. 7 experiment through the real node graph, recorded and scored.

Starts the graph in lockstep (separate processes), records every topic to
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


def run_and_score(spec, out: Path, progress: bool = True):
    """Run ``spec`` recording to ``out/bag`` (out replaced); (metrics, figure paths, graph wall s).

    Writes out/metrics.json and the figures. Raises RuntimeError if the graph did not finish
    cleanly, BagError if the bag cannot be scored.
    """
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    spec.log_dir, spec.record = out / "logs", out / "bag"
    started = time.monotonic()
    run_to_end(spec)
    graph_s = time.monotonic() - started
    bag = read_bag(spec.record, progress=progress)
    metrics = run_metrics(bag)
    figures = write_figures(run_signals(bag), out)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics, figures, graph_s


def main(argv=None) -> int:
    parser = argument_parser(__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=Path("runs/latest"), help="run folder (replaced)"
    )
    parser.set_defaults(duration=10.0)
    arguments = parser.parse_args(argv)
    out = arguments.out
    spec = spec_from_arguments(arguments)
    print(
        f"demo: {spec.scenario}, {spec.duration_s:g} s simulated, {spec.clock_mode}, "
        f"duty map {spec.duty_map or 'averaging'}; logs in {out / 'logs'}"
    )
    try:
        metrics, figures, graph_s = run_and_score(spec, out)
    except (RuntimeError, BagError) as error:
        print(f"demo: {error}", file=sys.stderr)
        return 1
    print(format_metrics(metrics))
    print(f"demo: graph ran {graph_s:.1f} s wall including start-up and shutdown")
    print(f"demo: wrote {out / 'metrics.json'}, {spec.record} and {len(figures)} figures in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
