"""Where the heading reference's world default flies the hull's reading: the selection set less the paper's region."""

from __future__ import annotations

import pytest

from analysis.heading_thresholds import HULL_PAIR, choice, pooled_away
from geomagnav.agents.loading import at_home
from geomagnav.envs import NavConfig, NavCore
from geomagnav.field import FieldGrid
from geomagnav.paper.validation import validate, validation_regions


def test_the_choice_splits_by_vehicle_at_any_error(grid: FieldGrid) -> None:
    navigator = choice()
    for error in (0.02, 0.1, 1.0):
        navigator.bind(NavCore(1, NavConfig(sensor="heading-ref", heading_error_deg=error), grid))
        assert navigator.mode == "split"


def test_the_pooled_figures_are_the_mean_over_the_regions_other_than_the_papers() -> None:
    (sr, spl), = pooled_away("ppo-lstm", HULL_PAIR, 0.1, ("none",), tasks=2)
    result = validate("ppo-lstm", HULL_PAIR, "heading-ref", ("none",), tasks=2, heading_error_deg=0.1)
    regions = result["none"]["regions"]
    away = [regions[name] for name, region in validation_regions() if not at_home(region)]
    assert len(away) == len(regions) - 1  # the paper's region is the selection set's first
    assert sr == pytest.approx(100 * sum(r["sr"] for r in away) / len(away), abs=1e-9)
    assert spl == pytest.approx(100 * sum(r["spl"] for r in away) / len(away), abs=1e-9)
