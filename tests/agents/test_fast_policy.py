"""The fast actor (compiled kernel for few vehicles, NumPy for batches) equals the torch policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.fast_policy import KERNEL_MAX_BATCH, NumpyLSTMActor
from geomagnav.agents.ppo_lstm import PPOLSTMAgent
from geomagnav.envs import NavConfig
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import train_ppo_lstm


@pytest.mark.parametrize("n", [1, 7, KERNEL_MAX_BATCH + 5])  # the compiled kernel, and the NumPy batch path
def test_numpy_actor_matches_torch_within_1e_5(tmp_path: Path, n: int) -> None:
    card = train_ppo_lstm(tmp_path, Recipe(timesteps=2048, seed=4, nav=NavConfig(max_steps=50)), progress=False)
    agent = PPOLSTMAgent.load(card.with_name("ppo-lstm.safetensors"))
    fast = NumpyLSTMActor(agent)
    rng = np.random.default_rng(0)
    s_torch = s_fast = None
    for t in range(30):
        obs = rng.normal(0, 1, (n, agent.obs_dim))  # inputs of the size and order of the field's, else standard
        obs[:, :6] = obs[:, :6] * 2000 + [20000, -1000, -22000] * 2
        obs = obs.astype(np.float32)
        starts = rng.random(n) < (1.0 if t == 0 else 0.1)
        a_torch, s_torch = agent.predict(obs, s_torch, starts, deterministic=True)
        a_fast, s_fast = fast.predict(obs, s_fast, starts, deterministic=True)
        # two float32 LSTM implementations, their rounding carried over 30 steps: up to ~100 float32 units
        # of an action in [-1, 1] or a state in (-1, 1); a wrong gate or weight moves them by far more
        np.testing.assert_allclose(a_fast, a_torch, atol=1e-5)
        np.testing.assert_allclose(s_fast[0], s_torch[0], atol=1e-5)
