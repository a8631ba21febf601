"""`geomagnav train --algo ppo`: Stable-Baselines3 PPO (MLP [64, 64], ReLU, normalized observations).

Trained on the batched core through :class:`~geomagnav.envs.vec_env.NavVecEnv`, with the same
navigator features as PPO-LSTM (:mod:`geomagnav.inputs.features`) and the paper's Table 1 values
where they apply to a memoryless PPO. The model is saved without pickle: the policy's weights and
the observation statistics in one safetensors file, plus the card.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from geomagnav.agents.sb3_ppo import PPOConfig, make_policy_kwargs, save_sb3_ppo
from geomagnav.envs.vec_env import NavVecEnv
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import (
    EpisodeLog,
    ProgressCallback,
    plot_training_curves,
    trained_card,
    training_env,
    write_card,
)


def train_ppo(out: Path, recipe: Recipe, resume: bool = False, progress: bool = True,
              on_progress: ProgressCallback | None = None) -> Path:
    """Train the SB3 PPO run of ``recipe`` (ppo, no teacher; its hyperparameters a :class:`PPOConfig`);
    ``on_progress``: called after every rollout, see :data:`~geomagnav.experiments.train.ProgressCallback`."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    if resume:
        raise ValueError("--resume is supported for ppo-lstm only; SB3 PPO runs restart")
    if recipe.algorithm != "ppo" or recipe.imitation is not None:
        raise ValueError(f"train_ppo trains PPO runs of ppo, not {recipe.command()!r}")
    nav, seed = recipe.nav, recipe.seed
    cfg = recipe.config.replace(seed=seed)
    assert isinstance(cfg, PPOConfig)
    total = int(recipe.timesteps or cfg.total_timesteps)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    batched = training_env(cfg.num_envs, nav, recipe.inputs)
    venv = NavVecEnv(cfg.num_envs, batched=batched)
    venv.seed(seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0)
    model = PPO("MlpPolicy", venv, seed=seed, policy_kwargs=make_policy_kwargs(cfg.policy()), verbose=0,
                **cfg.sb3_kwargs())
    log = EpisodeLog(out)
    bar = tqdm(total=total, unit="step", desc="ppo", disable=not progress)
    recent: deque[bool] = deque(maxlen=100)

    class Logger(BaseCallback):
        def _on_step(self) -> bool:
            for k, info in enumerate(self.locals["infos"]):
                if "episode" in info:
                    log.episode(self.num_timesteps, k, info["is_success"], info["episode"]["r"], info["episode"]["l"])
                    recent.append(bool(info["is_success"]))
            bar.update(self.num_timesteps - bar.n)
            return True

        def _on_rollout_end(self) -> None:
            log.flush()
            if on_progress is not None:
                on_progress(self.num_timesteps, float(np.mean(recent)) if recent else None)

    started = time.time()
    try:
        model.learn(total, callback=Logger())
    finally:
        bar.close()
        log.close()
    wall = time.time() - started
    weights = out / "ppo.safetensors"
    save_sb3_ppo(weights, model.policy, venv.obs_rms.mean, venv.obs_rms.var, cfg.policy())
    card = trained_card(dataclasses.replace(recipe, timesteps=total), weights, timesteps=int(model.num_timesteps),
                        train_wall_s=round(wall, 1))
    card_path = out / "ppo.json"
    write_card(card_path, card)
    plot_training_curves({"ppo": out / "episodes.csv"}, out / "curves.png")
    return card_path
