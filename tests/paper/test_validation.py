"""The selection set: training regions only, and what it measures."""

from __future__ import annotations

import pytest

from geomagnav.field.world import world_regions
from geomagnav.paper import validation
from geomagnav.paper.validation import REST_SEED, VALIDATION_SEED, validate, validation_regions


def test_the_selection_set_is_eight_training_regions_and_no_held_out_one() -> None:
    chosen = validation_regions()
    train = dict(world_regions("train"))
    held_out = {name for name, _ in world_regions("held_out")}
    assert len(chosen) == 8 and all(train[name] == region for name, region in chosen)
    assert not held_out & {name for name, _ in chosen}
    assert VALIDATION_SEED != 0  # the protocols' task seed


def test_the_rest_is_every_other_training_region_with_a_seed_of_its_own() -> None:
    chosen, rest = validation_regions(), validation_regions(rest=True)
    assert len(rest) == 23 and sorted(chosen + rest) == sorted(world_regions("train"))
    assert not {name for name, _ in chosen} & {name for name, _ in rest}
    assert REST_SEED not in (0, VALIDATION_SEED)


def test_the_privileged_filter_reaches_the_targets_of_the_selection_set() -> None:
    # All but one: the paper region's first task of the validation seed starts 0.9° from its east edge
    # (19.08° E), and the filter, which follows the local gradient, leaves the area in 38 steps (417 km
    # short), whatever the env seed. The pooled figures are the regions' pooled by hand.
    result = validate("filter-oracle", None, "strapdown", ("none",), tasks=2)
    assert result["none"]["n_tasks"] == 16 and result["none"]["sr"] == 15 / 16
    assert result["none"]["false_success_rate"] == 0.0
    regions = result["none"]["regions"]
    assert list(regions) == [name for name, _ in validation_regions()]
    assert all(r["n_tasks"] == 2 for r in regions.values())
    assert [r["sr"] for r in regions.values()] == [0.5] + [1.0] * 7


def test_a_stated_heading_error_reaches_the_env_and_the_choice_of_reading() -> None:
    """From a stated 0.2° the heading reference's default flies the hull's reading: the strapdown pair's
    flights, task for task, under the same drawn errors."""
    stated = validate("ppo-lstm", None, "heading-ref", ("none",), tasks=2, heading_error_deg=0.3)
    hull = validate("ppo-lstm", "ppo-lstm-strapdown", "heading-ref", ("none",), tasks=2, heading_error_deg=0.3)
    assert stated == hull
    exact = validate("ppo-lstm", None, "heading-ref", ("none",), tasks=2)
    assert exact != stated  # with an exact reference it flies its own pair


def test_the_heading_error_option_is_passed_on(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = {}
    monkeypatch.setattr(validation, "validate", lambda *a, **env: seen.update(env) or {})
    validation.main(["--sensor", "heading-ref", "--heading-error", "0.1"])
    assert seen["heading_error_deg"] == pytest.approx(0.1, abs=1e-12)
