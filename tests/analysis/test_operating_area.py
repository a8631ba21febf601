"""The same tasks in a wider operating area (analysis.operating_area)."""

from __future__ import annotations

import pytest

from analysis.operating_area import fly, widened
from geomagnav.field import Region


def test_a_box_grows_by_the_margin_within_the_limits_of_a_region() -> None:
    assert widened(Region(40.0, 50.0, 0.0, 10.0), 5.0) == Region(35.0, 55.0, -5.0, 15.0)
    assert widened(Region(60.0, 70.0, -140.0, -130.0), 5.0) == Region(55.0, 70.0, -145.0, -125.0)  # the 70° cap
    wide = widened(Region(10.0, 20.0, 100.0, 115.0), 5.0)  # 25° of longitude would be too wide: 20° about the centre
    assert (wide.lon_min, wide.lon_max) == pytest.approx((97.5, 117.5), abs=1e-12)


def test_the_paper_regions_tasks_fly_at_home_by_the_default_alone_and_in_a_wider_box_also_by_the_card() -> None:
    """At home the default does not search, so only it flies. A wider box is away from home, where the default
    searches and its card flies alone beside it; on IGRF-14 without noise both reach the targets."""
    home = Region()
    assert set(fly(home, home, "ned", "igrf14", "none", 3, 0)) == {"default"}
    wide = fly(home, widened(home, 2.0), "ned", "igrf14", "none", 3, 0)
    assert set(wide) == {"default", "card alone"}
    assert all(m["n_tasks"] == 3 and m["sr"] >= 2 / 3 for m in wide.values())
