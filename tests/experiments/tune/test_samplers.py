"""The search spaces (experiments.tune.samplers): every sampled config is a valid config."""

from __future__ import annotations

import optuna
import pytest

from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.sb3_ppo import PPOConfig
from geomagnav.experiments.tune.samplers import SAMPLERS


@pytest.mark.parametrize("algo", sorted(SAMPLERS))
def test_every_sampled_config_is_valid(algo: str) -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    base = PPOLSTMConfig() if algo == "ppo-lstm" else PPOConfig()
    for _ in range(30):
        trial = study.ask()
        config = base.replace(**SAMPLERS[algo](trial))
        assert config.batch_size <= config.n_steps and config.n_steps % config.num_envs == 0
        study.tell(trial, 0.0)
