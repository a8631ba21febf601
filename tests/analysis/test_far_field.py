"""The far field against the end game (analysis.far_field): a privileged pilot, then the navigator afresh."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.far_field import Relay, main, pilot, relayed
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.displacement import displacement_labels
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec, Region


def _fly(navigator, tasks: int = 3):
    grid = FieldGrid.load(GridSpec())
    return run_tasks(navigator, random_tasks(grid, tasks, seed=0), NavConfig(grid=grid.spec), grid, seed=0,
                     progress=False)


def test_a_relay_wider_than_every_task_is_the_navigator_alone_bit_for_bit() -> None:
    """Every vehicle starts within 1,000 km of its target, so the navigator flies from the first step, and
    counting its own moves back to it changes nothing."""
    alone = _fly(make_navigator("ppo-lstm", None, seed=0))
    relay = _fly(Relay(make_navigator("straight-oracle", None), make_navigator("ppo-lstm", None, seed=0), 1000.0))
    for a, b in zip(alone.episodes, relay.episodes, strict=True):
        assert a.steps == b.steps and np.array_equal(a.trajectory, b.trajectory)


def test_the_far_pilot_flies_until_the_radius_and_the_navigator_from_there() -> None:
    """With ``straight-oracle`` far, each step closes the true distance by its 4 km (within rounding: the plane
    is flat) until the vehicle is within the radius; the navigator then reaches every target of the core field."""
    radius = 60.0
    run = _fly(Relay(make_navigator("straight-oracle", None), make_navigator("ppo-lstm", None, seed=0), radius))
    for episode in run.episodes:
        km = np.linalg.norm(episode.trajectory - episode.target, axis=1)
        far = int(np.argmax(km <= radius))  # the first point within the radius: the navigator's start
        assert far > 0 and np.allclose(np.diff(km[:far + 1]), -4.0, atol=1e-6)
        assert episode.success and km[-1] < 10.0


def test_a_relay_needs_a_positive_radius() -> None:
    with pytest.raises(ValueError, match="a relay needs a radius > 0 km, got 0"):
        Relay(make_navigator("straight-oracle", None), make_navigator("mpsc", None), 0.0)


def test_the_rows_name_each_way_of_flying_once_per_region() -> None:
    rows = relayed(Region(), "paper", field="igrf14", radii=(80.0,), pilots=("straight-oracle", "filter-oracle"),
                   tasks=2)
    assert [r.flown for r in rows] == ["alone", "straight-oracle to 80 km", "filter-oracle to 80 km"]
    assert all(r.region == "paper" and 0.0 <= r.spl <= r.sr <= 1.0 for r in rows)


def test_a_skewed_pilot_turns_the_true_bearing_left_by_its_skew() -> None:
    """Flown alone, ``skewed-oracle:30`` keeps the target 30° to its right: its first 4 km step, 30° off the
    bearing, leaves the target at √(d² − 8 d cos 30° + 16) km (the plane is flat; 1e-6 km for rounding)."""
    skewed = pilot("skewed-oracle:30", 0, "ned", Region())
    run = _fly(skewed, tasks=2)
    for episode in run.episodes:
        km = np.linalg.norm(episode.trajectory - episode.target, axis=1)
        expected = np.sqrt(km[0] ** 2 - 8.0 * km[0] * np.cos(np.radians(30.0)) + 16.0)
        assert km[1] == pytest.approx(expected, abs=1e-6)
    with pytest.raises(ValueError, match="skewed-oracle needs a skew in degrees"):
        pilot("skewed-oracle:left", 0, "ned", Region())


def test_the_core_pilot_heads_for_a_target_of_the_core_field() -> None:
    """On IGRF-14 the core field is the field: the first step of ``core-oracle`` (turned onto the least-squares
    step of the true gradient) closes the distance by nearly its 4 km."""
    run = _fly(pilot("core-oracle", 0, "ned", Region()), tasks=3)
    for episode in run.episodes:
        km = np.linalg.norm(episode.trajectory - episode.target, axis=1)
        assert km[0] - km[1] > 4.0 * np.cos(np.radians(15.0))


def test_the_command_prints_the_relays_and_the_navigators_sr_by_displacement(capsys) -> None:
    main(["--region", "Yukon", "--radii", "100", "--pilots", "straight-oracle", "--tasks", "3", "--displacement"])
    out = capsys.readouterr().out
    assert "| Yukon | straight-oracle to 100 km |" in out and "| pooled | alone |" in out
    binned = [line for line in out.splitlines() if line.startswith(tuple(f"| {c} |" for c in displacement_labels()))]
    assert sum(int(line.split("|")[2]) for line in binned) == 3  # every task in one bin


def test_an_unknown_pilot_is_refused_in_one_line(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--region", "Yukon", "--pilots", "autopilot", "--tasks", "1"])
    assert stop.value.code == 2 and "autopilot" in capsys.readouterr().err
