"""The path-length split by hand: a flight's excess path before and after it comes near the target."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.path_length import excess_split, mean_turn_rad, row
from geomagnav.experiments.metrics import Episode


def test_excess_is_split_where_the_vehicle_first_comes_near() -> None:
    # target 100 km north; a 30 km detour east and back on the way, then a 10 km loop within 20 km of it
    track = np.array([[0, 0], [40, 0], [40, 30], [40, 0], [85, 0], [85, 5], [90, 5], [90, 0], [100, 0]], float)
    e = Episode(track, np.array([100.0, 0.0]), True)
    approach, end = excess_split(e, 20.0)
    # first within 20 km at (85, 0), 15 km from the target, after 40 + 30 + 30 + 45 = 145 km that closed 85
    assert approach == pytest.approx(145 - 85)
    # then 5 + 5 + 5 + 10 = 25 km flown for the 15 km left
    assert end == pytest.approx(25 - 15)
    assert approach + end == pytest.approx(e.path_km - e.straight_km)


def test_a_flight_that_never_comes_near_has_all_its_excess_on_the_approach() -> None:
    e = Episode(np.array([[0, 0], [0, 50], [0, 100]], float), np.array([100.0, 0.0]), False)
    assert excess_split(e, 20.0) == (pytest.approx(0.0), 0.0)  # 100 km flown, 100 km straight


def test_mean_turn_and_the_row_by_hand() -> None:
    square = Episode(np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float), np.array([0.0, 10.0]), True)
    assert mean_turn_rad(square) == pytest.approx(math.pi / 2)  # two left turns of 90°
    straight = Episode(np.array([[0, 0], [5, 0], [10, 0]], float), np.array([10.0, 0.0]), True)
    r = row([square, straight, Episode(straight.trajectory, straight.target, False)], 20.0)
    assert r["reached"] == pytest.approx(2 / 3)
    assert r["ratio_median"] == pytest.approx((3.0 + 1.0) / 2)  # 30 km for 10, and 10 for 10
    assert r["end_share"] == pytest.approx(1.0)  # the square starts 10 km from its target: all its excess is near
