"""Training PPO-LSTM on the real field: it learns, it saves, it reloads, it resumes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.registry import make_navigator
from geomagnav.agents.sb3_ppo import PPOConfig
from geomagnav.cli import main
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


def test_ppo_trains_from_a_yaml_config(tmp_path: Path) -> None:
    path = tmp_path / "ppo.yaml"
    PPOConfig(net_arch_pi=[32], net_arch_vf=[16, 16], activation="tanh", n_steps=512, batch_size=128,
              n_epochs=2).to_yaml(path)
    assert main(["train", "--algo", "ppo", "--config", str(path), "--timesteps", "512", "--out",
                 str(tmp_path / "run")]) == 0
    card = tmp_path / "run" / "ppo.json"
    assert json.loads(card.read_text())["config"]["net_arch_pi"] == [32]
    assert main(["evaluate", "--agent", "ppo", "--model", str(card), "--tasks", "2"]) == 0  # reloads its shape


def test_bad_yaml_config_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("ppo:\n  learning_rat: 0.1\n")
    assert main(["train", "--algo", "ppo", "--config", str(path), "--timesteps", "8"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "learning_rat" in err
