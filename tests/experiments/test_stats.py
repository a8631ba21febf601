"""The paired tests of two navigators on the same tasks, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.experiments.stats import mcnemar_p, paired_bootstrap_interval


def test_mcnemar_is_the_binomial_test_of_the_discordant_tasks() -> None:
    """8 tasks only a reached, 1 only b, 5 both, 6 neither: p = 2 (C(9,0) + C(9,1)) / 2^9 = 20 / 512."""
    a = np.array([True] * 8 + [False] + [True] * 5 + [False] * 6)
    b = np.array([False] * 8 + [True] + [True] * 5 + [False] * 6)
    assert mcnemar_p(a, b) == pytest.approx(20 / 512, rel=1e-12)  # exact arithmetic up to float rounding
    assert mcnemar_p(a, a) == 1.0  # no discordant task: nothing to tell them apart
    with pytest.raises(ValueError, match="one per task each"):
        mcnemar_p(a, b[:-1])


def test_the_paired_bootstrap_of_a_constant_shift_is_that_shift() -> None:
    """Every per-task difference 0.1: every resampled mean is 0.1 (tolerance 1e-12, float sums of 50 terms)."""
    b = np.random.default_rng(1).uniform(0, 1, 50)
    iv = paired_bootstrap_interval(b + 0.1, b)
    assert (iv.value, iv.low, iv.high, iv.n) == pytest.approx((0.1, 0.1, 0.1, 50), abs=1e-12)
    spread = paired_bootstrap_interval(np.r_[np.ones(25), np.zeros(25)], np.zeros(50))
    assert spread.low < 0.5 < spread.high and spread.value == 0.5  # half the tasks differ by 1
