"""`make reproduce`, shortened (--quick): every experiment runs, and what it writes agrees.

Every experiment runs, through the graph where the report says so, and the report, figures and
results agree with each other.
"""

import json
import re

import pytest

from pam_joint_control.analysis import inspector
from pam_joint_control.experiments import reproduce


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert reproduce.main(["--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_every_experiment_has_its_numbers(quick_run):
    _, results = quick_run
    assert results["plan"] == "quick"
    assert results["feasibility"]["projected_samples"] == 0
    assert results["torque_stiffness"]["torque_rms_error_pct"] < 5.0
    assert results["force_tracking"]["force_1_rms_error_pct"] < 5.0
    plants = {row["plant"] for row in results["baselines"]}
    assert len(results["baselines"]) == 2 * 2 * len(plants) == 24
    assert {row["controller"] for row in results["baselines"]} == {"sliding mode", "PID"}
    assert len(results["bandwidth"]) == 2 * len(reproduce.QUICK.bandwidth_hz)
    for law, tuning in results["tuning"].items():
        best = min(tuning["grid"], key=lambda row: row["objective_pct"])
        assert tuning["gains"] == {name: best[name] for name in tuning["gains"]}, law


def test_identification_from_the_bag_matches_the_plant(quick_run):
    _, results = quick_run
    identified = results["identification"]
    for name in ("pressure", "force"):
        assert abs(identified[f"{name}_time_constant_error_pct"]) < 10.0
        assert abs(identified[f"{name}_valve_delay_error_pct"]) < 10.0
    assert identified["pressure_gain"] == pytest.approx(400e3, rel=0.05)
    assert identified["batch_equals_graph"]  # the lockstep graph is the batch loop, also open loop


def test_report_shows_every_figure_and_they_exist(quick_run):
    out, results = quick_run
    report = (out / "REPORT.md").read_text()
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert {
        "feasibility.png",
        "identification_bode.png",
        "bandwidth.png",
        "fig6_force/forces.png",
        "fig7_torque_stiffness/torque_stiffness.png",
    } <= set(images)
    for image in images:
        assert (out / image).stat().st_size > 10_000
    assert f"{results['torque_stiffness']['torque_rms_error_pct']:.2f} %" in report


def test_inspector_identifies_from_the_bag_alone(quick_run, tmp_path, capsys):
    out, results = quick_run
    assert (
        inspector.main(
            ["identify", str(out / "fig5_identification" / "bag"), "--out", str(tmp_path)]
        )
        == 0
    )
    summary = json.loads((tmp_path / "identification.json").read_text())
    assert (
        summary["pressure_time_constant_s"]
        == results["identification"]["pressure_time_constant_s"]
    )
    assert (tmp_path / "identification_bode.png").stat().st_size > 10_000
    assert inspector.main(["identify", str(out / "fig6_force" / "bag")]) == 2
    assert "excitation missing" in capsys.readouterr().err
