"""A vehicle's action against the number of vehicles flown beside it (analysis.batch_dependence)."""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis.batch_dependence import splits


class RowWise:
    """A policy that computes each vehicle's action from its own inputs alone, element by element."""

    def predict(self, x: np.ndarray, state: Any, starts: np.ndarray, deterministic: bool = True) -> tuple:
        return np.tanh(x[:, :2] - 0.5 * x[:, 2:4]).astype(np.float32), None


class Coupled:
    """A policy whose action is shifted by the batch's mean input: every vehicle's action depends on the others."""

    def predict(self, x: np.ndarray, state: Any, starts: np.ndarray, deterministic: bool = True) -> tuple:
        return np.tanh(x[:, :2] + x[:, :2].mean(axis=0)), None


def test_a_row_wise_policy_gives_each_vehicle_the_same_action_in_any_batch() -> None:
    out = splits(RowWise(), 6, 20, seed=0)
    assert [s.alone for s in out] == [1, 10, 19]
    assert all(s.largest == 0.0 and s.differing == 0.0 for s in out)


def test_a_coupled_policy_is_seen_to_depend_on_its_batch() -> None:
    out = splits(Coupled(), 6, 20, seed=0)
    assert all(s.largest > 1e-3 and s.differing == 1.0 for s in out)
