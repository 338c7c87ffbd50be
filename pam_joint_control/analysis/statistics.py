"""Summaries, bootstrap confidence intervals and sensitivity of batch results (pure numpy).

For comparing runs (a metric over seeds or parameter draws): ``percentile_summary`` of one set;
``bootstrap_ci`` (percentile bootstrap, seeded, resamples drawn as one index array in chunks);
``paired_ratio_ci`` and ``paired_difference_ci`` for two sets measured on the same draws; and
``sensitivity``, which ranks input factors by their standardized regression coefficients and
Spearman rank correlations with an output.

Non-finite values (a failed run's NaN) are left out everywhere, in pairs for the paired functions,
and counted out of ``n``.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

# Resampled values held in memory at once (float64: 16 MB).
_CHUNK_VALUES = 2_000_000


class PercentileSummary(NamedTuple):
    """Median, 5th and 95th percentiles, mean, and the number of finite values."""

    median: float
    p5: float
    p95: float
    mean: float
    n: int


class ConfidenceInterval(NamedTuple):
    """``estimate`` (the statistic of the data) and its [low, high] bootstrap interval."""

    estimate: float
    low: float
    high: float
    confidence: float
    n: int


class FactorSensitivity(NamedTuple):
    """One factor's effect on the output.

    ``standardized_coefficient``: output standard deviations per factor standard deviation, from
    least squares on all factors together. ``variance_share``: its square over the sum of all
    squares, the factor's share of the explained variance (exact for uncorrelated factors, as
    independent draws give). ``spearman``: the rank correlation of factor and output, which sees
    any monotone effect, linear or not.
    """

    standardized_coefficient: float
    variance_share: float
    spearman: float


class Sensitivity(NamedTuple):
    """Per-factor sensitivities (in the order given) and the linear regression's R^2."""

    factors: dict
    r_squared: float
    n: int

    def ranking(self) -> list:
        """Factor names, largest |standardized coefficient| first."""
        return sorted(
            self.factors, key=lambda name: -abs(self.factors[name].standardized_coefficient)
        )


def _known(values) -> np.ndarray:
    """Return ``values`` without NaN.

    An unknown is left out; an infinity (a run that diverged, scored as the worst) stays in and
    pulls the statistics its way.
    """
    values = np.asarray(values, dtype=float).reshape(-1)
    return values[~np.isnan(values)]


def percentile_summary(values) -> PercentileSummary:
    """Return median, p5, p95, mean and n of ``values`` less NaN (all NaN and n = 0 if none).

    Infinities stay in (``_known``).
    """
    values = _known(values)
    if values.size == 0:
        return PercentileSummary(np.nan, np.nan, np.nan, np.nan, 0)
    median, p5, p95 = np.percentile(values, [50.0, 5.0, 95.0])
    return PercentileSummary(
        float(median), float(p5), float(p95), float(values.mean()), values.size
    )


def _statistic_rows(statistic: Callable, samples: np.ndarray) -> np.ndarray:
    """``statistic`` of each row: with ``axis=1`` if it takes one, else row by row."""
    try:
        result = np.asarray(statistic(samples, axis=1), dtype=float)
    except TypeError:
        result = np.array([statistic(row) for row in samples], dtype=float)
    if result.shape != (samples.shape[0],):
        raise ValueError("the statistic must reduce a sample to one number")
    return result


def bootstrap_ci(
    values,
    statistic: Callable = np.median,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> ConfidenceInterval:
    """Return the percentile-bootstrap confidence interval of ``statistic`` of ``values``.

    ``resamples`` samples of the finite values, drawn with replacement by a generator seeded with
    ``seed`` (same inputs, same interval); the interval is the (1 - confidence)/2 and
    (1 + confidence)/2 quantiles of the statistic over them. ``statistic`` takes an array and,
    for speed, an ``axis`` keyword (numpy's reductions do). Raises ValueError with fewer than two
    finite values or a confidence outside (0, 1).
    """
    values = _known(values)
    if values.size < 2:
        raise ValueError(f"a bootstrap needs at least two finite values, got {values.size}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), not {confidence}")
    if resamples < 1:
        raise ValueError("resamples must be positive")
    generator = np.random.default_rng(seed)
    chunk = max(1, _CHUNK_VALUES // values.size)
    statistics = []
    for done in range(0, resamples, chunk):
        draws = generator.integers(
            0, values.size, size=(min(chunk, resamples - done), values.size)
        )
        statistics.append(_statistic_rows(statistic, values[draws]))
    statistics = np.concatenate(statistics)
    tail = 0.5 * (1.0 - confidence)
    low, high = np.quantile(statistics, [tail, 1.0 - tail])
    return ConfidenceInterval(
        float(statistic(values)), float(low), float(high), float(confidence), values.size
    )


def _pairs(a, b):
    a = np.asarray(a, dtype=float).reshape(-1)
    b = np.asarray(b, dtype=float).reshape(-1)
    if a.shape != b.shape:
        raise ValueError(f"paired samples must have one length, not {a.size} and {b.size}")
    return a, b


def paired_ratio_ci(
    a,
    b,
    statistic: Callable = np.median,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> ConfidenceInterval:
    """Return the bootstrap interval of ``statistic`` (the median) of the paired ratios a_i / b_i.

    a_i and b_i are measured on the same draw (seed, parameters), so the pairs are resampled
    together; a pair whose ratio is unknown (NaN: both infinite, 0/0) is left out, an infinite
    ratio (a_i diverged, b_i did not) stays in. Arguments as for bootstrap_ci.
    """
    a, b = _pairs(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = a / b
    return bootstrap_ci(ratio, statistic, confidence, resamples, seed)


def ranks(values) -> np.ndarray:
    """Ranks 1..n of ``values``, tied values given the mean of the ranks they span."""
    values = np.asarray(values, dtype=float).reshape(-1)
    order = np.argsort(values, kind="mergesort")
    ordered = values[order]
    starts_group = np.concatenate([[True], ordered[1:] != ordered[:-1]])
    group = np.cumsum(starts_group) - 1
    starts = np.flatnonzero(starts_group)
    ends = np.concatenate([starts[1:], [values.size]])  # exclusive
    result = np.empty(values.size)
    result[order] = (0.5 * (starts + ends - 1) + 1.0)[group]
    return result


def spearman_correlation(x, y) -> float:
    """Spearman's rank correlation of x and y: Pearson's of their ranks, ties averaged.

    NaN if either is constant.
    """
    rank_x, rank_y = ranks(x), ranks(y)
    if rank_x.size != rank_y.size:
        raise ValueError("x and y must have one length")
    rank_x, rank_y = rank_x - rank_x.mean(), rank_y - rank_y.mean()
    scale = np.sqrt(np.sum(rank_x * rank_x) * np.sum(rank_y * rank_y))
    return float(np.sum(rank_x * rank_y) / scale) if scale > 0.0 else float("nan")


def sensitivity(factors: dict, output) -> Sensitivity:
    """Return each factor's standardized regression coefficient, variance share and Spearman rho.

    ``factors``: name -> per-run values of an input (any units); ``output``: the per-run result.
    Runs with a non-finite value anywhere are left out. The coefficients come from least squares
    of the standardized output on all standardized factors together (plus an intercept); R^2 is
    that regression's. Raises ValueError if a factor or the output is constant or there are not
    more runs than factors.
    """
    names = list(factors)
    if not names:
        raise ValueError("no factors")
    output = np.asarray(output, dtype=float).reshape(-1)
    columns = [np.asarray(factors[name], dtype=float).reshape(-1) for name in names]
    if any(column.shape != output.shape for column in columns):
        raise ValueError("every factor needs one value per output value")
    matrix = np.column_stack(columns)
    keep = np.isfinite(output) & np.all(np.isfinite(matrix), axis=1)
    matrix, output = matrix[keep], output[keep]
    if output.size <= len(names) + 1:
        raise ValueError(f"{output.size} usable runs for {len(names)} factors: too few")
    spread = matrix.std(axis=0)
    if np.any(spread == 0.0) or output.std() == 0.0:
        constant = [name for name, s in zip(names, spread) if s == 0.0] or ["the output"]
        raise ValueError(f"constant, so no sensitivity: {', '.join(constant)}")
    standardized = (matrix - matrix.mean(axis=0)) / spread
    target = (output - output.mean()) / output.std()
    design = np.column_stack([standardized, np.ones(output.size)])
    solution = np.linalg.lstsq(design, target, rcond=None)[0]
    coefficients = solution[:-1]
    residual = target - design @ solution
    r_squared = 1.0 - float(np.sum(residual * residual) / np.sum(target * target))
    squares = coefficients * coefficients
    shares = squares / squares.sum() if squares.sum() > 0.0 else np.full(len(names), np.nan)
    return Sensitivity(
        {
            name: FactorSensitivity(
                float(coefficient), float(share), spearman_correlation(matrix[:, i], output)
            )
            for i, (name, coefficient, share) in enumerate(zip(names, coefficients, shares))
        },
        r_squared,
        int(output.size),
    )
