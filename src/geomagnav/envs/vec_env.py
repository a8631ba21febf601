"""A Stable-Baselines3 `VecEnv` view of :class:`~geomagnav.envs.core.NavCore` (auto-resetting)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from geomagnav.envs.config import NavConfig
from geomagnav.envs.core import NavCore
from geomagnav.envs.gym_env import OBS_BOUND_NT
from geomagnav.envs.protocol import BatchedEnv
from geomagnav.field import FieldGrid


class NavVecEnv(VecEnv):
    """N vehicles of the batched core behind SB3's VecEnv API.

    Ended episodes restart at once; their last observation is in
    ``infos[k]["terminal_observation"]`` and ``infos[k]["TimeLimit.truncated"]`` tells a truncation,
    as SB3 expects. ``infos[k]["is_success"]`` is set on every ended episode.
    """

    def __init__(self, num_envs: int, config: NavConfig | None = None, grid: FieldGrid | None = None,
                 batched: BatchedEnv | None = None) -> None:
        # ``batched``: step this (auto-resetting) batched env instead, e.g. a core behind a wrapper.
        self.core = batched if batched is not None else NavCore(num_envs, config, grid, autoreset=True)
        bound = np.full(self.core.obs_dim, OBS_BOUND_NT, dtype=np.float32)
        bound[6:] = np.pi  # the observed heading (rad)
        observation_space = gym.spaces.Box(-bound, bound, dtype=np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (self.core.act_dim,), np.float32)
        super().__init__(self.core.num_envs, observation_space, action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self) -> np.ndarray:
        obs = self.core.reset(seed=self._seed)
        self._seed = None
        return obs

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seed = seed
        return [seed] * self.num_envs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs, self.core.act_dim)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, reward, terminated, truncated, info = self.core.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for k in np.flatnonzero(dones):
            infos[k] = {"terminal_observation": info["final_obs"][k],
                        "TimeLimit.truncated": bool(truncated[k] and not terminated[k]),
                        "is_success": bool(info["success"][k]),
                        "episode": {"r": float(info["episode_return"][k]), "l": int(info["episode_length"][k])}}
        return obs, reward, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name == "render_mode":  # the core draws nothing
            return [None] * len(self._indices(indices))
        return [getattr(self.core, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.core, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise NotImplementedError("NavVecEnv has no per-environment objects; use .core")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices
