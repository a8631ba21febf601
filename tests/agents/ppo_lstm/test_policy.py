"""The recurrent actor-critic (geomagnav.agents.ppo_lstm.policy): state resets, the sequence path."""

from __future__ import annotations

import torch

from geomagnav.agents.ppo_lstm import (
    RecurrentActorCritic,
)
from geomagnav.agents.ppo_lstm.toy_envs import toy_config

torch.set_num_threads(1)



def test_lstm_state_resets_at_episode_start() -> None:
    torch.manual_seed(0)
    pol = RecurrentActorCritic(6, 2, toy_config())
    obs = torch.randn(5, 3, 6)
    with torch.no_grad():
        state = pol.initial_state(3)
        for t in range(4):
            _, _, state = pol.step(obs[t], state, torch.zeros(3, dtype=torch.bool))
        assert state.pi[0].abs().sum() > 0
        reset = torch.tensor([True, False, True])
        mean_r, value_r, st_r = pol.step(obs[4], state, reset)
        mean_f, value_f, st_f = pol.step(obs[4], pol.initial_state(3), torch.zeros(3, dtype=torch.bool))
        # assert_close's float32 defaults (1.3e-6 relative, 1e-5 absolute): a state zeroed at the reset
        # against a fresh zero one, beside other rows; a kept state would differ by far more (below)
        torch.testing.assert_close(mean_r[reset], mean_f[reset])
        torch.testing.assert_close(value_r[reset], value_f[reset])
        torch.testing.assert_close(st_r.pi[0][:, reset], st_f.pi[0][:, reset])
        assert not torch.allclose(mean_r[~reset], mean_f[~reset])
        # the one-call sequence path equals stepping
        state = pol.initial_state(3)
        means = []
        for t in range(5):
            m, _, state = pol.step(obs[t], state, torch.zeros(3, dtype=torch.bool))
            means.append(m)
        seq_mean, _ = pol.evaluate_sequences(obs, pol.initial_state(3), torch.ones(5, 3, dtype=torch.bool))
        # nn.LSTM over the sequence against five lstm_cell steps: float32 rounding of two kernels
        torch.testing.assert_close(seq_mean, torch.stack(means).reshape(15, 2), atol=1e-6, rtol=1e-5)
