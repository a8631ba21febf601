from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geomagnav.envs.noise import RM3100_SIGMA_NT, parse_noise
from geomagnav.envs.tasks import (
    Task,
    load_task_file,
    parse_place,
    place_task,
    places,
    random_tasks,
    save_task_file,
)
from geomagnav.field import FieldGrid


def test_random_tasks_are_seeded_inside_and_in_range(grid: FieldGrid) -> None:
    a, b = random_tasks(grid, 200, seed=3), random_tasks(grid, 200, seed=3)
    assert a == b and a != random_tasks(grid, 200, seed=4)
    for t in a:
        assert grid.region.contains(*t.start) and grid.region.contains(*t.target)
    s = np.array([grid.region.to_plane(*t.start) for t in a])
    g = np.array([grid.region.to_plane(*t.target) for t in a])
    d = np.hypot(*(g - s).T)
    assert d.min() >= 100 and d.max() <= 500
    # Uniform in the area: the mean start sits near the region's centre (15°E, 10°S).
    lat = np.array([t.start[0] for t in a])
    lon = np.array([t.start[1] for t in a])
    assert abs(lat.mean() + 10) < 0.6 and abs(lon.mean() - 15) < 0.6



def test_a_shorter_random_task_list_is_the_start_of_a_longer_one(grid: FieldGrid) -> None:
    # Drawn in fixed blocks of 64: 20, 64 and 65 tasks are the first of 130, whatever the count.
    longest = random_tasks(grid, 130, seed=7)
    for k in (1, 20, 64, 65):
        assert random_tasks(grid, k, seed=7) == longest[:k]

def test_the_six_paper_cities_are_known() -> None:
    for name in ("Boma", "N'dalatando", "Luanda", "Lobito", "Huambo", "Menongue"):
        assert name in places()
    assert parse_place("luanda")[0] == "Luanda"
    assert parse_place("-9.5, 14.25")[1:] == (-9.5, 14.25)


@pytest.mark.parametrize(("text", "message"), [("Atlantis", "unknown place"), ("12,abc", "unknown place"),
                                               ("-95,14", "latitude")])
def test_unknown_places_are_refused(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_place(text)


def test_places_outside_the_area_are_refused(grid: FieldGrid) -> None:
    assert place_task(grid.region, "Luanda", "Lobito").name == "Luanda->Lobito"
    with pytest.raises(ValueError, match="outside the navigable area"):
        place_task(grid.region, "Luanda", "-20,13")


def test_task_file_round_trip_and_errors(tmp_path: Path, grid: FieldGrid) -> None:
    tasks = [Task((-8.8, 13.2), (-12.3, 13.5), "a"), Task((-10.0, 15.0), (-12.0, 17.0))]
    path = tmp_path / "tasks.json"
    save_task_file(path, tasks)
    assert load_task_file(path, grid.region) == tasks
    cases = {"empty.json": {"tasks": []}, "wrong.json": {"tasks": [{"start": [1]}]}, "list.json": [1, 2]}
    for name, content in cases.items():
        (tmp_path / name).write_text(json.dumps(content))
        with pytest.raises(ValueError, match="task"):
            load_task_file(tmp_path / name, grid.region)
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_task_file(tmp_path / "bad.json", grid.region)
    (tmp_path / "far.json").write_text(json.dumps({"tasks": [{"start": [-8, 13], "target": [40, 13]}]}))
    with pytest.raises(ValueError, match="outside"):
        load_task_file(tmp_path / "far.json", grid.region)
    with pytest.raises(ValueError, match="not found"):
        load_task_file(tmp_path / "missing.json", grid.region)


@pytest.mark.parametrize(("content", "message"), [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"tasks": ' + "[" * 50_000 + "]" * 50_000 + "}", "nested too deeply"),
    (None, "is a device or socket"),
])
def test_hostile_task_files_give_value_errors(tmp_path: Path, grid: FieldGrid, content: str | None,
                                              message: str) -> None:
    """Deep nesting raised RecursionError; /dev/zero was read forever."""
    path = Path("/dev/zero") if content is None else tmp_path / "t.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match=message):
        load_task_file(path, grid.region)


def test_noise_names() -> None:
    assert not parse_noise("none").is_noisy
    assert parse_noise("100").sigma_nT == (100.0, 100.0, 100.0)
    assert parse_noise(" RM3100 ").sigma_nT == RM3100_SIGMA_NT
    for bad in ("loud", "-5", "nan"):
        with pytest.raises(ValueError):
            parse_noise(bad)


@pytest.mark.parametrize("text", ["none", "100", "12.5", "rm3100"])
def test_noise_spec_parses_back_to_the_same_model(text: str) -> None:
    model = parse_noise(text)
    assert model.spec == text
    assert parse_noise(model.spec) == model
