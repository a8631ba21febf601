"""Metrics against values worked out by hand on small trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geomagnav.experiments.metrics import (
    Episode,
    heading_errors,
    is_false_success,
    smoothness_errors,
    summarize,
    wrap,
)


def test_wrap() -> None:
    np.testing.assert_allclose(wrap(np.array([math.pi, -math.pi, 3 * math.pi / 2, 0.1])),
                               [-math.pi, -math.pi, -math.pi / 2, 0.1])


def test_smoothness_by_hand() -> None:
    # Segments north, north-east, east, east: θ = 0, π/4, π/2, π/2.
    traj = np.array([[0, 0], [1, 0], [2, 1], [2, 2], [2, 3]], dtype=float)
    # Δθ = π/4, π/4, 0 -> Δ²θ = 0, -π/4
    np.testing.assert_allclose(smoothness_errors(traj), [0.0, -math.pi / 4], atol=1e-12)


def test_smoothness_wraps_across_south() -> None:
    # Segment directions 170°, -170°, 170°: each turn is ±20°, not ∓340°.
    a = np.radians([170.0, -170.0, 170.0])
    traj = np.vstack([[0.0, 0.0], np.cumsum(np.column_stack([np.cos(a), np.sin(a)]), axis=0)])
    np.testing.assert_allclose(smoothness_errors(traj), [math.radians(-40.0)], atol=1e-9)


def test_heading_errors_by_hand() -> None:
    # First segment due north while the target bears atan2(5, 1); the second heads straight at it.
    traj = np.array([[0, 0], [1, 0], [1, 1]], dtype=float)
    target = np.array([1.0, 5.0])
    np.testing.assert_allclose(heading_errors(traj, target), [-math.atan2(5, 1), 0.0], atol=1e-12)
    np.testing.assert_allclose(heading_errors(np.array([[0, 0], [1, 0]], float), np.array([0.0, 3.0])),
                               [-math.pi / 2])


def test_false_success_threshold() -> None:
    assert not is_false_success(True, 9.9, 100.0)  # within 10 km
    assert is_false_success(True, 10.1, 100.0)
    assert not is_false_success(True, 24.0, 500.0)  # within 5 % of 500 km
    assert is_false_success(True, 26.0, 500.0)
    assert not is_false_success(False, 300.0, 500.0)  # a failure is not a false success


def test_summary_by_hand() -> None:
    straight = Episode(np.array([[0, 0], [3, 0], [6, 0]], float), np.array([6.0, 0.0]), True)
    detour = Episode(np.array([[0, 0], [0, 4], [3, 4]], float), np.array([3.0, 0.0]), True)  # path 7, L* 3
    failed = Episode(np.array([[0, 0], [-4, 0]], float), np.array([100.0, 0.0]), False)
    false = Episode(np.array([[0, 0], [0, 30]], float), np.array([0.0, 200.0]), True)  # 170 km short
    m = summarize([straight, detour, failed, false], decision_times_s=[1.0, 3.0, 2.0])
    assert m["sr"] == 0.75
    # The false success counts in full: its path (30 km) is shorter than L* (200 km).
    assert m["spl"] == pytest.approx((1.0 + 3.0 / 7.0 + 0.0 + 1.0) / 4)
    assert m["false_success_rate"] == 0.25
    assert m["final_error_km_median"] == pytest.approx(np.median([0.0, 4.0, 104.0, 170.0]))
    assert m["decision_time_s_median"] == 2.0
    # Heading errors per episode. straight: 0, 0. detour: east while the target bears north (π/2), then
    # north while it bears atan2(-4, 3) from (0, 4). failed: south (-π) with the target north. false: 0.
    detour = [math.pi / 2, -math.atan2(-4, 3)]
    per_mae = [0.0, np.mean(np.abs(detour)), math.pi, 0.0]
    per_mse = [0.0, np.mean(np.square(detour)), math.pi**2, 0.0]
    assert m["heading_mae"] == pytest.approx(np.mean(per_mae))
    assert m["heading_mse"] == pytest.approx(np.mean(per_mse))
    # Smoothness needs three segments: no episode has them.
    assert math.isnan(m["smoothness_mse"])
