"""The memoryless PPO navigator: Stable-Baselines3's ActorCriticPolicy, loaded without pickle."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

# The paper's Table 1 values where they apply to a memoryless PPO (SB3 names).
PPO_HYPERPARAMETERS: dict[str, Any] = {
    "learning_rate": 1.0881e-4, "n_steps": 2048, "batch_size": 512, "n_epochs": 20, "gamma": 0.995,
    "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 3.65e-6, "vf_coef": 0.462, "max_grad_norm": 0.8,
}
OBS_CLIP = 10.0
OBS_EPS = 1e-8


def make_policy_kwargs() -> dict[str, Any]:
    return {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.ReLU, "log_std_init": -2.0,
            "ortho_init": False}


class SB3PPOPolicy:
    """SB3 ``predict`` of a trained PPO policy on raw inputs (normalized with the saved statistics)."""

    def __init__(self, policy: Any, mean: np.ndarray, var: np.ndarray) -> None:
        self.policy, self.mean, self.var = policy, mean, var

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        x = np.clip((observation - self.mean) / np.sqrt(self.var + OBS_EPS), -OBS_CLIP, OBS_CLIP)
        action, _ = self.policy.predict(x.astype(np.float32), deterministic=deterministic)
        return np.clip(action, -1.0, 1.0), None

    @classmethod
    def load(cls, path: str | Path) -> SB3PPOPolicy:
        from safetensors import safe_open
        from safetensors.torch import load_file
        from stable_baselines3.common.policies import ActorCriticPolicy

        with safe_open(str(path), framework="pt") as fh:
            meta = dict(fh.metadata() or {})
        if meta.get("format") != "geomagnav.sb3-ppo/1":
            raise ValueError(f"{path}: not a PPO model file (format {meta.get('format')!r})")
        tensors = load_file(str(path))
        obs_dim = int(meta["obs_dim"])
        policy = ActorCriticPolicy(gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
                                   gym.spaces.Box(-1.0, 1.0, (2,), np.float32), lambda _: 0.0,
                                   **make_policy_kwargs())
        policy.load_state_dict({k[len("policy."):]: v for k, v in tensors.items() if k.startswith("policy.")})
        policy.set_training_mode(False)
        return cls(policy, tensors["obs_rms.mean"].numpy(), tensors["obs_rms.var"].numpy())
