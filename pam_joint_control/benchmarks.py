"""Benchmarks that print figures (ratios against a baseline run in the same command); they assert nothing.

    python -m pam_joint_control.benchmarks recording [--duration 5] [--repeats 2]

recording: lockstep real-time factor of the real graph (separate processes) with the
recorder on, against the same run with it off, alternated so drift hits both alike.
"""
from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

from pam_joint_control.bringup import GraphSpec, run_graph


def lockstep_rtf(duration_s: float, record: bool, folder: Path) -> float:
    folder.mkdir(parents=True, exist_ok=True)
    summary = folder / "summary.json"
    spec = GraphSpec(duration_s=duration_s, record=folder / "bag" if record else None, log_dir=folder / "logs",
                     overrides={"plant_simulator": {"summary_path": str(summary)}})
    reason, codes = run_graph(spec)
    if reason != "finished" or any(code not in (0, None) for code in codes.values()):
        raise RuntimeError(f"benchmark run failed: {reason} {codes}")
    result = json.loads(summary.read_text())
    return result["simulated_s"] / result["stepping_wall_s"]


def bench_recording(duration_s: float, repeats: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="pam_joint_bench_") as scratch:
        off, on = [], []
        for k in range(repeats):
            off.append(lockstep_rtf(duration_s, False, Path(scratch) / f"off_{k}"))
            on.append(lockstep_rtf(duration_s, True, Path(scratch) / f"on_{k}"))
    result = {"duration_s": duration_s, "repeats": repeats, "rtf_recorder_off": off, "rtf_recorder_on": on,
              "ratio_on_over_off": statistics.median(on) / statistics.median(off)}
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    recording = commands.add_parser("recording", help="lockstep RTF with the recorder on vs off")
    recording.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    recording.add_argument("--repeats", type=int, default=2)
    arguments = parser.parse_args(argv)
    result = bench_recording(arguments.duration, arguments.repeats)
    print(f"lockstep RTF, recorder off: {', '.join(f'{x:.3f}' for x in result['rtf_recorder_off'])}")
    print(f"lockstep RTF, recorder on:  {', '.join(f'{x:.3f}' for x in result['rtf_recorder_on'])}")
    print(f"ratio on/off (medians):     {result['ratio_on_over_off']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
