"""The weak-axis analysis: the filter fed a regional gradient, rotated by a heading error."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import place_task
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.weak_axis_check import RegionalFilter, main, regional_mean_gradient
from geomagnav.field import FieldGrid


def test_heading_error_rotates_the_gradient_rows(grid: FieldGrid) -> None:
    """With north off by 90°, the gradient's ∂/∂n column is the true ∂/∂e and its ∂/∂e column −∂/∂n."""
    g = np.array([[7.6, 1.0], [1.1, 0.7], [4.3, 0.7]])
    nav = RegionalFilter(g)
    nav.delta = np.array([np.pi / 2, 0.0])
    rotated = nav.gradient(NavCore(2, NavConfig(), grid))
    np.testing.assert_allclose(rotated[0], np.column_stack([g[:, 1], -g[:, 0]]), atol=1e-12)
    np.testing.assert_allclose(rotated[1], g, atol=1e-12)


def test_regional_filter_reaches_lobito_without_noise(grid: FieldGrid) -> None:
    mean = regional_mean_gradient(grid, points=200)
    assert mean[0, 0] == pytest.approx(7.6, abs=0.3)  # X grows northward by ~7.6 nT/km here
    ep = run_tasks(RegionalFilter(mean), [place_task(grid.region, "Luanda", "Lobito")], NavConfig(), grid,
                   seed=0, progress=False).episodes[0]
    assert ep.success
    assert ep.path_km < 1.3 * ep.straight_km


def test_main_prints_one_row_per_variant(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--tasks", "5", "--seed", "3", "--heading-errors", "2"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ") and "%" not in line]
    assert [r.split(" | ")[0] for r in rows] == ["| true local gradient, true heading",
                                                 "| regional mean gradient, true heading",
                                                 "| regional mean gradient, heading error σ = 2°",
                                                 "| map-free: its own fit's G",
                                                 "| map-free but the regional mean, turned by its own north"]
