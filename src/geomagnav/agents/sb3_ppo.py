"""The memoryless PPO navigator: Stable-Baselines3's ActorCriticPolicy, loaded without pickle."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from geomagnav.agents.hyperparameters import PPOHyperparameters

OBS_CLIP = 10.0
OBS_EPS = 1e-8
#: The policy fields, stored in the weights file so that a tuned network loads with its own shape.
POLICY_FIELDS = ("net_arch_pi", "net_arch_vf", "activation", "log_std_init", "ortho_init")


@dataclass
class PPOConfig(PPOHyperparameters):
    """Hyperparameters of the memoryless SB3 PPO: Table 1's where they apply (all of
    :class:`PPOHyperparameters`, SB3 names; ``n_steps`` counts the samples of all envs together, SB3's
    ``n_steps * num_envs``). YAML: the sections of :attr:`SECTIONS` (``geomagnav train --algo ppo --config``)."""

    SECTIONS: ClassVar[dict[str, str]] = {
        "policy": "SB3 ActorCriticPolicy network",
        "ppo": "PPO / GAE update (SB3 names; Table 1 where it applies)",
        "run": "budget and vectorization",
    }

    def problems(self) -> list[str]:
        small = [] if self.batch_size > 1 else ["batch_size must be >= 2 (SB3 normalizes advantages per batch)"]
        return super().problems() + small

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.PPO`` (``n_steps`` per env)."""
        keys = ("learning_rate", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef",
                "vf_coef", "max_grad_norm")
        return {"n_steps": self.n_steps // self.num_envs, **{k: getattr(self, k) for k in keys}}

    def policy(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in POLICY_FIELDS}


def make_policy_kwargs(policy: dict[str, Any] | None = None) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of the policy fields of a :class:`PPOConfig` (default: Table 1's)."""
    p = {**PPOConfig().policy(), **(policy or {})}
    activation = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[p["activation"]]
    return {"net_arch": {"pi": list(p["net_arch_pi"]), "vf": list(p["net_arch_vf"])}, "activation_fn": activation,
            "log_std_init": float(p["log_std_init"]), "ortho_init": bool(p["ortho_init"])}


FORMAT = "geomagnav.sb3-ppo/1"


def sb3_policy(obs_dim: int, layout: dict[str, Any] | None = None) -> Any:
    """A fresh SB3 ``ActorCriticPolicy`` for ``obs_dim`` inputs and the 2 actions, of the network
    ``layout`` (the policy fields of a :class:`PPOConfig`; None: Table 1's)."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    return ActorCriticPolicy(gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
                             gym.spaces.Box(-1.0, 1.0, (2,), np.float32), lambda _: 0.0,
                             **make_policy_kwargs(layout))


def save_sb3_ppo(path: Path, policy: Any, obs_mean: np.ndarray, obs_var: np.ndarray, layout: dict[str, Any]) -> None:
    """Write ``policy``'s weights, the observation statistics and the network ``layout`` to ``path``
    (safetensors, atomically): the file :meth:`SB3PPOPolicy.load` reads."""
    from safetensors.torch import save

    from geomagnav.atomic import write_atomic

    tensors: dict[str, Any] = {f"policy.{k}": v.detach().contiguous() for k, v in policy.state_dict().items()}
    tensors["obs_rms.mean"] = torch.from_numpy(np.asarray(obs_mean, dtype=np.float64))
    tensors["obs_rms.var"] = torch.from_numpy(np.asarray(obs_var, dtype=np.float64))
    payload = save(tensors, metadata={"format": FORMAT, "obs_dim": str(len(obs_mean)), "policy": json.dumps(layout)})
    write_atomic(path, lambda fh: fh.write(payload))


class SB3PPOPolicy:
    """SB3 ``predict`` of a trained PPO policy on raw inputs (normalized with the saved statistics).
    Deterministic actions come from :class:`~geomagnav.agents.fast_policy.NumpyMLPActor` (row by row: a
    vehicle's action does not depend on its batch), stochastic ones (and all with ``compiled`` False) from
    torch."""

    def __init__(self, policy: Any, mean: np.ndarray, var: np.ndarray, compiled: bool = True) -> None:
        from geomagnav.agents.fast_policy import NumpyMLPActor

        self.policy, self.mean, self.var = policy, mean, var
        self.fast = NumpyMLPActor(policy, mean, var, OBS_EPS, OBS_CLIP) if compiled else None

    @property
    def torch_agent(self) -> SB3PPOPolicy:
        """The same policy with every action from torch (SB3's own ``predict``), as the PPO-LSTM actor's
        ``torch_agent``: what the compiled actor is timed against."""
        return SB3PPOPolicy(self.policy, self.mean, self.var, compiled=False)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        if deterministic and self.fast is not None:
            return self.fast.actions(observation), None
        x = np.clip((observation - self.mean) / np.sqrt(self.var + OBS_EPS), -OBS_CLIP, OBS_CLIP)
        action, _ = self.policy.predict(x.astype(np.float32), deterministic=deterministic)
        return np.clip(action, -1.0, 1.0), None

    @classmethod
    def load(cls, path: str | Path) -> SB3PPOPolicy:
        from safetensors import safe_open
        from safetensors.torch import load_file

        with safe_open(str(path), framework="pt") as fh:
            meta = dict(fh.metadata() or {})
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a PPO model file (format {meta.get('format')!r})")
        tensors = load_file(str(path))
        obs_dim = int(meta["obs_dim"])
        layout = json.loads(meta["policy"]) if "policy" in meta else None  # older files: Table 1's network
        policy = sb3_policy(obs_dim, layout)
        policy.load_state_dict({k[len("policy."):]: v for k, v in tensors.items() if k.startswith("policy.")})
        policy.set_training_mode(False)
        return cls(policy, tensors["obs_rms.mean"].numpy(), tensors["obs_rms.var"].numpy())
