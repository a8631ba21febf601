"""The disturbance protocol: rows per region × condition, pooled over the held-out regions only."""

from __future__ import annotations

import pytest

from geomagnav.field import GridSpec, Region
from geomagnav.paper.disturbances import (
    CONDITIONS,
    PAPER,
    Condition,
    DisturbanceRow,
    disturbance_markdown,
    run_disturbances,
    summary,
)
from geomagnav.paper.world import HEADING_ERROR_DEG

QUIET = Condition("igrf14", "none", (0.0, 0.0, 0.0))


def _row(region: str, sr: float, errors: tuple[float, ...]) -> DisturbanceRow:
    return DisturbanceRow(region, "strapdown", QUIET, "mpsc", None, sr, sr / 2, 0.0, errors)


def test_the_conditions_are_every_field_external_and_bias_and_each_field_clean() -> None:
    assert len(CONDITIONS) == 22 and len(set(CONDITIONS)) == 22
    noisy = [c for c in CONDITIONS if c.noise == "100"]
    assert len(noisy) == 18
    assert {c.field for c in noisy} == {"igrf14", "wmmhr"}
    assert {c.external for c in noisy} == {"none", "quiet", "storm"}
    assert {c.bias_label for c in noisy} == {"0", "200", "200/200/0"}
    # the crust's cost to a clean sensor: each field noise-free and at 5 nT, nothing else disturbed
    assert {(c.field, c.noise) for c in CONDITIONS if c.noise != "100"} == {
        (f, n) for f in ("igrf14", "wmmhr") for n in ("none", "5")}
    assert all(c.external == "none" and c.bias_label == "0" for c in CONDITIONS if c.noise != "100")
    assert Condition("wmmhr", "none", (0.0, 0.0, 0.0), "5").config(GridSpec(), "ned").noise.spec == "5"


def test_held_out_regions_pool_by_tasks_and_the_median_error_over_all_their_tasks() -> None:
    rows = [_row(PAPER, 1.0, (1.0,)), _row("Iberia", 0.5, (1.0, 2.0, 30.0, 40.0)), _row("Japan", 1.0, (5.0, 6.0))]
    held = summary(rows[1:])
    assert held["sr"] == pytest.approx((0.5 * 4 + 2) / 6) and held["final_error_km_median"] == pytest.approx(5.5)
    table = disturbance_markdown(rows)
    assert "| `mpsc` | igrf14 | none | 0 | 100 | 100.0 | 50.0 | 0.0 | 1.0 | 66.7 | 33.3 | 0.0 | 5.5 |" in table


def test_a_storm_and_a_bias_on_the_crustal_field_are_flown() -> None:
    rows = run_disturbances(tasks=3, navigators=("filter-oracle",), sensors=("strapdown",),
                            conditions=(QUIET, Condition("wmmhr", "storm", (200.0, 200.0, 200.0))),
                            places=[(PAPER, Region())], calibrated=("mpsc",))
    assert [(r.condition.field, r.agent, r.n_tasks) for r in rows] == [
        ("igrf14", "filter-oracle", 3), ("igrf14", "mpsc+hard-iron", 3),
        ("wmmhr", "filter-oracle", 3), ("wmmhr", "mpsc+hard-iron", 3)]
    assert all(0.0 <= r.sr <= 1.0 and r.model is None for r in rows)
    assert rows[-1].as_dict()["bias_nT"] == [200.0, 200.0, 200.0]
    assert [DisturbanceRow.from_dict(r.as_dict()) for r in rows] == rows  # a report's JSON reads back


def test_a_heading_reference_flies_every_condition_at_the_world_protocols_error_on_the_hull_reading() -> None:
    storm = Condition("wmmhr", "storm", (200.0, 200.0, 0.0))
    config = storm.config(GridSpec(), "heading-ref")
    assert config.heading_error_deg == HEADING_ERROR_DEG and config.external == "storm"
    assert storm.config(GridSpec(), "strapdown").heading_error_deg == 0.0
    rows = run_disturbances(tasks=2, navigators=("ppo-lstm",), sensors=("heading-ref",), conditions=(QUIET,),
                            places=[(PAPER, Region())], calibrated=())
    assert [(r.agent, r.model) for r in rows] == [("ppo-lstm", "ppo-lstm-strapdown, hull reading")]
