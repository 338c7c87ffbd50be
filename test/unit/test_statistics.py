"""Summaries, bootstrap intervals, ranks and sensitivity (statistics.py), against known answers."""

import math

import numpy as np
import pytest

from pam_joint_control.analysis.statistics import (
    bootstrap_ci,
    paired_ratio_ci,
    percentile_summary,
    ranks,
    sensitivity,
    spearman_correlation,
)


def test_percentile_summary_of_1_to_101_and_nan_left_out():
    summary = percentile_summary(np.append(np.arange(1.0, 102.0), [np.nan]))
    assert summary == (51.0, 6.0, 96.0, 51.0, 101)
    # A diverged run (inf) is the worst, not absent: it stays in and moves the median up.
    diverged = percentile_summary(np.append(np.arange(1.0, 101.0), [np.inf, np.nan]))
    assert diverged.n == 101 and diverged.median == 51.0 and diverged.mean == np.inf
    assert percentile_summary([]).n == 0 and math.isnan(percentile_summary([np.nan]).median)


def test_bootstrap_ci_of_a_normal_median_has_the_asymptotic_width():
    sigma, n, true_median = 2.0, 4000, 10.0
    values = np.random.default_rng(11).normal(true_median, sigma, n)
    interval = bootstrap_ci(values)
    assert interval.low < true_median < interval.high
    assert interval.low < interval.estimate < interval.high and interval.n == n
    # The sample median's standard error is sqrt(pi/2) sigma / sqrt(n) = 1.2533 sigma / sqrt(n);
    # a 95 % interval spans 2 * 1.96 of it: 0.155 here.
    expected_width = 2.0 * 1.96 * 1.2533 * sigma / math.sqrt(n)
    assert expected_width == pytest.approx(0.1554, abs=1e-4)
    assert interval.high - interval.low == pytest.approx(expected_width, rel=0.2)
    # Seeded: the same interval again; another seed, another (close) one.
    assert bootstrap_ci(values) == interval
    assert bootstrap_ci(values, seed=1) != interval


def test_bootstrap_ci_of_the_mean_and_of_a_statistic_without_axis():
    values = np.random.default_rng(12).normal(0.0, 1.0, 2500)
    interval = bootstrap_ci(values, np.mean, confidence=0.9, resamples=1000)
    # 90 %: +-1.645 sigma / sqrt(n) = +-0.0329.
    assert interval.high - interval.low == pytest.approx(2 * 1.645 / 50.0, rel=0.15)
    by_row = bootstrap_ci(values, lambda sample: float(np.mean(sample)), 0.9, resamples=1000)
    assert by_row == interval  # the same draws, row by row
    with pytest.raises(ValueError, match="at least two"):
        bootstrap_ci([1.0, np.nan])


def test_paired_ratio_and_difference():
    rng = np.random.default_rng(13)
    b = rng.uniform(1.0, 3.0, 500)
    a = 1.5 * b * np.exp(rng.normal(0.0, 0.05, b.size))  # a is 50 % larger, 5 % scatter
    ratio = paired_ratio_ci(a, b)
    assert ratio.low < 1.5 < ratio.high
    # The scatter of the ratio is 5 %; its median's interval is about 2 * 1.96 * 1.25 * 0.075
    # / sqrt(500) = 0.016 wide. Resampling pairs keeps the spread of b out of it.
    assert ratio.high - ratio.low < 0.03
    a[0] = b[0] = np.inf  # both diverged: the ratio is unknown and left out
    assert paired_ratio_ci(a, b).n == 499
    a[0], b[0] = np.inf, 1.0  # only a diverged: the ratio is infinite, the worst, and stays
    assert paired_ratio_ci(a, b).n == 500
    with pytest.raises(ValueError, match="one length"):
        paired_ratio_ci(a, b[:-1])


def test_ranks_average_ties():
    assert ranks([3.0, 1.0, 2.0, 2.0, 5.0, 2.0]).tolist() == [5.0, 1.0, 3.0, 3.0, 6.0, 3.0]
    assert ranks([1.0, 1.0]).tolist() == [1.5, 1.5]


def test_spearman_of_a_monotone_transform_is_one():
    x = np.random.default_rng(14).uniform(-3.0, 3.0, 300)
    assert spearman_correlation(x, np.exp(x) + x**3) == pytest.approx(1.0, abs=1e-12)
    assert spearman_correlation(x, -np.arctan(5 * x)) == pytest.approx(-1.0, abs=1e-12)
    # By hand: ranks (1, 2, 3, 4) and (2, 1, 4, 3), d^2 sum 4: 1 - 6 * 4 / (4 * 15) = 0.6.
    assert spearman_correlation([1, 2, 3, 4], [20, 10, 40, 30]) == pytest.approx(0.6)
    assert math.isnan(spearman_correlation([1, 2, 3], [5, 5, 5]))


def test_sensitivity_recovers_a_linear_model():
    rng = np.random.default_rng(15)
    n = 2000
    x1, x2, x3 = rng.normal(0, 1, n), rng.normal(0, 1, n), rng.normal(0, 1, n)
    y = 3.0 * x1 + 0.5 * x2 + rng.normal(0, 0.5, n)  # x3 does nothing
    result = sensitivity({"x3": x3, "x2": x2, "x1": x1}, y)
    assert result.ranking() == ["x1", "x2", "x3"]
    # Standard deviation of y: sqrt(9 + 0.25 + 0.25) = 3.082; SRC_i = b_i sd(x_i) / sd(y).
    sd_y = math.sqrt(9.5)
    assert result.factors["x1"].standardized_coefficient == pytest.approx(3.0 / sd_y, abs=0.02)
    assert result.factors["x2"].standardized_coefficient == pytest.approx(0.5 / sd_y, abs=0.02)
    assert abs(result.factors["x3"].standardized_coefficient) < 0.02
    # R^2 = 9.25 / 9.5; shares of it 9 / 9.25 and 0.25 / 9.25.
    assert result.r_squared == pytest.approx(9.25 / 9.5, abs=0.01)
    assert result.factors["x1"].variance_share == pytest.approx(9.0 / 9.25, abs=0.01)
    assert result.factors["x2"].variance_share == pytest.approx(0.25 / 9.25, abs=0.01)
    assert sum(f.variance_share for f in result.factors.values()) == pytest.approx(1.0)
    assert result.factors["x1"].spearman > result.factors["x2"].spearman > 0.1
    assert abs(result.factors["x3"].spearman) < 0.06
    assert result.n == n


def test_sensitivity_refuses_constant_factors_and_leaves_out_failed_runs():
    x = np.arange(10.0)
    with pytest.raises(ValueError, match="constant.*flat"):
        sensitivity({"x": x, "flat": np.ones(10)}, 2 * x + np.sin(x))
    y = 2 * x + np.sin(x)
    y[3] = np.nan
    assert sensitivity({"x": x}, y).n == 9
