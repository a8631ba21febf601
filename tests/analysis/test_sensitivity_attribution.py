"""The attribution of a navigator's rounding sensitivity to its inputs adds up to the measured sensitivity."""

from __future__ import annotations

import pytest

from analysis.sensitivity_attribution import GROUPS, ellipse_by_size, replayed_inputs, shares
from geomagnav.agents.registry import make_navigator
from geomagnav.experiments.sensitivity import default_flight, measure


def test_all_inputs_moved_are_the_measured_change_and_an_unmoved_group_moves_nothing() -> None:
    nav = make_navigator("ppo", "ppo-strapdown", sensor="strapdown")
    flight = default_flight("strapdown", None, "none")
    inputs = replayed_inputs(nav, flight)
    got = shares(nav, flight, GROUPS, inputs)
    whole = measure(nav, flight)
    # the same policy on the same inputs as the perturbed replay: equal up to float rounding of one forward pass
    assert got["all"].p90 == pytest.approx(whole.p90, rel=1e-3)
    assert got["all"].changed == pytest.approx(whole.changed, abs=1.0 / whole.steps)
    # the heading is dead-reckoned from the first reading's magnetic heading: a float32 unit moves it by ~1e-7
    # rad, which a policy passes on as ~1e-7 at most
    assert got["heading (43-44)"].p90 < 1e-6
    assert max(s.p90 for s in got.values()) == got["all"].p90
    rows = ellipse_by_size(flight, inputs)
    by_sigma = [steps for label, _, steps, _ in rows if label.startswith("σ_major")]
    assert sum(by_sigma) == whole.steps  # every flying step in one bucket
