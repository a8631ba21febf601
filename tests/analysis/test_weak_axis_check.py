"""The weak-axis analysis: the filter fed a regional gradient, rotated by a heading error."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.weak_axis_check import (
    NorthState,
    RegionalFilter,
    estimate_north,
    main,
    progress_per_km,
    regional_mean_gradient,
    rotate_rows,
)
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import place_task
from geomagnav.experiments.evaluate import Run, run_tasks
from geomagnav.experiments.metrics import Episode
from geomagnav.field import FieldGrid


def test_heading_error_rotates_the_gradient_rows(grid: FieldGrid) -> None:
    """With north off by 90°, the gradient's ∂/∂n column is the true ∂/∂e and its ∂/∂e column −∂/∂n."""
    g = np.array([[7.6, 1.0], [1.1, 0.7], [4.3, 0.7]])
    nav = RegionalFilter(g)
    nav.delta = np.array([np.pi / 2, 0.0])
    rotated = nav.gradient(NavCore(2, NavConfig(), grid))
    # cos(π/2) is 6e-17, not 0: float64 rounding of a rotation of ~10 nT/km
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
    out = capsys.readouterr().out
    first_table = out.split("\n\n")[1].splitlines()[2:]
    assert [r.split(" | ")[0] for r in first_table] == [
        "| true local gradient, true heading", "| regional mean gradient, true heading",
        "| regional mean gradient, heading error σ = 2°", "| regional mean gradient, its own maximum-likelihood north",
        "| true local gradient, its own maximum-likelihood north", "| map-free: its own fit's G",
        "| map-free but the regional mean, turned by its own north"]
    assert "| `ppo-lstm-dagger-noise` (map-free; SR / SPL" in out  # the progress table's student row


def test_estimate_north_recovers_the_rotation_of_a_linear_field() -> None:
    """On B = B0 + G R(δ) p without noise, an L-shaped track gives back δ to the 0.5° grid."""
    g = np.array([[7.6, 1.0], [1.1, 0.7], [4.3, 0.7]])
    delta = np.radians([30.0, -100.0, 2.0])
    track = np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0], [6.0, 3.0], [6.0, 6.0]])  # km
    ns = NorthState.empty(3)
    for p in track:
        pos = np.repeat(p[None], 3, axis=0)
        estimate_north(ns, g, pos, 40000.0 + np.einsum("nci,ni->nc", rotate_rows(g, delta), pos), 0.995)
    np.testing.assert_allclose(np.degrees(ns.delta), [30.0, -100.0, 2.0], atol=0.25)


def test_progress_per_km_is_one_on_a_straight_approach_and_zero_across() -> None:
    """A track straight at the target gains 1 km per km; one flown across it at constant distance 0."""
    target = np.array([200.0, 0.0])
    straight = np.column_stack([np.arange(0.0, 160.0, 3.0), np.zeros(54)])
    angles = np.arange(54) * 3.0 / 150.0  # along a circle of radius 150 km round the target
    across = target + 150.0 * np.column_stack([-np.cos(angles), np.sin(angles)])
    run = Run("test", [], [Episode(straight, target, False), Episode(across, target, False)])
    profile = progress_per_km(Run("test", [], run.episodes[:1]), (0, 15, 30, 60))
    np.testing.assert_allclose(profile, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(progress_per_km(Run("test", [], run.episodes[1:]), (0, 15, 30, 60)), 0.0, atol=1e-9)
