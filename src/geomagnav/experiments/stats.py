"""95 % confidence intervals for the report: over tasks (SR, SPL, errors) and over seeds.

| interval | for | formula |
|---|---|---|
| Wilson score | a rate k/n (SR over n tasks) | (p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n) |
| normal | the mean of n per-task values (SPL terms, MSE) | x̄ ± z s/√n |
| Student t | the mean of K per-seed values (K small) | x̄ ± t_{0.975, K−1} s/√K |
| paired bootstrap | the mean difference of two navigators on the same tasks | percentiles of resampled means |

z = 1.959964 (two-sided 95 %). Wilson rather than the normal interval for rates because SR sits
near 0 or 1 for several navigators, where p̂ ± z √(p̂(1−p̂)/n) collapses to zero width.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

Z95 = 1.959963984540054


@dataclass(frozen=True)
class Interval:
    """A point estimate and its 95 % interval [low, high]; ``n`` values went into it."""

    value: float
    low: float
    high: float
    n: int

    @property
    def half_width(self) -> float:
        return (self.high - self.low) / 2

    def as_dict(self) -> dict[str, float | int]:
        return {"value": self.value, "low": self.low, "high": self.high, "n": self.n}


def wilson_interval(successes: int, n: int) -> Interval:
    """Wilson score interval of the rate ``successes / n``."""
    if n <= 0:
        raise ValueError("a rate needs at least one trial")
    p = successes / n
    z2 = Z95**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends: rounding could exclude p̂
    high = 1.0 if successes == n else min(1.0, centre + half)
    return Interval(p, low, high, n)


def _clip(iv: Interval, bounds: tuple[float, float] | None) -> Interval:
    if bounds is None or not np.isfinite(iv.low):
        return iv
    return Interval(iv.value, max(bounds[0], iv.low), min(bounds[1], iv.high), iv.n)


def mean_interval(values: Sequence[float] | np.ndarray, bounds: tuple[float, float] | None = None) -> Interval:
    """Normal-approximation interval of the mean of many values (one per task), clipped to the
    values' possible range ``bounds`` if given (SPL lies in [0, 1])."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    mean = float(x.mean())
    if len(x) == 1:
        return Interval(mean, math.nan, math.nan, 1)
    half = Z95 * float(x.std(ddof=1)) / math.sqrt(len(x))
    return _clip(Interval(mean, mean - half, mean + half, len(x)), bounds)


def t_interval(values: Sequence[float] | np.ndarray, bounds: tuple[float, float] | None = None) -> Interval:
    """Student-t interval of the mean of a few values (one per seed), clipped to ``bounds`` if
    given; no interval for one value."""
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        raise ValueError("no values")
    mean = float(x.mean())
    if len(x) == 1:
        return Interval(mean, math.nan, math.nan, 1)
    half = float(stats.t.ppf(0.975, len(x) - 1)) * float(x.std(ddof=1)) / math.sqrt(len(x))
    return _clip(Interval(mean, mean - half, mean + half, len(x)), bounds)


def mcnemar_p(a: Sequence[bool] | np.ndarray, b: Sequence[bool] | np.ndarray) -> float:
    """Two-sided exact McNemar p-value that two navigators flown on the same tasks succeed equally often: the
    binomial test of the tasks only one of them reached (1.0 when there are none)."""
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes need one per task each, got {a.shape} and {b.shape}")
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    if only_a + only_b == 0:
        return 1.0
    return float(stats.binomtest(only_a, only_a + only_b, 0.5).pvalue)


def paired_bootstrap_interval(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, seed: int = 0,
                              resamples: int = 2000) -> Interval:
    """The mean of the per-task differences a − b (e.g. SPL terms of two navigators on the same tasks) and its
    95 % percentile-bootstrap interval: tasks resampled with replacement, ``resamples`` times, seeded."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if d.ndim != 1 or len(d) == 0:
        raise ValueError(f"paired values need one per task each and at least one task, got shape {d.shape}")
    means = d[np.random.default_rng(seed).integers(0, len(d), (resamples, len(d)))].mean(axis=1)
    low, high = np.quantile(means, [0.025, 0.975])
    return Interval(float(d.mean()), float(low), float(high), len(d))
