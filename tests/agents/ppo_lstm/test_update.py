"""The PPO minibatch update (geomagnav.agents.ppo_lstm.update): sequences, minibatches, early stop."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from geomagnav.agents.ppo_lstm import (
    PPOLSTMTrainer,
    build_sequences,
)
from geomagnav.agents.ppo_lstm.toy_envs import PointNavEnv, policy_params, toy_config
from geomagnav.agents.ppo_lstm.update import PPOUpdate

torch.set_num_threads(1)



# ------------------------------------------------------------------------------ sequences
def test_build_sequences_cuts_at_episode_starts_and_bptt_len() -> None:
    starts = np.zeros((10, 2), bool)
    starts[3, 0] = True
    starts[0, 1] = True
    env, start, length = build_sequences(starts, bptt_len=4)
    got = sorted(zip(env.tolist(), start.tolist(), length.tolist(), strict=True))
    assert got == [(0, 0, 3), (0, 3, 4), (0, 7, 3), (1, 0, 4), (1, 4, 4), (1, 8, 2)]
    env, start, length = build_sequences(starts, bptt_len=None)
    assert sorted(zip(env.tolist(), start.tolist(), length.tolist(), strict=True)) == [
        (0, 0, 3), (0, 3, 7), (1, 0, 10)]


@pytest.mark.parametrize("kernel", ["numba", "onednn"])
@pytest.mark.parametrize("layout", [dict(), dict(n_lstm_layers=2), dict(shared_lstm=True, enable_critic_lstm=False),
                                    dict(enable_critic_lstm=False), dict(ortho_init=True, activation="tanh")])
def test_first_epoch_log_probs_and_values_equal_rollout(layout: dict[str, Any], kernel: str) -> None:
    # short episodes (7 steps) so that episode starts fall inside sequences' rollout windows
    cfg = toy_config(**layout, lstm_kernel=kernel)
    tr = PPOLSTMTrainer(PointNavEnv(cfg.num_envs, max_steps=7, seed=0), cfg)
    tr.rollout.start(cfg.seed)
    tr._collect_rollout()
    tr._collect_rollout()  # second rollout: sequences at t=0 start mid-episode from stored states
    buf = tr.rollout.buffer
    assert buf.episode_start[1:].any()
    seqs = build_sequences(buf.episode_start, cfg.bptt_len)
    seen = []
    with torch.no_grad():
        for mb in tr.update.minibatches(*seqs):
            mean, values = tr.update.evaluate_minibatch(buf, mb)
            vflat = mb[3]
            logp = tr.policy.log_prob(mean, buf.actions.reshape(-1, tr.act_dim)[vflat])
            # the rollout stepped torch.lstm_cell one step at a time, the minibatch runs whole sequences
            # through another kernel: float32 rounding, in the log-probs times (a − μ)/σ² with σ = e⁻² here
            torch.testing.assert_close(logp, buf.log_probs.reshape(-1)[vflat], atol=1e-4, rtol=1e-5)
            torch.testing.assert_close(values, buf.values.reshape(-1)[vflat], atol=1e-5, rtol=1e-5)
            seen.append(vflat)
            assert vflat.numel() == min(cfg.batch_size, cfg.n_steps - sum(s.numel() for s in seen[:-1]))
            if kernel == "numba":  # sequences longest first: valid_flat is their packed layout
                assert torch.equal(mb[1].sum(0), torch.sort(mb[1].sum(0), descending=True, stable=True).values)
    # every sample exactly once per epoch
    assert torch.equal(torch.sort(torch.cat(seen)).values, torch.arange(cfg.n_steps))




def test_target_kl_stops_the_epochs_early() -> None:
    cfg = toy_config(target_kl=1e-9, n_epochs=5, learning_rate=1e-2)
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=0), cfg).train(256)
    assert tr.update_history[0].epochs_done < cfg.n_epochs


@pytest.mark.parametrize("kernel", ["numba", "onednn"])
def test_the_direct_adam_step_is_the_optimizers(kernel: str, monkeypatch: pytest.MonkeyPatch) -> None:
    runs = []
    for direct in (True, False):
        if not direct:
            monkeypatch.setattr(PPOUpdate, "_adam_step", lambda self: self.optimizer.step())
        tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=5), toy_config(lstm_kernel=kernel)).train()
        runs.append((policy_params(tr.policy), tr.optimizer.state_dict()["state"][0]))
    (params_a, state_a), (params_b, state_b) = runs
    assert all(torch.equal(params_a[k], params_b[k]) for k in params_a)
    assert all(torch.equal(state_a[k], state_b[k]) for k in state_a)
