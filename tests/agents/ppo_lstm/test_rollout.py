"""Rollout collection and GAE of the PPO-LSTM trainer (geomagnav.agents.ppo_lstm.rollout)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from geomagnav.agents.ppo_lstm import (
    PPOLSTMTrainer,
    compute_gae,
)
from geomagnav.agents.ppo_lstm.toy_envs import PointNavEnv, toy_config

torch.set_num_threads(1)



# ------------------------------------------------------------------------------------ GAE
def test_gae_hand_example_with_truncation_and_termination() -> None:
    gamma, lam = 0.9, 0.8
    # one env, 4 steps: step 1 is truncated (V(final_obs) = 10), step 2 terminates.
    rewards = np.array([[1.0], [2.0], [3.0], [4.0]], np.float32)
    values = np.array([[0.5], [1.0], [1.5], [2.0]], np.float32)
    dones = np.array([[False], [True], [True], [False]])
    last_values = np.array([3.0], np.float32)
    # the trainer adds gamma * V(final_obs) to the reward of a truncated step (SB3's bootstrap)
    rewards[1, 0] += gamma * 10.0
    adv, ret = compute_gae(rewards, values, dones, last_values, gamma, lam)
    # by hand:
    d3 = 4 + 0.9 * 3.0 - 2.0          # bootstraps on last_values
    d2 = 3 - 1.5                       # terminated: no next value
    d1 = (2 + 0.9 * 10.0) - 1.0        # truncated: the bootstrap sits in the reward
    d0 = 1 + 0.9 * 1.0 - 0.5
    a3, a2, a1 = d3, d2, d1            # the trace stops at each episode end
    a0 = d0 + 0.9 * 0.8 * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2, a3], rtol=1e-6)
    np.testing.assert_allclose(ret[:, 0], [a0 + 0.5, a1 + 1.0, a2 + 1.5, a3 + 2.0], rtol=1e-6)
    np.testing.assert_allclose(adv[:, 0], [8.6, 10.0, 1.5, 4.7], rtol=1e-6)


class RecordingEnv:
    """Wraps a BatchedEnv and keeps every step's output."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.num_envs, self.obs_dim, self.act_dim = env.num_envs, env.obs_dim, env.act_dim
        self.log: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]] = []
        self.first_obs: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> np.ndarray:
        self.first_obs = self.env.reset(seed)
        return self.first_obs

    def step(self, actions: np.ndarray) -> Any:
        out = self.env.step(actions)
        self.log.append((out[0].copy(), out[1].copy(), out[2].copy(), out[3].copy(),
                         {k: np.array(v) for k, v in out[4].items()}))
        return out


def test_truncation_bootstrap_uses_final_obs_and_pre_reset_state() -> None:
    # goals are >= 0.5 away and steps 0.05 long: 5-step episodes always truncate, never terminate
    env = RecordingEnv(PointNavEnv(4, max_steps=5, seed=1))
    cfg = toy_config(num_envs=4, n_steps=48, batch_size=48, normalize_obs=False, gamma=0.9)
    tr = PPOLSTMTrainer(env, cfg)
    tr.rollout.start(cfg.seed)
    tr._collect_rollout()
    buf = tr.rollout.buffer
    for t in (4, 9):  # the truncated steps of the first two episodes
        assert buf.dones[t].all() and buf.episode_start[t + 1].all()
        for e in range(cfg.num_envs):
            final_obs = env.log[t][4]["final_obs"][e]
            seq = torch.cat([buf.obs[t - 4:t + 1, e], torch.from_numpy(final_obs)[None]])  # whole episode
            with torch.no_grad():
                st = tr.policy.initial_state(1)
                _, v = tr.policy.evaluate_sequences(seq[:, None], st, torch.ones(6, 1, dtype=torch.bool))
            expected = env.log[t][1][e] + cfg.gamma * float(v[-1])
            # the value by the sequence path here, by stepping in the rollout: float32 rounding of two kernels
            assert buf.rewards[t, e] == pytest.approx(expected, abs=1e-5)
            assert buf.rewards[t, e] != pytest.approx(env.log[t][1][e], abs=1e-3)  # the bootstrap is there
