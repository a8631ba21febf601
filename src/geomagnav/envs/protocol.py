"""The interface that trainers and evaluators use to step many vehicles at once."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class BatchedEnv(Protocol):
    """N independent episodes stepped together, with automatic reset.

    ``step`` returns ``(obs, reward, terminated, truncated, info)``:

    - ``obs`` float32 (N, obs_dim): for a vehicle whose episode just ended, the first
      observation of its next episode; the last observation of the ended one is
      ``info["final_obs"][k]`` (needed to bootstrap the value on truncation).
    - ``reward`` float32 (N,), ``terminated`` / ``truncated`` bool (N,).
    - ``info`` a dict of arrays over the N vehicles: ``final_obs`` (N, obs_dim), ``success``
      (bool, meaningful where an episode ended), ``episode_return`` and ``episode_length`` (of the
      episode that ended, else 0).
    """

    num_envs: int
    obs_dim: int
    act_dim: int

    def reset(self, seed: int | None = None) -> np.ndarray: ...

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]: ...
