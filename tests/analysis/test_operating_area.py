"""The same tasks in a wider operating area (analysis.operating_area)."""

from __future__ import annotations

import pytest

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


def test_the_command_pools_the_regions_it_flies_by_operating_area(capsys) -> None:
    from analysis.operating_area import main

    main(["--region", "Iberia", "--region", "Japan", "--field", "igrf14", "--tasks", "2"])
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split(" | ") for line in lines if line.startswith(("| Iberia", "| Japan"))]
    assert len(rows) == 8  # 2 regions × 2 areas × the default and its card
    own = [float(r[3]) for r in rows if r[2] == "default" and "pooled" not in r[0]][::2]
    pooled = next(line for line in lines if line.startswith("| pooled (2) | own box | default |"))
    assert float(pooled.split(" | ")[3]) == pytest.approx(sum(own) / 2, abs=0.051)
