"""The world protocol: rows per held-out region, pooled by task count, the report and figure."""

from __future__ import annotations

from pathlib import Path

import pytest

from geomagnav.field import GridSpec
from geomagnav.paper.world import HEADING_ERROR_DEG, WorldRow, _config, plot_world, pooled, run_world, world_markdown

PNG = b"\x89PNG\r\n\x1a\n"


def _row(region: str, n: int, sr: float, spl: float) -> WorldRow:
    metrics = {"sr": sr, "spl": spl, "false_success_rate": 0.0, "smoothness_mse": 0.1, "heading_mse": 0.2}
    return WorldRow(region, "strapdown", "100", "mpsc", n, metrics, (0.0, 1.0), (0.0, 1.0))


def test_pooled_figures_weigh_each_region_by_its_tasks() -> None:
    rows = [_row("Iberia", 100, 0.9, 0.5), _row("Borneo", 300, 0.5, 0.1)]
    m = pooled(rows)[("strapdown", "igrf14", "100", "mpsc")]
    assert m["sr"] == pytest.approx((90 + 150) / 400) and m["spl"] == pytest.approx((50 + 30) / 400)
    assert "| Iberia | strapdown | igrf14 | 100 | `mpsc` | 90 [0, 100] | 50.0 [0.0, 100.0] |" in world_markdown(rows)


def test_a_held_out_region_is_flown_and_drawn(tmp_path: Path) -> None:
    rows = run_world(tasks=4, navigators=("filter-oracle", "mpsc"), sensors=("strapdown",), noises=("none",),
                     regions=("Iberia",), crust_noises=())
    assert [(r.region, r.agent, r.n_tasks) for r in rows] == [("Iberia", "filter-oracle", 4), ("Iberia", "mpsc", 4)]
    oracle = rows[0]
    assert oracle.metrics["sr"] == 1.0 and oracle.sr_ci[0] < 1.0 == oracle.sr_ci[1]  # Wilson: 4/4 is not certainty
    path = plot_world(rows, "mpsc", "strapdown", "none", tmp_path / "world.png")
    assert path.read_bytes()[:8] == PNG


def test_a_learned_navigator_without_a_model_for_the_sensor_is_left_out(monkeypatch: pytest.MonkeyPatch) -> None:
    import geomagnav.agents.loading as loading

    shipped = loading.shipped_model
    monkeypatch.setattr(loading, "shipped_model", lambda name: None if name == "ppo-strapdown" else shipped(name))
    rows = run_world(tasks=2, navigators=("ppo",), sensors=("strapdown",), noises=("none",), regions=("Iberia",),
                     crust_noises=())
    assert rows == []


def test_the_paper_regions_ppo_flies_as_a_labelled_reference_row() -> None:
    rows = run_world(tasks=2, navigators=("ppo",), sensors=("ned",), noises=("none",), regions=("Iberia",),
                     crust_noises=())
    assert [r.agent for r in rows][-1] == "ppo (ppo: paper region, reference)"


def test_the_crust_rows_fly_the_same_tasks_on_wmmhr_and_its_cost_is_the_sr_lost(tmp_path: Path) -> None:
    """Each navigator flies the IGRF settings, then the same tasks on WMMHR at the crust's noises; the crust's
    cost of a region is its IGRF SR less its WMMHR SR at one noise, in points, drawn per region."""
    from geomagnav.paper.world import crust_cost, plot_crust_cost

    rows = run_world(tasks=3, navigators=("mpsc",), sensors=("ned",), noises=("none",), regions=("Iberia",),
                     crust_noises=("none", "5"))
    assert [(r.field, r.noise) for r in rows] == [("igrf14", "none"), ("wmmhr", "none"), ("wmmhr", "5")]
    assert all(r.n_tasks == 3 for r in rows) and rows[1].as_dict()["field"] == "wmmhr"
    igrf, crust = rows[0].metrics["sr"], rows[1].metrics["sr"]
    assert crust_cost(rows, "mpsc", "ned", "none") == {"Iberia": pytest.approx(100 * (igrf - crust))}
    assert crust_cost(rows, "mpsc", "ned", "5") == {}  # no IGRF row at 5 nT to compare with
    assert plot_crust_cost(rows, "mpsc", "ned", "none", tmp_path / "crust.png").read_bytes()[:8] == PNG
    assert ("ned", "wmmhr", "5", "mpsc") in pooled(rows)


def test_the_crust_rows_split_their_tasks_by_the_signature_displacement() -> None:
    """Only a crust row is split; its classes hold its tasks and successes, the ones each task's displacement and
    flight give."""
    from geomagnav.envs.displacement import displacement_classes, task_displacements
    from geomagnav.envs.tasks import random_tasks
    from geomagnav.field import FieldGrid
    from geomagnav.field.world import world_regions

    rows = run_world(tasks=4, navigators=("filter-oracle",), sensors=("ned",), noises=("none",), regions=("Yukon",),
                     crust_noises=("none",))
    igrf, crust = rows
    assert igrf.by_displacement == {} and "by_displacement" not in igrf.as_dict()
    yukon = dict(world_regions("held_out"))["Yukon"]
    tasks = random_tasks(FieldGrid.load(GridSpec(region=yukon)), 4, seed=0)
    classes = displacement_classes(task_displacements(FieldGrid.load(GridSpec(region=yukon, field="wmmhr")), tasks))
    assert {label: n for label, (n, _) in crust.by_displacement.items()} == {c: classes.count(c) for c in classes}
    assert sum(k for _, k in crust.by_displacement.values()) == round(4 * crust.metrics["sr"])
    assert crust.as_dict()["by_displacement"][classes[0]]["tasks"] == classes.count(classes[0])


def test_the_displacement_table_pools_the_regions_by_class() -> None:
    from geomagnav.paper.world import displacement_markdown

    crust = [WorldRow(region, "ned", "none", "mpsc", 10, {}, (0.0, 1.0), (0.0, 1.0), "wmmhr", split)
             for region, split in (("Iberia", {"under 25 km": (8, 8), "25–50 km": (2, 1)}),
                                   ("Yukon", {"under 25 km": (4, 2), "over 200 km": (6, 0)}))]
    table = displacement_markdown([_row("Iberia", 10, 0.9, 0.5), *crust]).splitlines()
    assert table[0] == "| sensor | noise | navigator | under 25 km (12) | 25–50 km (2) | over 200 km (6) |"
    assert table[2] == "| ned | none | `mpsc` | 83.3 | 50.0 | 0.0 |"
    assert displacement_markdown([_row("Iberia", 10, 0.9, 0.5)]) == ""


def test_a_heading_reference_flies_at_the_stated_error_with_the_hull_readings_model() -> None:
    assert _config(GridSpec(), "heading-ref", "100").heading_error_deg == HEADING_ERROR_DEG
    assert _config(GridSpec(), "ned", "100").heading_error_deg == 0.0
    rows = run_world(tasks=2, navigators=("ppo-lstm",), sensors=("heading-ref",), noises=("none",),
                     regions=("Iberia",), crust_noises=())
    assert [r.agent for r in rows] == ["ppo-lstm (ppo-lstm-strapdown, hull reading)"]
    assert rows[0].sensor == "heading-ref" and rows[0].n_tasks == 2


def test_the_ned_default_flies_with_its_search_and_so_does_a_retrained_card_in_its_place() -> None:
    """Away from home the NED default is its card with the search (agents.loading.SEARCHING_DEFAULTS); full
    mode's retrained card flies as the default would, the search included: the shipped card given as that card
    flies the same episodes."""
    from geomagnav.agents.loading import shipped_model

    card = shipped_model("ppo-lstm-world")
    assert card is not None
    kwargs = dict(tasks=2, navigators=("ppo-lstm",), sensors=("ned",), noises=("none",), regions=("Iberia",),
                  crust_noises=())
    default, = run_world(**kwargs)
    retrained, = run_world(**kwargs, models={("ppo-lstm", "ned"): card})
    assert default.agent == "ppo-lstm (ppo-lstm-world+search)"
    assert retrained.agent == f"ppo-lstm ({card.parent.name}/ppo-lstm-world+search)"
    timed = "decision_time_s_median"  # the one figure that is the machine's, not the flight's
    assert {k: v for k, v in retrained.metrics.items() if k != timed} == {
        k: v for k, v in default.metrics.items() if k != timed}
