"""sb3-contrib's RecurrentPPO set up as our trainer's reference: the paper's own stack, same env,
inputs and Table 1 settings (`geomagnav bench --suite train`, ``analysis/compare_trainers.py``)."""

from __future__ import annotations

from typing import Any

from geomagnav.envs import NavCore
from geomagnav.field import FieldGrid
from geomagnav.inputs.env import InputEnv

SB3_NUM_ENVS = 8


def sb3_recurrent_ppo(grid: FieldGrid, cfg: Any, seed: int, num_envs: int = SB3_NUM_ENVS) -> Any:
    """sb3-contrib's RecurrentPPO with the Table 1 settings of ``cfg``, on the same env as ours, with
    ``num_envs`` envs of ``cfg.n_steps // num_envs`` steps a rollout (1 env: the paper's set-up)."""
    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import VecNormalize

    from geomagnav.envs.vec_env import NavVecEnv

    venv = NavVecEnv(num_envs, batched=InputEnv(NavCore(num_envs, grid=grid), "navigator-features"))
    venv.seed(seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=cfg.clip_obs)
    return RecurrentPPO(
        "MlpLstmPolicy", venv, seed=seed, verbose=0, n_steps=cfg.n_steps // num_envs,
        batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        policy_kwargs={"lstm_hidden_size": cfg.lstm_hidden_size, "n_lstm_layers": 1, "ortho_init": False,
                       "log_std_init": cfg.log_std_init, "activation_fn": torch.nn.ReLU,
                       "net_arch": {"pi": [64, 64], "vf": [64, 64]}})
