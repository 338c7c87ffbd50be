"""`make reproduce`, shortened (--quick): every experiment runs, and what it writes agrees.

Every experiment runs, through the graph where the report says so, and the report, figures and
results agree with each other.
"""

import json
import re

import pytest

from pam_joint_control.analysis import inspector
from pam_joint_control.experiments import reproduce
from pam_joint_control.experiments.laws import LAWS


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
    laws = results["laws"]
    assert set(laws["tuned"]) == set(LAWS)
    for law, grid in laws["grids"].items():  # the tuned gains are the grid's best point
        mine = [row for row in laws["tuning_rows"] if row["law"] == law]
        best = min(mine, key=lambda row: row["objective_pct"])
        assert {name: laws["tuned"][law][name] for name in grid} == {n: best[n] for n in grid}
    # every law x map on both nominal plants; the physical plant's air is measured, the ideal's
    # eq 4 has none
    assert len(laws["nominal_rows"]) == len(LAWS) * 2 * 2
    for row in laws["nominal_rows"]:
        assert (row["air_normal_litres_per_min"] > 0.0) == (row["plant"] == "physical")
    population = results["robustness"]
    assert len(population["rows"]) == reproduce.QUICK.plants * len(LAWS) * 2
    assert len(results["bode"]["rows"]) == 2 * 2 * 2 * len(reproduce.QUICK.bode_hz)
    assert len(results["pwm_sweep"]) == 2 * 2 * len(reproduce.QUICK.pwm_hz)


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
        "projection.png",
        "stiffness.png",
        "robustness.png",
        "pwm_sweep.png",
        "responses_physical.png",
        "bode_physical.png",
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


def test_the_physical_plant_is_identified_from_its_bags_then_tracked(quick_run):
    """Calibration and Fig. 5 through the graph, fitted from the bags; Fig. 6 and 7 run on them.

    The plant's equivalent b, n, L0 are eq 1 of its end correction (braid.py); its tau has no
    single value, but must lie between its local fill and vent time constants at 3 bar and
    0.2 m, 43 and 113 ms (ISO 6358 flows and the chamber's volume, by hand in docs/design.md 2.7).
    """
    _, results = quick_run
    physical = results["physical"]
    rows = {row["parameter"]: row for row in physical["identified"]}
    for name in ("braid_length_m", "braid_turns", "working_length_m"):
        assert abs(rows[name]["error_pct"]) < 2.0, rows[name]
    assert 0.043 < rows["time_constant_s"]["identified"] < 0.113
    assert 0.02 < rows["hysteresis_ratio"]["identified"] < 0.04
    fig7 = physical["torque_stiffness"]
    assert fig7["valves_both_open_steps"] == 0
    assert fig7["max_pressure_kpa"] <= fig7["supply_pressure_kpa"]
    # The air spring: above the loop's bandwidth the joint is stiffer than eq 6 commands.
    assert fig7["stiffness_air_spring_share"] > 0.5
    # Braid friction is what the identified controller cannot see: off, the run tracks better.
    alone = physical["torque_stiffness_without_friction"]
    assert alone["torque_rms_error_pct"] < fig7["torque_rms_error_pct"]


def test_inspector_calibrates_from_the_bags_alone(quick_run, tmp_path):
    """`pam_joint_inspect calibrate` on reproduce's bags writes what reproduce identified."""
    from pam_joint_control.schema.config_file import load_sections

    out, results = quick_run
    bags = sorted(str(bag) for bag in (out / "physical").glob("calibration_*/bag"))
    assert len(bags) == len(reproduce.QUICK.calibration_angles_rad)
    written = tmp_path / "calibration.yaml"
    assert inspector.main(["calibrate", *bags, "--write", str(written)]) == 0
    values = load_sections(written)["/**"]
    rows = {row["parameter"]: row for row in results["physical"]["identified"]}
    for name in ("braid_length_m", "braid_turns", "working_length_m"):
        # The same samples and fit; LAPACK's threads may round the last digits differently.
        assert values[name] == pytest.approx(rows[name]["identified"], rel=1e-9)


def _conclusion(results, key):
    (found,) = [item for item in results["conclusions"] if item["key"] == key]
    return found


def test_the_reports_robust_conclusions_hold(quick_run):
    """What the data support on every plan, asserted (each also a verdict in REPORT.md).

    Impedance mode is a spring of S_d on the ideal plant at every frequency measured (the
    muscles' intrinsic stiffness is eq 6's there, so the loop and the pair agree); torque mode
    meets almost no stiffness to a slow push, on both plants (the allocator re-solves T_d at the
    measured angle); the exact duty map beats eq 13 on the nominal ideal plant, whose eq 4 it
    averages exactly; and the paper's law as printed, read per kPa, is worse than ours over the
    population of physical plants.
    """
    _, results = quick_run
    assert _conclusion(results, "impedance_within_tolerance_ideal")["supported"]
    for plant in ("ideal", "physical"):
        assert _conclusion(results, f"torque_mode_soft_when_slow_{plant}")["supported"]
    assert _conclusion(results, "averaging_map_beats_paper_nominal_ideal")["supported"]
    assert _conclusion(results, "sliding_mode_beats_printed_law_kPa")["supported"]


def test_stiffness_measured_through_the_graph_matches_the_batch_loop(quick_run):
    """The rig run recorded through the graph, estimated from its bag alone, as in the batch loop.

    The same case (physical plant, impedance mode, S_d 10 N m/rad, 2 Hz): the graph's estimate
    uses the encoder's angle (0.8 mrad counts on a 20 mrad sine) and its own, shorter window,
    the batch loop's the true angle; within 5 %.
    """
    _, results = quick_run
    stiffness = results["stiffness"]
    graph = stiffness["graph"]
    assert graph["frequency_hz"] == pytest.approx(graph["rig_frequency_hz"], rel=1e-3)
    rows = [
        row
        for row in stiffness["rows"]
        if row["plant"] == "physical"
        and row["mode"] == "impedance"
        and row["commanded_stiffness_nm_per_rad"] == graph["commanded_stiffness_nm_per_rad"]
    ]
    (same,) = [row for row in rows if row["frequency_hz"] == graph["rig_frequency_hz"]]
    assert graph["magnitude_nm_per_rad"] == pytest.approx(
        same["stiffness_magnitude_nm_per_rad"], rel=0.05
    )
