"""Training PPO-LSTM on the real field: it learns, it saves, it reloads, it resumes."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.registry import make_navigator
from geomagnav.agents.sb3_ppo import PPOConfig
from geomagnav.cli import main
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import read_episodes, train_ppo_lstm
from geomagnav.field import FieldGrid

SHORT = NavConfig(task_km=(100.0, 200.0), max_steps=150)


def _progress(card: Path, grid: FieldGrid) -> float:
    """Mean fraction of the straight distance closed on 48 fixed tasks (deterministic policy)."""
    tasks = random_tasks(grid, 48, seed=123, min_km=100, max_km=200)
    run = run_tasks(make_navigator("ppo-lstm", card), tasks, SHORT, grid, seed=0, progress=False)
    return float(np.mean([1 - e.final_error_km / e.straight_km for e in run.episodes]))


def test_ppo_lstm_training_improves_on_the_untrained_policy(tmp_path: Path, grid: FieldGrid) -> None:
    untrained = train_ppo_lstm(tmp_path / "u", Recipe(timesteps=1, seed=1, nav=SHORT), progress=False)
    trained = train_ppo_lstm(tmp_path / "t", Recipe(timesteps=61_440, seed=1, nav=SHORT), progress=False)
    before, after = _progress(untrained, grid), _progress(trained, grid)
    assert after > before + 0.3, (before, after)
    episodes = read_episodes(tmp_path / "t" / "episodes.csv")
    assert len(episodes["success"]) > 100 and (tmp_path / "t" / "curves.png").exists()
    card = json.loads(trained.read_text())
    assert card["algorithm"] == "ppo-lstm" and card["trained"]["timesteps"] >= 61_440 and card["recipe"]["seed"] == 1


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
    card = train_ppo_lstm(tmp_path, Recipe(timesteps=4096, seed=2, nav=SHORT), progress=False)
    _assert_two_loads_act_alike("ppo-lstm", card, grid, vehicles=4, steps=20)


def test_resume_continues_the_run(tmp_path: Path) -> None:
    train_ppo_lstm(tmp_path, Recipe(timesteps=4096, seed=3, nav=SHORT), progress=False)
    rows = len(read_episodes(tmp_path / "episodes.csv")["success"])
    card = train_ppo_lstm(tmp_path, Recipe(timesteps=8192, seed=3, nav=SHORT), resume=True, progress=False)
    assert json.loads(card.read_text())["trained"]["timesteps"] == 8192
    episodes = read_episodes(tmp_path / "episodes.csv")
    assert len(episodes["success"]) > rows  # appended, not restarted
    assert np.all(np.diff(episodes["timestep"]) >= 0)  # no rows repeated across the resume


def test_resume_without_a_checkpoint_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no checkpoint"):
        train_ppo_lstm(tmp_path, Recipe(timesteps=10, nav=SHORT), resume=True, progress=False)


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

    (tmp_path / "ppo.safetensors.tmp").mkdir()  # another writer's temporary file: each write has its own
    card = train_ppo(tmp_path, Recipe(algorithm="ppo", timesteps=2048, nav=SHORT), progress=False)
    doc = json.loads(card.read_text())
    assert doc["algorithm"] == "ppo" and doc["weights"] == "ppo.safetensors" and doc["trained"]["timesteps"] >= 2048
    _assert_two_loads_act_alike("ppo", card, grid, vehicles=3, steps=10)
    with pytest.raises(ValueError, match="ppo-lstm only"):
        train_ppo(tmp_path, Recipe(algorithm="ppo", timesteps=10, nav=SHORT), resume=True, progress=False)


def test_a_strapdown_model_records_its_sensor_and_refuses_the_other(tmp_path: Path, grid: FieldGrid) -> None:
    """``geomagnav train --sensor strapdown --inputs observation``: the card records the sensor, the
    model runs under strapdown and is refused under ned (at load and when bound to a ned core)."""
    from geomagnav.agents.loading import load_learned_navigator

    nav = SHORT.replace(sensor="strapdown")
    card_path = train_ppo_lstm(tmp_path, Recipe(timesteps=2048, seed=4, nav=nav, inputs="observation"), progress=False)
    card = json.loads(card_path.read_text())
    assert card["env"]["sensor"] == "strapdown" and "--sensor strapdown" in card["trained"]["command"]
    tasks = random_tasks(grid, 4, seed=0, min_km=100, max_km=200)
    run = run_tasks(make_navigator("ppo-lstm", card_path, sensor="strapdown"), tasks, nav, grid, progress=False)
    assert len(run.episodes) == 4
    with pytest.raises(ValueError, match="trained with the strapdown sensor, not ned"):
        load_learned_navigator("ppo-lstm", card_path, "ned")
    with pytest.raises(ValueError, match="reads the strapdown sensor but the env's sensor is ned"):
        run_tasks(make_navigator("ppo-lstm", card_path), tasks, SHORT, grid, progress=False)


def test_ppo_trains_from_a_yaml_config(tmp_path: Path) -> None:
    path = tmp_path / "ppo.yaml"
    PPOConfig(net_arch_pi=[32], net_arch_vf=[16, 16], activation="tanh", n_steps=512, batch_size=128,
              n_epochs=2).to_yaml(path)
    assert main(["train", "--algo", "ppo", "--config", str(path), "--timesteps", "512", "--out",
                 str(tmp_path / "run")]) == 0
    card = tmp_path / "run" / "ppo.json"
    assert json.loads(card.read_text())["recipe"]["hyperparameters"]["net_arch_pi"] == [32]
    assert main(["evaluate", "--agent", "ppo", "--model", str(card), "--tasks", "2"]) == 0  # reloads its shape


def test_bad_yaml_config_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("ppo:\n  learning_rat: 0.1\n")
    assert main(["train", "--algo", "ppo", "--config", str(path), "--timesteps", "8"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "learning_rat" in err


# ------------------------------------------------------------------------------ resume: folder, options, damage
def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_resume_writes_into_out_not_into_the_folder_the_checkpoint_came_from(run_2048: Path, tmp_path: Path) -> None:
    before = _files(run_2048)
    copy = tmp_path / "B"
    shutil.copytree(run_2048, copy)
    assert main(["train", "--algo", "ppo-lstm", "--timesteps", "4096", "--out", str(copy), "--resume"]) == 0
    assert _files(run_2048) == before  # the original run is untouched
    ck = torch.load(copy / "checkpoint.pt", weights_only=True)
    assert ck["num_timesteps"] == 4096 and ck["config"]["checkpoint_dir"] == str(copy)
    assert json.loads((copy / "ppo-lstm.json").read_text())["trained"]["timesteps"] == 4096


def _yaml_with_another_learning_rate(tmp_path: Path) -> list[str]:
    path = tmp_path / "lr.yaml"
    PPOLSTMConfig(learning_rate=3e-4).to_yaml(path)
    return ["--config", str(path)]


CHANGED: dict[str, Callable[[Path], list[str]]] = {
    "--noise": lambda _: ["--noise", "100"],
    "--seed": lambda _: ["--seed", "7"],
    "--inputs": lambda _: ["--inputs", "observation"],
    "--beta": lambda _: ["--beta", "0.5"],
    "--noise-scales": lambda _: ["--noise-scales", "0,1"],
    "--config learning_rate": _yaml_with_another_learning_rate,
    "--timesteps 1024 is below": lambda _: ["--timesteps", "1024"],
    "--external": lambda _: ["--external", "quiet"],
    "--speed": lambda _: ["--speed", "3"],
    "--bias": lambda _: ["--bias", "10"],
}


@pytest.mark.parametrize("option", sorted(CHANGED))
def test_resume_with_other_options_is_refused_in_one_line(run_2048: Path, tmp_path: Path, option: str,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    before = _files(run_2048)
    args = CHANGED[option](tmp_path)
    if "--timesteps" not in args:
        args += ["--timesteps", "4096"]
    assert main(["train", "--algo", "ppo-lstm", "--out", str(run_2048), "--resume", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and option in err and "Traceback" not in err, err
    assert _files(run_2048) == before


@pytest.mark.parametrize("record", ["none", "unversioned", "newer"])
def test_a_run_written_by_another_geomagnav_is_refused_in_one_line(run_2048: Path, tmp_path: Path, record: str,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """A checkpoint that keeps no run record of this version (an older geomagnav's, from before runs kept their
    options or before the record had a version; or a newer one's) is not resumed, the folder left as it is."""
    from geomagnav.experiments.train import RUN_RECORD_VERSION

    copy = tmp_path / "old"
    shutil.copytree(run_2048, copy)
    ck = torch.load(copy / "checkpoint.pt", weights_only=True)
    if record == "none":
        del ck["run_info"]["resume"]
    elif record == "unversioned":
        del ck["run_info"]["resume"]["version"]
    else:
        ck["run_info"]["resume"]["version"] = RUN_RECORD_VERSION + 1
    torch.save(ck, copy / "checkpoint.pt")
    before = _files(copy)
    assert main(["train", "--algo", "ppo-lstm", "--timesteps", "4096", "--out", str(copy), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"the run in {copy} was written by another version of geomagnav" in err
    assert err.rstrip().endswith("start a new --out") and _files(copy) == before


def test_resume_without_timesteps_continues_to_the_runs_own_budget(run_2048: Path, tmp_path: Path) -> None:
    copy = tmp_path / "C"
    shutil.copytree(run_2048, copy)
    assert main(["train", "--algo", "ppo-lstm", "--out", str(copy), "--resume"]) == 0  # not the config's 1,000,000
    assert json.loads((copy / "ppo-lstm.json").read_text())["trained"]["timesteps"] == 2048


@pytest.mark.parametrize("name", ["checkpoint.pt", "imitation.pt"])
def test_a_damaged_checkpoint_is_one_line_naming_it(tmp_path: Path, name: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / name).write_bytes(b"PK\x03\x04 not really a zip archive")
    teacher = ["--teacher", "filter-oracle"] if name == "imitation.pt" else []
    assert main(["train", "--algo", "ppo-lstm", "--out", str(tmp_path), "--resume", *teacher]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path / name) in err and "Traceback" not in err, err


def test_models_cards_and_checkpoints_share_one_mode(run_2048: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    modes = {p.name: p.stat().st_mode & 0o777 for p in run_2048.iterdir()
             if p.suffix in (".pt", ".json", ".safetensors")}
    assert set(modes) == {"checkpoint.pt", "ppo-lstm.json", "ppo-lstm.safetensors"}
    assert set(modes.values()) == {0o666 & ~umask}, modes


def test_a_run_record_of_another_version_is_refused(tmp_path: Path) -> None:
    from geomagnav.experiments.train import check_resume, resume_record

    given = resume_record({"--seed": "0"}, SHORT, PPOLSTMConfig().to_dict(), 2048)
    check_resume(tmp_path, json.loads(json.dumps(given)), given)
    for stored in ({}, {"config": given["config"]}, {k: v for k, v in given.items() if k != "version"}):
        with pytest.raises(ValueError, match=r"was written by another version of geomagnav, whose runs this one "
                                             r"does not resume; start a new --out$"):
            check_resume(tmp_path, stored, given)
