"""Training PPO-LSTM on the real field: it learns, it saves, it reloads, it resumes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.train import read_episodes, train_ppo_lstm
from geomagnav.field import FieldGrid

SHORT = NavConfig(task_km=(100.0, 200.0), max_steps=150)


def _progress(card: Path, grid: FieldGrid) -> float:
    """Mean fraction of the straight distance closed on 48 fixed tasks (deterministic policy)."""
    tasks = random_tasks(grid, 48, seed=123, min_km=100, max_km=200)
    run = run_tasks(make_navigator("ppo-lstm", card), tasks, SHORT, grid, seed=0, progress=False)
    return float(np.mean([1 - e.final_error_km / e.straight_km for e in run.episodes]))


def test_ppo_lstm_training_improves_on_the_untrained_policy(tmp_path: Path, grid: FieldGrid) -> None:
    untrained = train_ppo_lstm(tmp_path / "u", timesteps=1, seed=1, nav=SHORT, progress=False)
    trained = train_ppo_lstm(tmp_path / "t", timesteps=61_440, seed=1, nav=SHORT, progress=False)
    before, after = _progress(untrained, grid), _progress(trained, grid)
    assert after > before + 0.3, (before, after)
    episodes = read_episodes(tmp_path / "t" / "episodes.csv")
    assert len(episodes["success"]) > 100 and (tmp_path / "t" / "curves.png").exists()
    card = json.loads(trained.read_text())
    assert card["algorithm"] == "ppo-lstm" and card["timesteps"] >= 61_440 and card["seed"] == 1


def _assert_two_loads_act_alike(agent: str, card: Path, grid: FieldGrid, vehicles: int, steps: int) -> None:
    """Two independent loads of ``card`` take identical actions along a real trajectory."""
    a, b = make_navigator(agent, card), make_navigator(agent, card)
    core = NavCore(vehicles, SHORT, grid, autoreset=False)
    obs = core.reset(seed=0)
    state_a = state_b = None
    for t in range(steps):
        act_a, state_a = a.predict(obs, state_a, np.full(vehicles, t == 0))
        act_b, state_b = b.predict(obs, state_b, np.full(vehicles, t == 0))
        np.testing.assert_array_equal(act_a, act_b)
        obs, *_ = core.step(act_a)


def test_saved_model_reloads_to_the_same_actions(tmp_path: Path, grid: FieldGrid) -> None:
    card = train_ppo_lstm(tmp_path, timesteps=4096, seed=2, nav=SHORT, progress=False)
    _assert_two_loads_act_alike("ppo-lstm", card, grid, vehicles=4, steps=20)


def test_resume_continues_the_run(tmp_path: Path) -> None:
    train_ppo_lstm(tmp_path, timesteps=4096, seed=3, nav=SHORT, progress=False)
    rows = len(read_episodes(tmp_path / "episodes.csv")["success"])
    card = train_ppo_lstm(tmp_path, timesteps=8192, seed=3, resume=True, nav=SHORT, progress=False)
    assert json.loads(card.read_text())["timesteps"] == 8192
    episodes = read_episodes(tmp_path / "episodes.csv")
    assert len(episodes["success"]) > rows  # appended, not restarted
    assert np.all(np.diff(episodes["timestep"]) >= 0)  # no rows repeated across the resume


def test_resume_without_a_checkpoint_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no checkpoint"):
        train_ppo_lstm(tmp_path, timesteps=10, resume=True, nav=SHORT, progress=False)


def test_core_state_round_trip(grid: FieldGrid) -> None:
    a = NavCore(8, NavConfig().replace(noise=100), grid)
    a.reset(seed=9)
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 8, 2))
    for act in actions[:10]:
        a.step(act)
    saved = a.get_state()
    b = NavCore(8, NavConfig().replace(noise=100), grid)
    b.reset(seed=1)
    b.set_state(saved)
    for act in actions[10:]:
        oa, ob = a.step(act)[0], b.step(act)[0]
        np.testing.assert_array_equal(oa, ob)


def test_sb3_ppo_trains_saves_without_pickle_and_reloads(tmp_path: Path, grid: FieldGrid) -> None:
    from geomagnav.experiments.train_ppo import train_ppo

    card = train_ppo(tmp_path, timesteps=2048, seed=0, resume=False, nav=SHORT, progress=False)
    doc = json.loads(card.read_text())
    assert doc["algorithm"] == "ppo" and doc["weights"] == "ppo.safetensors" and doc["timesteps"] >= 2048
    _assert_two_loads_act_alike("ppo", card, grid, vehicles=3, steps=10)
    with pytest.raises(ValueError, match="ppo-lstm only"):
        train_ppo(tmp_path, timesteps=10, seed=0, resume=True, nav=SHORT, progress=False)


def test_a_strapdown_model_records_its_sensor_and_refuses_the_other(tmp_path: Path, grid: FieldGrid) -> None:
    """``geomagnav train --sensor strapdown --inputs observation``: the card records the sensor, the
    model runs under strapdown and is refused under ned (at load and when bound to a ned core)."""
    from geomagnav.agents.loading import load_learned_navigator

    nav = SHORT.replace(sensor="strapdown")
    card_path = train_ppo_lstm(tmp_path, timesteps=2048, seed=4, nav=nav, progress=False, inputs="observation")
    card = json.loads(card_path.read_text())
    assert card["env"]["sensor"] == "strapdown" and "--sensor strapdown" in card["command"]
    tasks = random_tasks(grid, 4, seed=0, min_km=100, max_km=200)
    run = run_tasks(make_navigator("ppo-lstm", card_path, sensor="strapdown"), tasks, nav, grid, progress=False)
    assert len(run.episodes) == 4
    with pytest.raises(ValueError, match="trained with the strapdown sensor, not ned"):
        load_learned_navigator("ppo-lstm", card_path, "ned")
    with pytest.raises(ValueError, match="reads the strapdown sensor but the env's sensor is ned"):
        run_tasks(make_navigator("ppo-lstm", card_path), tasks, SHORT, grid, progress=False)
