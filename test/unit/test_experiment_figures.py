"""Experiment figures (experiment_figures.py) on small synthetic rows: panels, lines, titles."""

import math
import re

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

from pam_joint_control.analysis.experiment_figures import (
    PAPER_PWM_FREQUENCY_HZ,
    figure_dynamic_stiffness,
    figure_frequency_response,
    figure_projection,
    figure_pwm_sweep,
    figure_robustness,
    figure_step_responses,
)
from pam_joint_control.analysis.feasibility import pair_region_corners
from pam_joint_control.analysis.step_response import StepResponseMetrics
from pam_joint_control.core.muscle import MuscleGeometry

FREQUENCIES = (0.5, 2.0, 8.0)


@pytest.fixture
def close_after():
    """Close every figure a test made, pass or fail."""
    yield
    plt.close("all")


def _data_lines(axis):
    """Lines that carry data (labelled), not the reference lines drawn across an axis."""
    return [line for line in axis.lines if not line.get_label().startswith("_")]


# -- dynamic stiffness -----------------------------------------------------------------------


def _stiffness_rows(closed_nan_at=None):
    rows = []
    for plant in ("physical", "ideal"):  # not alphabetical: columns follow the rows
        for mode in ("torque", "impedance"):
            for stiffness in (2.0, 5.0):
                for frequency in reversed(FREQUENCIES):  # unsorted: lines are sorted by frequency
                    closed = math.nan if stiffness == closed_nan_at else 1.5 * stiffness
                    rows.append(
                        {
                            "plant": plant,
                            "mode": mode,
                            "commanded_stiffness_nm_per_rad": stiffness,
                            "frequency_hz": frequency,
                            "stiffness_magnitude_nm_per_rad": stiffness * (1.0 + 0.1 * frequency),
                            "stiffness_phase_deg": 3.0 * frequency,
                            "closed_valve_stiffness_nm_per_rad": closed,
                            "run": "extra key, ignored",
                        }
                    )
    return rows


def test_dynamic_stiffness_has_a_line_per_mode_and_stiffness_in_each_panel(close_after):
    figure = figure_dynamic_stiffness(_stiffness_rows())
    assert isinstance(figure, Figure)
    assert len(figure.axes) == 4
    assert figure.get_suptitle().startswith("Joint stiffness measured on the test rig")
    axes = np.array(figure.axes).reshape(2, 2)
    assert [axis.get_title() for axis in axes[0]] == ["plant: physical", "plant: ideal"]
    for magnitude, phase in zip(axes[0], axes[1]):
        assert magnitude.get_xscale() == "log" and magnitude.get_yscale() == "log"
        assert phase.get_xscale() == "log"
        curves = [line for line in _data_lines(magnitude) if "S_d" in line.get_label()]
        assert len(curves) == 4  # 2 modes x 2 stiffnesses
        assert len([line for line in _data_lines(phase) if "S_d" in line.get_label()]) == 4
        for line in curves:
            assert list(line.get_xdata()) == sorted(FREQUENCIES)
            style = "--" if line.get_label().startswith("torque") else "-"
            assert line.get_linestyle() == style
        by_stiffness = {}
        for line in curves:
            by_stiffness.setdefault(line.get_label().split("S_d ")[1], set()).add(line.get_color())
        assert all(len(colors) == 1 for colors in by_stiffness.values())  # one colour per S_d
        assert len({c for colors in by_stiffness.values() for c in colors}) == 2
        dotted = [line for line in magnitude.lines if line.get_linestyle() == ":"]
        assert sorted(line.get_ydata()[0] for line in dotted) == [2.0, 5.0]
        closed = [line for line in magnitude.lines if line.get_marker() == "<"]
        assert sorted(line.get_ydata()[0] for line in closed) == [3.0, 7.5]
        assert [line.get_label() for line in closed].count("valves closed") == 1
        assert all(line.get_xdata()[0] == max(FREQUENCIES) for line in closed)


def test_dynamic_stiffness_skips_the_closed_valve_marker_without_a_measurement(close_after):
    figure = figure_dynamic_stiffness(_stiffness_rows(closed_nan_at=5.0))
    for magnitude in np.array(figure.axes).reshape(2, 2)[0]:
        closed = [line for line in magnitude.lines if line.get_marker() == "<"]
        assert [line.get_ydata()[0] for line in closed] == [3.0]


# -- frequency response ----------------------------------------------------------------------


def _response_rows():
    rows = []
    for loop in ("torque", "force"):
        for law in ("pid", "sliding mode"):
            for frequency in FREQUENCIES:
                rows.append(
                    {
                        "loop": loop,
                        "law": law,
                        "frequency_hz": frequency,
                        "gain": 1.0 / (1.0 + frequency / 4.0),
                        "phase_deg": -10.0 * frequency,
                    }
                )
    return rows


def test_frequency_response_ticks_only_the_finite_minus_3db_points(close_after):
    minus_3db = {
        ("torque", "pid"): 4.0,
        ("torque", "sliding mode"): math.nan,
        ("force", "pid"): 6.5,
    }
    figure = figure_frequency_response(_response_rows(), minus_3db)  # (force, sliding) missing
    assert isinstance(figure, Figure)
    assert len(figure.axes) == 4
    axes = np.array(figure.axes).reshape(2, 2)
    assert [axis.get_title() for axis in axes[0]] == ["torque loop", "force loop"]
    for magnitude, phase in zip(axes[0], axes[1]):
        assert magnitude.get_xscale() == "log" and phase.get_xscale() == "log"
        curves = [line for line in magnitude.lines if line.get_marker() == "o"]
        assert len(curves) == 2 and len(phase.lines) == 2
        for line in curves:
            gains = 1.0 / (1.0 + np.asarray(FREQUENCIES) / 4.0)
            np.testing.assert_allclose(line.get_ydata(), 20.0 * np.log10(gains))
        minus_3db_lines = [line for line in magnitude.lines if line.get_label() == "-3 dB"]
        assert len(minus_3db_lines) == 1 and minus_3db_lines[0].get_ydata()[0] == -3.0
    torque, force = axes[0]
    ticks = {
        axis: [line for line in axis.lines if line.get_marker() == "|"] for axis in (torque, force)
    }
    assert [line.get_xdata()[0] for line in ticks[torque]] == [4.0]
    assert [line.get_xdata()[0] for line in ticks[force]] == [6.5]
    assert ticks[torque][0].get_ydata()[0] == -3.0
    labels = [text.get_text() for text in torque.get_legend().get_texts()]
    assert "pid: -3 dB at 4 Hz" in labels and "sliding mode: -3 dB not reached" in labels
    labels = [text.get_text() for text in force.get_legend().get_texts()]
    assert "sliding mode: -3 dB not reached" in labels


# -- robustness ------------------------------------------------------------------------------


def _robustness_rows(plants=5, drop_last=False):
    rng = np.random.default_rng(1)
    rows = []
    for controller in ("pid", "sliding mode"):
        for duty_map in ("linear", "calibrated"):
            for plant in range(plants - (drop_last and duty_map == "calibrated")):
                rows.append(
                    {
                        "controller": controller,
                        "duty_map": duty_map,
                        "plant": plant,
                        "torque_rms_error_pct": float(rng.uniform(1.0, 20.0)),
                        "stiffness_rms_error_pct": float(rng.uniform(0.5, 10.0)),
                    }
                )
    return rows


def test_robustness_draws_a_box_and_the_points_per_controller_and_map(close_after):
    rows = _robustness_rows()
    figure = figure_robustness(rows)
    assert isinstance(figure, Figure)
    assert len(figure.axes) == 2
    assert "5 plants" in figure.get_suptitle()
    for axis, key in zip(figure.axes, ("torque_rms_error_pct", "stiffness_rms_error_pct")):
        assert axis.get_yscale() == "log"
        assert len(axis.patches) == 4  # boxes: 2 controllers x 2 maps
        assert len(axis.collections) == 4  # the jittered points
        assert all(len(points.get_offsets()) == 5 for points in axis.collections)
        assert [tick.get_text() for tick in axis.get_xticklabels()] == ["pid", "sliding mode"]
        values = [row[key] for row in rows if row["controller"] == "pid"][:5]  # pid, linear
        levels = [line.get_ydata()[0] for line in axis.lines if len(set(line.get_ydata())) == 1]
        for end in np.percentile(values, [5, 95]):  # a cap (flat line) at each, not at a point
            assert min(abs(level - end) for level in levels) < 1e-9
        points = np.sort(axis.collections[0].get_offsets()[:, 1])
        np.testing.assert_allclose(points, np.sort(values))
    legend = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert legend == ["map: linear", "map: calibrated"]


def test_robustness_title_gives_the_range_of_plant_counts(close_after):
    figure = figure_robustness(_robustness_rows(plants=5, drop_last=True))
    assert "4-5 plants" in figure.get_suptitle()


# -- PWM sweep -------------------------------------------------------------------------------


def _pwm_rows(air=True):
    rows = []
    for law, duty_map in (("pid", "linear"), ("sliding mode", "linear"), ("pid", "calibrated")):
        for frequency in (800.0, 50.0, 200.0):
            measured = air and law == "pid"
            rows.append(
                {
                    "law": law,
                    "duty_map": duty_map,
                    "pwm_frequency_hz": frequency,
                    "torque_rms_error_pct": 1000.0 / frequency,
                    "stiffness_rms_error_pct": 500.0 / frequency,
                    "valve_switchings_per_s": 2.0 * frequency,
                    "air_normal_litres_per_min": 10.0 + frequency / 100.0
                    if measured
                    else math.nan,
                }
            )
    return rows


def test_pwm_sweep_has_three_shared_panels_with_a_line_per_law_and_map(close_after):
    figure = figure_pwm_sweep(_pwm_rows())
    assert isinstance(figure, Figure)
    assert len(figure.axes) == 3
    error, switching, air = figure.axes
    for axis in (error, switching, air):
        assert axis.get_xscale() == "log"
        assert error.get_shared_x_axes().joined(error, axis)
        paper = [line for line in axis.lines if line.get_label() == "paper"]
        assert len(paper) == 1
        assert list(paper[0].get_xdata()) == [PAPER_PWM_FREQUENCY_HZ] * 2
        assert paper[0].get_linestyle() == ":"
    assert len(error.lines) == 2 * 3 + 1  # torque and stiffness per (law, map), and the paper's
    assert len(switching.lines) == 3 + 1
    assert len(air.lines) == 2 + 1  # the sliding-mode law's air is not measured
    for line in switching.lines[:-1]:
        assert list(line.get_xdata()) == [50.0, 200.0, 800.0]
    assert "paper" in [text.get_text() for text in error.get_legend().get_texts()]
    assert not air.texts


def test_pwm_sweep_says_so_when_no_air_was_measured(close_after):
    figure = figure_pwm_sweep(_pwm_rows(air=False))
    air = figure.axes[2]
    assert len(air.lines) == 1  # only the paper's frequency
    assert [text.get_text() for text in air.texts] == ["air consumption not measured"]


# -- step responses --------------------------------------------------------------------------


def _series(name, metrics=None):
    time = np.linspace(0.0, 1.0, 101)
    reference = (time >= 0.2).astype(float)
    response = reference * (1.0 - np.exp(-np.clip(time - 0.2, 0.0, None) / 0.05))
    one = {
        "name": name,
        "time_s": time,
        "reference": reference,
        "response": response,
        "unit": "N m",
    }
    if metrics is not None:
        one["metrics"] = metrics
    return one


def test_step_responses_one_panel_per_series_with_metrics_boxes(close_after):
    series = [
        _series("torque", {"rise_time_s": 0.11, "overshoot_pct": 2.5, "settling_time_s": 0.2}),
        _series("stiffness"),
        _series("force", StepResponseMetrics(0.05, 0.0, 0.3, math.nan, 1.0, 0.0)),
    ]
    figure = figure_step_responses(series)
    assert isinstance(figure, Figure)
    assert len(figure.axes) == 3  # a 2 x 2 grid, the empty fourth panel removed
    for axis, one in zip(figure.axes, series):
        assert axis.get_title() == one["name"]
        reference, response = axis.lines
        assert reference.get_linestyle() == "--" and response.get_linestyle() == "-"
        np.testing.assert_array_equal(response.get_ydata(), one["response"])
        assert axis.get_ylabel() == f"{one['name']} [N m]"
    torque, stiffness, force = figure.axes
    assert len(torque.texts) == 1 and "overshoot 2.5 %" in torque.texts[0].get_text()
    assert "rise time 0.11 s" in torque.texts[0].get_text()
    assert not stiffness.texts
    assert "settling time: none" in force.texts[0].get_text()


def test_step_responses_single_series_is_one_panel(close_after):
    figure = figure_step_responses([_series("torque")])
    assert len(figure.axes) == 1


# -- projection ------------------------------------------------------------------------------


GEOMETRY = MuscleGeometry()
SUPPLY = 400e3


def _profile(samples=200):
    phase = np.linspace(0.0, 2.0 * np.pi, samples)
    angle = 0.2 * np.sin(phase)
    corners = pair_region_corners(0.0, SUPPLY, GEOMETRY)
    torque_max, stiffness_max = corners[1, 0], corners[2, 1]
    torque = 1.2 * torque_max * np.sin(phase)
    stiffness = 0.3 * stiffness_max * (1.0 + 0.2 * np.cos(phase))
    return angle, torque, stiffness, np.abs(torque) > torque_max  # as if the allocator said so


def test_projection_counts_and_colours_the_projected_samples(close_after):
    angle, torque, stiffness, projected = _profile()
    assert 0 < projected.sum() < projected.size
    figure = figure_projection(GEOMETRY, SUPPLY, angle, torque, stiffness, projected)
    assert isinstance(figure, Figure)
    assert len(figure.axes) == 1
    axis = figure.axes[0]
    count = int(re.search(r"(\d+) of (\d+) samples projected", figure.get_suptitle()).group(1))
    assert count == int(projected.sum())
    assert f"of {projected.size} samples" in figure.get_suptitle()
    feasible, clipped = axis.collections
    assert len(feasible.get_offsets()) == int((~projected).sum())
    assert len(clipped.get_offsets()) == int(projected.sum())
    np.testing.assert_allclose(clipped.get_facecolor()[0][:3], (1.0, 0.0, 0.0))
    assert len(axis.patches) == 1  # the region at the median angle, filled
    assert len(axis.lines) == 3  # its outline, and those at the smallest and largest angles
    corners = pair_region_corners(float(np.median(angle)), SUPPLY, GEOMETRY)
    np.testing.assert_allclose(axis.lines[0].get_xdata()[:4], corners[:, 0])


def test_projection_at_one_angle_draws_one_region_and_checks_shapes(close_after):
    angle, torque, stiffness, projected = _profile(20)
    figure = figure_projection(
        GEOMETRY, SUPPLY, np.zeros_like(angle), torque, stiffness, np.zeros_like(projected)
    )
    assert len(figure.axes[0].lines) == 1
    assert "0 of 20 samples projected" in figure.get_suptitle()
    with pytest.raises(ValueError):
        figure_projection(GEOMETRY, SUPPLY, angle, torque, stiffness, projected[:-1])
