"""Checkpoints by wall time (``checkpoint_every_s``): a run shorter than ``checkpoint_every`` updates still
leaves a checkpoint to resume from after kill -9, and writing checkpoints changes nothing a run trains."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import torch

from geomagnav.agents.ppo_lstm import PPOLSTMConfig, PPOLSTMTrainer
from geomagnav.agents.ppo_lstm.checkpoint import CHECKPOINT_NAME, read_checkpoint
from geomagnav.agents.ppo_lstm.toy_envs import PointNavEnv, policy_params, toy_config

torch.set_num_threads(1)

NEVER_BY_COUNT = 10**9  # updates: only the wall-time interval writes checkpoints


def _env() -> PointNavEnv:
    return PointNavEnv(8, max_steps=20, seed=7)


def _assert_same_weights(a: PPOLSTMTrainer, b: PPOLSTMTrainer) -> None:
    for k, v in policy_params(a.policy).items():
        assert torch.equal(v, policy_params(b.policy)[k]), k


def _watch(folder: Path, seen: list[int | None]) -> Any:
    """An ``on_update`` that records which update the checkpoint on disk holds as each update ends
    (before that update's own checkpoint is due), None while there is none."""
    def on_update(stats: Any) -> None:
        path = folder / CHECKPOINT_NAME
        seen.append(read_checkpoint(path)["num_updates"] if path.exists() else None)

    return on_update


def test_a_run_shorter_than_the_update_interval_checkpoints_by_time_and_resumes_exactly(tmp_path: Path) -> None:
    cfg = toy_config(total_timesteps=256 * 3, checkpoint_dir=str(tmp_path), checkpoint_every=NEVER_BY_COUNT,
                     checkpoint_every_s=0.0)
    straight = PPOLSTMTrainer(_env(), cfg.replace(checkpoint_dir=None)).train()
    seen: list[int | None] = []
    timed = PPOLSTMTrainer(_env(), cfg, on_update=_watch(tmp_path, seen)).train()
    assert seen == [None, 1, 2]  # one after every update, the first one included
    assert read_checkpoint(tmp_path / CHECKPOINT_NAME)["num_updates"] == 3
    _assert_same_weights(straight, timed)  # writing checkpoints draws no random numbers

    # what a kill -9 during update 2 leaves on disk: the checkpoint of update 1
    first = PPOLSTMTrainer(_env(), cfg.replace(checkpoint_dir=str(tmp_path / "killed"))).train(256)
    resumed = PPOLSTMTrainer.resume(tmp_path / "killed" / CHECKPOINT_NAME, PointNavEnv(8, max_steps=20, seed=0))
    assert first.num_updates == resumed.num_updates == 1
    resumed.train()
    _assert_same_weights(straight, resumed)
    assert straight.episodes == resumed.episodes


def test_the_interval_counts_from_the_last_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Updates of 25 s (a fake wall clock) and a 60 s interval: checkpoints after updates 3 and 6, each
    interval counted from the end of the last write; and none by time with ``checkpoint_every_s: null``."""
    now = [1000.0]
    monkeypatch.setattr(time, "monotonic", lambda: now[0])
    seen: list[int | None] = []
    watch = _watch(tmp_path, seen)

    def update_of_25_s(stats: Any) -> None:
        watch(stats)
        now[0] += 25.0

    cfg = toy_config(total_timesteps=256 * 7, checkpoint_dir=str(tmp_path), checkpoint_every=NEVER_BY_COUNT,
                     checkpoint_every_s=60.0)
    PPOLSTMTrainer(_env(), cfg, on_update=update_of_25_s).train()
    assert seen == [None, None, None, 3, 3, 3, 6]
    (tmp_path / CHECKPOINT_NAME).unlink()
    seen.clear()
    PPOLSTMTrainer(_env(), cfg.replace(checkpoint_every_s=None, checkpoint_every=2), on_update=watch).train(256 * 3)
    assert seen == [None, None, 2]  # by update count alone


def test_either_interval_writes_a_checkpoint(tmp_path: Path) -> None:
    cfg = toy_config(total_timesteps=256 * 3, checkpoint_dir=str(tmp_path), checkpoint_every=2,
                     checkpoint_every_s=1e9)
    seen: list[int | None] = []
    PPOLSTMTrainer(_env(), cfg, on_update=_watch(tmp_path, seen)).train()
    assert seen == [None, None, 2]


def test_the_time_interval_round_trips_through_yaml_dict_and_checkpoint(tmp_path: Path) -> None:
    assert PPOLSTMConfig().checkpoint_every_s == 60.0
    for value in (12.5, 0.0, None):
        cfg = toy_config(checkpoint_every_s=value)
        assert cfg.to_sections()["run"]["checkpoint_every_s"] == value
        cfg.to_yaml(tmp_path / "c.yaml")
        assert PPOLSTMConfig.from_yaml(tmp_path / "c.yaml") == cfg
        assert PPOLSTMConfig.from_dict(cfg.to_dict()) == cfg
    (tmp_path / "int.yaml").write_text("run:\n  checkpoint_every_s: 30\n")
    assert PPOLSTMConfig.from_yaml(tmp_path / "int.yaml").checkpoint_every_s == 30.0
    cfg = toy_config(total_timesteps=256, checkpoint_dir=str(tmp_path / "run"), checkpoint_every_s=7.5)
    path = PPOLSTMTrainer(_env(), cfg).train().save_checkpoint()
    assert read_checkpoint(path)["config"]["checkpoint_every_s"] == 7.5
    assert PPOLSTMTrainer.resume(path, _env()).config.checkpoint_every_s == 7.5


@pytest.mark.parametrize(("value", "message"), [(-1.0, "checkpoint_every_s must be >= 0 (seconds) or null"),
                                                (float("inf"), "checkpoint_every_s must be finite"),
                                                ("soon", "config key 'checkpoint_every_s' must be a number")])
def test_a_bad_time_interval_is_a_one_line_error(tmp_path: Path, value: Any, message: str) -> None:
    with pytest.raises(ValueError) as info:
        PPOLSTMConfig.from_dict({"checkpoint_every_s": value})
    assert message in str(info.value) and "\n" not in str(info.value)


_KILLED_RUN = """
import sys, torch
from geomagnav.agents.ppo_lstm import PPOLSTMTrainer
from geomagnav.agents.ppo_lstm.toy_envs import PointNavEnv, toy_config
torch.set_num_threads(1)
cfg = toy_config(total_timesteps=256 * 10**6, checkpoint_dir=sys.argv[1], checkpoint_every=10**9,
                 checkpoint_every_s=0.0)
PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg).train()
"""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_a_run_killed_with_sigkill_resumes_from_its_time_checkpoint(tmp_path: Path) -> None:
    """A real kill -9 of a run that would take 10^6 updates, once its first checkpoint is on disk: the
    checkpoint reads back whole and continues exactly as an uninterrupted run."""
    path = tmp_path / CHECKPOINT_NAME
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(tmp_path)])
    try:
        deadline = time.monotonic() + 300
        while not path.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        proc.kill()  # SIGKILL: no handler runs, nothing is flushed
        proc.wait()
    assert path.exists(), f"the run wrote no checkpoint (exit {proc.returncode})"
    resumed = PPOLSTMTrainer.resume(path, PointNavEnv(8, max_steps=20, seed=0))
    target = (resumed.num_updates + 2) * 256
    resumed.train(target)
    straight = PPOLSTMTrainer(_env(), toy_config(total_timesteps=target)).train()
    _assert_same_weights(straight, resumed)
