"""A trained PPO-LSTM navigator: SB3-style ``predict`` and a pickle-free model file.

The model file is one ``.safetensors`` file: the policy tensors (``policy.*``), the observation
normalizer (``obs_rms.mean``/``obs_rms.var``/``obs_rms.count``, float64) and, in the string
metadata, the config as JSON plus ``obs_dim``/``act_dim``. Loading it runs no Python code.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save

from geomagnav.atomic import write_atomic

from .config import PPOLSTMConfig
from .normalize import RunningMeanStd
from .policy import RecurrentActorCritic

MODEL_FORMAT = "geomagnav.ppo_lstm.model/1"

#: The ``state`` of :meth:`PPOLSTMAgent.predict`: actor LSTM ``(h, c)``, each float32
#: (n_layers, n_envs, hidden) — the same layout as sb3-contrib's ``RecurrentPPO.predict``.
PredictState = tuple[np.ndarray, np.ndarray]


class PPOLSTMAgent:
    """Policy + observation normalizer, for evaluation.

    Args:
        policy: the network (shared with a trainer when made by ``PPOLSTMTrainer.agent``).
        obs_rms: running statistics used to normalize raw observations (None = no normalization).
        config: the training config (clip/epsilon of the normalization are read from it).
    """

    name = "ppo-lstm"
    privileged = False  # sees only its observations (geomagnav.agents.base.Navigator contract)

    def __init__(self, policy: RecurrentActorCritic, obs_rms: RunningMeanStd | None,
                 config: PPOLSTMConfig) -> None:
        self.policy = policy
        self.obs_rms = obs_rms
        self.config = config

    @property
    def obs_dim(self) -> int:
        return self.policy.obs_dim

    @property
    def act_dim(self) -> int:
        return self.policy.act_dim

    def bind(self, core: object) -> None:
        """Navigator interface: a non-privileged navigator ignores the core."""

    def initial_state(self, n_envs: int = 1) -> PredictState:
        """Zero actor state for ``n_envs`` vehicles."""
        shape = (self.policy.n_layers, n_envs, self.policy.hidden_size)
        return np.zeros(shape, np.float32), np.zeros(shape, np.float32)

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """Raw (…, obs_dim) observations -> the float32 inputs the network was trained on."""
        if self.obs_rms is None:
            return np.asarray(obs, np.float32)
        return self.obs_rms.normalize(obs, self.config.clip_obs, self.config.norm_epsilon)

    def predict(self, observation: np.ndarray, state: PredictState | None = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, PredictState]:
        """SB3 ``predict``: action(s) for raw observation(s) and the next recurrent state.

        Args:
            observation: raw observation (obs_dim,) for one vehicle, or (n, obs_dim) for n.
            state: what the previous call returned; None = zero state (start of an episode).
            episode_start: (n,) bool, true where an episode starts at this observation (the
                state is zeroed there); None = all false.
            deterministic: the Gaussian mean if true, else a sample (torch's global RNG).

        Returns:
            ``(action, state)``: action float32 (act_dim,) or (n, act_dim), clipped to [-1, 1];
            state as :data:`PredictState` with n envs.
        """
        obs = np.asarray(observation, np.float32)
        single = obs.ndim == 1
        obs2 = obs.reshape(1, -1) if single else obs
        if obs2.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has size {obs2.shape[-1]}, the model expects {self.obs_dim}")
        n = obs2.shape[0]
        if state is None:
            state = self.initial_state(n)
        starts = np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        with torch.inference_mode():
            x = torch.from_numpy(self.normalize_obs(obs2))
            st = (torch.as_tensor(np.asarray(state[0], np.float32)),
                  torch.as_tensor(np.asarray(state[1], np.float32)))
            mean, (h, c) = self.policy.actor_step(x, st, torch.from_numpy(starts))
            if not deterministic:
                mean = mean + torch.exp(self.policy.log_std) * torch.randn_like(mean)
            action = np.clip(mean.numpy(), -1.0, 1.0).astype(np.float32)
            new_state = (h.numpy().copy(), c.numpy().copy())
        return (action[0] if single else action), new_state

    # --------------------------------------------------------------------------- file I/O
    def save(self, path: str | Path, extra_metadata: dict[str, str] | None = None) -> Path:
        """Write the model as one ``.safetensors`` file (:func:`geomagnav.atomic.write_atomic`); returns the path."""
        path = Path(path)
        tensors: dict[str, torch.Tensor] = {
            f"policy.{k}": v.detach().clone().contiguous() for k, v in self.policy.state_dict().items()
        }
        if self.obs_rms is not None:
            tensors["obs_rms.mean"] = torch.from_numpy(self.obs_rms.mean.copy())
            tensors["obs_rms.var"] = torch.from_numpy(self.obs_rms.var.copy())
            tensors["obs_rms.count"] = torch.tensor([self.obs_rms.count], dtype=torch.float64)
        meta = {"format": MODEL_FORMAT, "config": json.dumps(self.config.to_dict()),
                "obs_dim": str(self.obs_dim), "act_dim": str(self.act_dim)}
        meta.update(extra_metadata or {})
        payload = save(tensors, metadata=meta)
        write_atomic(path, lambda fh: fh.write(payload))
        return path

    @classmethod
    def load(cls, path: str | Path) -> PPOLSTMAgent:
        """Read a file written by :meth:`save` (no unpickling). Its config is read for the network it holds: a
        run setting the file's record lacks (one added since) takes its default, which shapes no network."""
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as fh:
            meta: dict[str, Any] = dict(fh.metadata() or {})
        if meta.get("format") != MODEL_FORMAT:
            raise ValueError(f"{path}: not a PPO-LSTM model file (format {meta.get('format')!r})")
        config = PPOLSTMConfig.from_dict(json.loads(meta["config"]))
        tensors = load_file(str(path))
        policy = RecurrentActorCritic(int(meta["obs_dim"]), int(meta["act_dim"]), config)
        policy.load_state_dict({k[len("policy."):]: v for k, v in tensors.items() if k.startswith("policy.")})
        policy.eval()
        obs_rms = None
        if "obs_rms.mean" in tensors:
            obs_rms = RunningMeanStd((policy.obs_dim,))
            obs_rms.load_state_dict({"mean": tensors["obs_rms.mean"], "var": tensors["obs_rms.var"],
                                     "count": float(tensors["obs_rms.count"][0])})
        return cls(policy, obs_rms, config)

    @staticmethod
    def read_metadata(path: str | Path) -> dict[str, str]:
        """The string metadata of a model file (format, config JSON, dims, extras)."""
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as fh:
            return dict(fh.metadata() or {})
