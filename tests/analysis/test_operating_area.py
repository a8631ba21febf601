"""The same tasks in a wider operating area (analysis.operating_area)."""

from __future__ import annotations

from analysis.operating_area import fly
from geomagnav.field import Region


def test_the_paper_regions_tasks_fly_at_home_by_the_default_alone_and_in_a_wider_box_also_by_the_card() -> None:
    """At home the default does not search, so only it flies. A wider box is away from home, where the default
    searches and its card flies alone beside it; on IGRF-14 without noise both reach the targets."""
    home = Region()
    assert set(fly(home, home, "ned", "igrf14", "none", 3, 0)) == {"default"}
    wide = fly(home, home.widened(2.0), "ned", "igrf14", "none", 3, 0)
    assert set(wide) == {"default", "card alone"}
    assert all(m["n_tasks"] == 3 and m["sr"] >= 2 / 3 for m in wide.values())
