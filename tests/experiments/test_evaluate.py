"""`geomagnav evaluate` / `navigate`: the JSON contract, recomputable metrics, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geomagnav.cli import main
from geomagnav.experiments.metrics import Episode, summarize
from geomagnav.field import FieldGrid

#: What ``"env"`` records of an undisturbed env (issue 17: the external variation, speed and bias).
NO_DISTURBANCE = {"external": "none", "speed_m_s": 2.0, "bias_nT": [0.0, 0.0, 0.0]}

KEYS = {"schema_version", "agent", "model", "env", "noise", "seed", "n_tasks", "sr", "spl", "false_success_rate",
        "smoothness_mse", "smoothness_mae", "heading_mse", "heading_mae", "final_error_km_median",
        "decision_time_s_median", "episodes"}


def test_every_metric_can_be_recomputed_from_the_episodes(tmp_path: Path, grid: FieldGrid) -> None:
    out = tmp_path / "mpsc.json"
    assert main(["evaluate", "--agent", "mpsc", "--tasks", "12", "--seed", "5", "--noise", "100",
                 "--json", str(out), "--plot", str(tmp_path / "map.png")]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == KEYS and doc["n_tasks"] == 12 and doc["noise"]["sigma_nT"] == [100.0] * 3
    assert doc["env"] == {"region": [-15.0, -5.0, 10.0, 20.0], "crs": "EPSG:32333", "date": "2025-01-01",
                          "height_km": 0.0, "sensor": "ned", "field": "igrf14",
                          **NO_DISTURBANCE}  # the paper's, by default
    episodes = []
    for e in doc["episodes"]:
        lat, lon = np.array(e["trajectory"]).T
        traj = np.column_stack(grid.region.to_plane(lat, lon))
        target = np.array(grid.region.to_plane(*e["target"]))
        ep = Episode(traj, target, e["success"])
        assert ep.steps == e["steps"]
        # the track recomputed from lat/lon stored to 1e-8° (1 mm a point): well within 1 m
        assert ep.path_km == pytest.approx(e["path_km"], abs=1e-3)
        assert ep.straight_km == pytest.approx(e["straight_km"], abs=1e-3)
        assert ep.final_error_km == pytest.approx(e["final_error_km"], abs=1e-3)
        episodes.append(ep)
    m = summarize(episodes)
    for key in ("sr", "spl", "false_success_rate", "smoothness_mse", "smoothness_mae", "heading_mse",
                "heading_mae", "final_error_km_median"):
        assert m[key] == pytest.approx(doc[key], abs=1e-4), key  # lat/lon stored to 1e-8° (1 mm)
    assert (tmp_path / "map.png").read_bytes()[:4] == b"\x89PNG"


def test_navigate_between_named_places(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plot, out = tmp_path / "nav.png", tmp_path / "nav.json"
    assert main(["navigate", "--agent", "mpsc-oracle", "--from", "Luanda", "--to", "Lobito", "--plot", str(plot),
                 "--json", str(out)]) == 0
    assert "reached the target" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["sr"] == 1.0 and doc["episodes"][0]["trajectory"][0] == pytest.approx([-8.8383, 13.2344], abs=1e-6)
    assert plot.exists()


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


def test_bad_input_gives_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "unknown agent" in _error(["evaluate", "--agent", "astar", "--tasks", "3"], capsys)
    assert "not found" in _error(["evaluate", "--agent", "ppo-lstm", "--model", str(tmp_path / "no.json")], capsys)
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_bytes(b"\x00\x01garbage")
    assert "not a geomagnav model" in _error(["evaluate", "--agent", "ppo", "--model", str(corrupt)], capsys)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"format": "geomagnav-model", "algorithm": "ppo"}))
    assert "not 'ppo-lstm'" in _error(["evaluate", "--agent", "ppo-lstm", "--model", str(wrong)], capsys)
    assert "takes no model" in _error(["evaluate", "--agent", "mpsc", "--model", str(wrong)], capsys)
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"tasks": []}))
    assert "no tasks" in _error(["evaluate", "--agent", "mpsc", "--tasks-file", str(empty)], capsys)
    malformed = tmp_path / "malformed.json"
    malformed.write_text("{\"tasks\": [")
    assert "not valid JSON" in _error(["evaluate", "--agent", "mpsc", "--tasks-file", str(malformed)], capsys)
    assert "unknown noise" in _error(["evaluate", "--agent", "mpsc", "--noise", "loud"], capsys)
    assert "unknown place" in _error(["navigate", "--agent", "mpsc", "--from", "Atlantis", "--to", "Lobito"], capsys)
    # A place outside a region given explicitly (without --region a region is built around the pair).
    assert "outside the navigable" in _error(["navigate", "--agent", "mpsc", "--region", "-15,-5,10,20", "--from",
                                              "-20,13", "--to", "Lobito"], capsys)
    assert "positive" in _error(["evaluate", "--agent", "mpsc", "--tasks", "0"], capsys)


def test_task_batches_that_cannot_fit_are_refused_with_the_sizes(monkeypatch: pytest.MonkeyPatch) -> None:
    """1e9 tasks of 400 steps: 401 points × 64 bytes each (the trajectory twice, the pre-drawn noise and
    drift) = 25.7 TB, refused before any allocation; a machine of 1 GiB (2**30 B) fits 41,838 such tasks
    at most (2**30 / (401 × 64) = 41,838.4)."""
    import os

    from geomagnav.experiments.evaluate import check_batch_fits

    with pytest.raises(MemoryError, match=r"at least 23,901 GiB \(401 points of 64 bytes a task\)"):
        check_batch_fits(1_000_000_000)
    sizes = {"SC_PHYS_PAGES": 2**18, "SC_PAGE_SIZE": 4096}  # 1 GiB
    monkeypatch.setattr(os, "sysconf", lambda name: sizes[name])
    check_batch_fits(41_838, 400)
    with pytest.raises(MemoryError, match="41839 tasks flown together cannot fit"):
        check_batch_fits(41_839, 400)
    check_batch_fits(2 * 41_838, 199)  # half the points, twice the tasks


@pytest.mark.parametrize(("sensor", "noise"), [("ned", "100"), ("strapdown", "5")])
def test_a_task_flies_the_same_in_any_batch(sensor: str, noise: str) -> None:
    # The world defaults (a gated pair and its search) away from home, under noise: the last three of
    # twelve tasks flown with the other nine and on their own, in reverse order. Each task draws its
    # initial heading and noise from a stream of its own and the actors compute row by row, so bit for
    # bit: only the batch-mates and the task's place differ.
    from geomagnav.agents.registry import make_navigator
    from geomagnav.envs import NavConfig, parse_noise
    from geomagnav.envs.tasks import random_tasks
    from geomagnav.experiments.evaluate import run_tasks
    from geomagnav.experiments.sensitivity import WORLD_REGION
    from geomagnav.field import GridSpec

    world = FieldGrid.load(GridSpec(region=WORLD_REGION))
    tasks = random_tasks(world, 12, seed=3)
    config = NavConfig(grid=world.spec, sensor=sensor, noise=parse_noise(noise))
    runs = [run_tasks(make_navigator("ppo-lstm", sensor=sensor, region=WORLD_REGION), some, config, world,
                      progress=False) for some in (tasks, tasks[:8:-1])]
    for together, alone in zip(runs[0].episodes[:8:-1], runs[1].episodes, strict=True):
        np.testing.assert_array_equal(together.trajectory, alone.trajectory)
