"""The memoryless PPO navigator: Stable-Baselines3's ActorCriticPolicy, loaded without pickle."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml

from geomagnav.agents.ppo_lstm.config import ACTIVATIONS, build_checked, flatten_sections

# The paper's Table 1 values where they apply to a memoryless PPO (SB3 names).
PPO_HYPERPARAMETERS: dict[str, Any] = {
    "learning_rate": 1.0881e-4, "n_steps": 2048, "batch_size": 512, "n_epochs": 20, "gamma": 0.995,
    "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 3.65e-6, "vf_coef": 0.462, "max_grad_norm": 0.8,
}
OBS_CLIP = 10.0
OBS_EPS = 1e-8


#: The YAML sections of :class:`PPOConfig` (``geomagnav train --algo ppo --config``).
PPO_SECTIONS: dict[str, str] = {
    "policy": "SB3 ActorCriticPolicy network",
    "ppo": "PPO / GAE update (SB3 names; Table 1 where it applies)",
    "run": "budget and vectorization",
}
#: The policy fields, stored in the weights file so that a tuned network loads with its own shape.
POLICY_FIELDS = ("net_arch_pi", "net_arch_vf", "activation", "log_std_init", "ortho_init")


def _f(default: Any, section: str) -> Any:
    return field(default=default, metadata={"section": section})


@dataclass
class PPOConfig:
    """Hyperparameters of the memoryless SB3 PPO; the defaults are :data:`PPO_HYPERPARAMETERS` and
    :func:`make_policy_kwargs` (Table 1 where it applies). YAML: the sections of :data:`PPO_SECTIONS`."""

    net_arch_pi: list[int] = field(default_factory=lambda: [64, 64], metadata={"section": "policy"})
    net_arch_vf: list[int] = field(default_factory=lambda: [64, 64], metadata={"section": "policy"})
    activation: str = _f("relu", "policy")
    log_std_init: float = _f(-2.0, "policy")
    ortho_init: bool = _f(False, "policy")
    learning_rate: float = _f(1.0881e-4, "ppo")
    n_steps: int = _f(2048, "ppo")  # samples per update, all envs together (SB3's n_steps * num_envs)
    batch_size: int = _f(512, "ppo")
    n_epochs: int = _f(20, "ppo")
    gamma: float = _f(0.995, "ppo")
    gae_lambda: float = _f(0.95, "ppo")
    clip_range: float = _f(0.2, "ppo")
    ent_coef: float = _f(3.65e-6, "ppo")
    vf_coef: float = _f(0.462, "ppo")
    max_grad_norm: float = _f(0.8, "ppo")
    total_timesteps: int = _f(1_000_000, "run")
    num_envs: int = _f(8, "run")
    seed: int = _f(0, "run")

    def __post_init__(self) -> None:
        errors = [msg for ok, msg in (
            (self.activation in ACTIVATIONS, f"activation must be one of {ACTIVATIONS}"),
            (all(int(w) >= 1 for w in [*self.net_arch_pi, *self.net_arch_vf]), "net_arch widths must be >= 1"),
            (self.learning_rate > 0, "learning_rate must be > 0"),
            (self.num_envs >= 1 and self.n_steps >= self.num_envs and self.n_steps % self.num_envs == 0,
             f"n_steps ({self.n_steps}) must be a positive multiple of num_envs ({self.num_envs})"),
            (1 < self.batch_size <= self.n_steps, "batch_size must be in [2, n_steps]"),
            (self.n_epochs >= 1, "n_epochs must be >= 1"),
            (0 <= self.gamma <= 1 and 0 <= self.gae_lambda <= 1, "gamma and gae_lambda must be in [0, 1]"),
            (self.clip_range > 0 and self.max_grad_norm > 0, "clip_range and max_grad_norm must be > 0"),
            (self.total_timesteps >= 0, "total_timesteps must be >= 0"),
        ) if not ok]
        if errors:
            raise ValueError("invalid PPOConfig: " + "; ".join(errors))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PPOConfig:
        """Build from a flat mapping; unknown keys raise ``ValueError``, values are type-checked."""
        return build_checked(cls, data)

    def replace(self, **changes: Any) -> PPOConfig:
        """A validated copy with some fields changed (unknown names raise ``ValueError``)."""
        return self.from_dict({**self.to_dict(), **changes})

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.PPO`` (``n_steps`` per env)."""
        keys = ("learning_rate", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef",
                "vf_coef", "max_grad_norm")
        return {"n_steps": self.n_steps // self.num_envs, **{k: getattr(self, k) for k in keys}}

    def policy(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in POLICY_FIELDS}

    @classmethod
    def from_yaml(cls, path: str | Path) -> PPOConfig:
        """Load a sectioned YAML file (sections ``policy``, ``ppo``, ``run``); errors name the bad key."""
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
        try:
            return cls.from_dict(flatten_sections(cls, data or {}, PPO_SECTIONS, "PPO config"))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def to_yaml(self, path: str | Path | None = None) -> str:
        sections: dict[str, dict[str, Any]] = {s: {} for s in PPO_SECTIONS}
        for f in dataclasses.fields(self):
            sections[f.metadata["section"]][f.name] = getattr(self, f.name)
        text = yaml.safe_dump(sections, sort_keys=False, default_flow_style=False)
        if path is not None:
            Path(path).write_text(text, encoding="utf-8")
        return text


def make_policy_kwargs(policy: dict[str, Any] | None = None) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of the policy fields of a :class:`PPOConfig` (default: Table 1's)."""
    p = {**PPOConfig().policy(), **(policy or {})}
    activation = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[p["activation"]]
    return {"net_arch": {"pi": list(p["net_arch_pi"]), "vf": list(p["net_arch_vf"])}, "activation_fn": activation,
            "log_std_init": float(p["log_std_init"]), "ortho_init": bool(p["ortho_init"])}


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
        layout = json.loads(meta["policy"]) if "policy" in meta else None  # older files: Table 1's network
        policy = ActorCriticPolicy(gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
                                   gym.spaces.Box(-1.0, 1.0, (2,), np.float32), lambda _: 0.0,
                                   **make_policy_kwargs(layout))
        policy.load_state_dict({k[len("policy."):]: v for k, v in tensors.items() if k.startswith("policy.")})
        policy.set_training_mode(False)
        return cls(policy, tensors["obs_rms.mean"].numpy(), tensors["obs_rms.var"].numpy())
