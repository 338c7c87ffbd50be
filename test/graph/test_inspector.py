"""The inspector on the demo's bag.

Metrics reproduce metrics.json, figures, CSV, errors, independent reader.
"""

import csv
import json
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from pam_joint_control.analysis import inspector, plots
from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.analysis.run_metrics import run_signals


def _inspect(*args):
    return subprocess.run(
        [sys.executable, "-m", "pam_joint_control.analysis.inspector", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_metrics_reproduce_metrics_json_exactly(demo_run, tmp_path):
    result = _inspect("metrics", demo_run / "bag", "--json", tmp_path / "m.json")
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "m.json").read_text()) == json.loads(
        (demo_run / "metrics.json").read_text()
    )
    assert "torque_rms_error_pct" in result.stdout


def test_info_lists_topics_counts_and_storage(demo_run):
    result = _inspect("info", demo_run / "bag")
    assert result.returncode == 0, result.stderr
    assert "storage:   mcap" in result.stdout
    row = next(line for line in result.stdout.splitlines() if line.startswith("/plant/true_state"))
    # Re-sent steps count too.
    assert "std_msgs/msg/Float64MultiArray" in row and int(row.split()[2]) >= 3001


def test_demo_figures_are_real_images_of_the_bag(demo_run):
    names = ["torque_stiffness", "forces", "pressures", "valve_duties", "joint_angle"]
    for name in names:
        image = matplotlib.image.imread(demo_run / f"{name}.png")
        assert image.shape[:2] == (
            plots.FIGURE_SIZE_IN[1] * plots.DPI,
            plots.FIGURE_SIZE_IN[0] * plots.DPI,
        )
        assert image[..., :3].std() > 0.05  # not blank
    run = run_signals(read_bag(demo_run / "bag"))
    figure = plots.figure_torque_stiffness(run)
    lines = {line.get_label(): line for line in figure.axes[0].get_lines()}
    true_torque = read_bag(demo_run / "bag").series("plant/true_state").column("torque_nm")
    assert lines["true (plant)"].get_ydata().max() == pytest.approx(true_torque.max())
    assert lines["true (plant)"].get_ydata().min() == pytest.approx(true_torque.min())
    low, high = figure.axes[0].get_ylim()
    assert low <= true_torque.min() and high >= true_torque.max()
    assert lines["reference"].get_xdata()[-1] == pytest.approx(3.0)
    duty = plots.figure_duties(run).axes[0].get_lines()[0].get_ydata()
    assert duty.max() == pytest.approx(
        read_bag(demo_run / "bag").series("muscle_1/valve_duty").column("inlet_duty").max()
    )


def test_export_writes_one_csv_per_topic(demo_run, tmp_path):
    result = _inspect("export", demo_run / "bag", "--csv", tmp_path)
    assert result.returncode == 0, result.stderr
    with (tmp_path / "muscle_1__valve_duty.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["receive_time_s", "stamp_s", "inlet_duty", "exhaust_duty"]
    assert len(rows) >= 3002 and float(rows[1][1]) == 0.0
    # One duty per step (re-sends and watchdog extra).
    assert len({row[1] for row in rows[1:]}) == 3001


def test_compare_prints_side_by_side_and_plots(demo_run, tmp_path):
    copy = tmp_path / "again"
    subprocess.run(["cp", "-r", str(demo_run / "bag"), str(copy)], check=True)
    result = _inspect("compare", demo_run / "bag", copy, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "comparison.png").is_file()
    assert result.stdout.count("fig7_torque_stiffness") == 2


def test_compare_overlays_runs_of_different_lengths():
    """Runs on the wall clock have as many samples as their simulator took (skipped periods)."""
    from pam_joint_control.analysis.run_metrics import RunSignals
    from pam_joint_control.schema.node_parameters import MODEL

    def run(samples):
        t = np.linspace(0.0, 3.0, samples)
        description = {
            "scenario": "fig7_torque_stiffness",
            "model": {p.name: p.default for p in MODEL},
        }
        return RunSignals(
            t,
            description,
            {
                "torque_ref": np.sin(t),
                "true_torque_nm": np.sin(t) + 0.01,
                "stiffness_ref": 5.0 + 0 * t,
                "true_stiffness_nm_per_rad": 5.0 + 0 * t,
            },
        )

    figure = plots.figure_comparison({"a": run(3001), "b": run(2870)})
    low, high = figure.axes[0].get_ylim()
    assert low < 0.01 < high and high - low < 0.1  # scaled to the settled errors of both
    plots.plt.close(figure)


def _bag_with_only_clock(path):
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(
            "/clock", "rosgraph_msgs/msg/Clock", typestore=typestore
        )
        message = typestore.types["rosgraph_msgs/msg/Clock"](
            clock=typestore.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0)
        )
        writer.write(connection, 1, typestore.serialize_cdr(message, "rosgraph_msgs/msg/Clock"))


@pytest.mark.parametrize("command", ["info", "metrics", "plot", "export"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, command):
    extra = ["--csv", tmp_path / "csv"] if command == "export" else []
    result = _inspect(command, tmp_path / "missing", *extra)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(f"pam_joint_inspect {command}: ")
    (tmp_path / "file").write_text("not a bag")
    assert _inspect(command, tmp_path / "file", *extra).returncode == 2


def test_bag_of_another_graph_names_the_missing_topic(tmp_path):
    _bag_with_only_clock(tmp_path / "other")
    result = _inspect("metrics", tmp_path / "other")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "plant/true_state missing" in result.stderr
    assert _inspect("info", tmp_path / "other").returncode == 0  # info works on any bag


def test_independent_mcap_reader_decodes_the_demo_bag(demo_run):
    """Not rosbags: the mcap library with its ROS 2 decoder.

    It reads names, types, counts and values.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts, types, first = {}, {}, {}
    mcap_file = next((demo_run / "bag").glob("*.mcap"))
    with mcap_file.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            types[channel.topic] = schema.name
            first.setdefault(channel.topic, decoded)
    assert counts["/plant/true_state"] >= 3001 and counts["/muscle_2/valve_duty"] >= 3001
    assert counts["/diagnostics"] > 0
    assert types["/muscle_1/sensors"] == "std_msgs/msg/Float64MultiArray"
    assert (
        first["/muscle_1/sensors"].layout.dim[0].label
        == "stamp_sec,stamp_nanosec,pressure_pa,force_n"
    )
    assert types["/joint_states"] == "sensor_msgs/msg/JointState"
    assert first["/joint_states"].position[0] == pytest.approx(-0.34, abs=1e-3)
    truth = first["/plant/true_state"]
    assert truth.layout.dim[0].label.startswith("stamp_sec,stamp_nanosec,angle_rad")
    assert list(truth.data[:2]) == [0.0, 0.0]
    assert np.isfinite(np.asarray(truth.data)).all()


def test_inspector_help_for_every_subcommand():
    for command in ("info", "metrics", "plot", "export", "compare"):
        with pytest.raises(SystemExit) as exit_info:
            inspector.main([command, "--help"])
        assert exit_info.value.code == 0
