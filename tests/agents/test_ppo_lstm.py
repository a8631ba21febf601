"""Tests of the PPO-LSTM trainer (geomagnav.agents.ppo_lstm) on small NumPy toy envs."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from geomagnav.agents.ppo_lstm import (
    PPOLSTMAgent,
    PPOLSTMConfig,
    PPOLSTMTrainer,
    RecurrentActorCritic,
    RecurrentState,
    build_sequences,
    compute_gae,
)
from geomagnav.agents.ppo_lstm.toy_envs import CueMemoryEnv, PointNavEnv

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[2]


def small_config(**kw: Any) -> PPOLSTMConfig:
    """A few-second config: 8 envs x 32 steps per update, minibatches that cut sequences."""
    base: dict[str, Any] = dict(num_envs=8, n_steps=256, batch_size=96, n_epochs=2, bptt_len=12,
                                lstm_hidden_size=16, net_arch_pi=[16], net_arch_vf=[16], learning_rate=1e-3,
                                total_timesteps=256 * 4, seed=3)
    base.update(kw)
    return PPOLSTMConfig(**base)


def params_of(tr: PPOLSTMTrainer) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in tr.policy.state_dict().items()}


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
    cfg = small_config(num_envs=4, n_steps=48, batch_size=48, normalize_obs=False, gamma=0.9)
    tr = PPOLSTMTrainer(env, cfg)
    tr._start_env(cfg.seed)
    tr._collect_rollout()
    buf = tr._buf
    for t in (4, 9):  # the truncated steps of the first two episodes
        assert buf.dones[t].all() and buf.episode_start[t + 1].all()
        for e in range(cfg.num_envs):
            final_obs = env.log[t][4]["final_obs"][e]
            seq = torch.cat([buf.obs[t - 4:t + 1, e], torch.from_numpy(final_obs)[None]])  # whole episode
            with torch.no_grad():
                st = tr.policy.initial_state(1)
                _, v = tr.policy.evaluate_sequences(seq[:, None], st, torch.ones(6, 1, dtype=torch.bool))
            expected = env.log[t][1][e] + cfg.gamma * float(v[-1])
            assert buf.rewards[t, e] == pytest.approx(expected, abs=1e-5)
            assert buf.rewards[t, e] != pytest.approx(env.log[t][1][e], abs=1e-3)  # the bootstrap is there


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


@pytest.mark.parametrize("layout", [dict(), dict(n_lstm_layers=2), dict(shared_lstm=True, enable_critic_lstm=False),
                                    dict(enable_critic_lstm=False), dict(ortho_init=True, activation="tanh")])
def test_first_epoch_log_probs_and_values_equal_rollout(layout: dict[str, Any]) -> None:
    # short episodes (7 steps) so that episode starts fall inside sequences' rollout windows
    cfg = small_config(**layout)
    tr = PPOLSTMTrainer(PointNavEnv(cfg.num_envs, max_steps=7, seed=0), cfg)
    tr._start_env(cfg.seed)
    tr._collect_rollout()
    tr._collect_rollout()  # second rollout: sequences at t=0 start mid-episode from stored states
    buf = tr._buf
    assert buf.episode_start[1:].any()
    seqs = build_sequences(buf.episode_start, cfg.bptt_len)
    seen = []
    with torch.no_grad():
        for mb in tr._minibatches(*seqs):
            mean, values = tr._evaluate_minibatch(mb)
            vflat = mb[3]
            logp = tr.policy.log_prob(mean, buf.actions.reshape(-1, tr.act_dim)[vflat])
            torch.testing.assert_close(logp, buf.log_probs.reshape(-1)[vflat], atol=1e-4, rtol=1e-5)
            torch.testing.assert_close(values, buf.values.reshape(-1)[vflat], atol=1e-5, rtol=1e-5)
            seen.append(vflat)
            assert vflat.numel() == min(cfg.batch_size, cfg.n_steps - sum(s.numel() for s in seen[:-1]))
    # every sample exactly once per epoch
    assert torch.equal(torch.sort(torch.cat(seen)).values, torch.arange(cfg.n_steps))


def test_lstm_state_resets_at_episode_start() -> None:
    torch.manual_seed(0)
    pol = RecurrentActorCritic(6, 2, small_config())
    obs = torch.randn(5, 3, 6)
    with torch.no_grad():
        state = pol.initial_state(3)
        for t in range(4):
            _, _, state = pol.step(obs[t], state, torch.zeros(3, dtype=torch.bool))
        assert state.pi[0].abs().sum() > 0
        reset = torch.tensor([True, False, True])
        mean_r, value_r, st_r = pol.step(obs[4], state, reset)
        mean_f, value_f, st_f = pol.step(obs[4], pol.initial_state(3), torch.zeros(3, dtype=torch.bool))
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
        torch.testing.assert_close(seq_mean, torch.stack(means).reshape(15, 2), atol=1e-6, rtol=1e-5)


def test_target_kl_stops_the_epochs_early() -> None:
    cfg = small_config(target_kl=1e-9, n_epochs=5, learning_rate=1e-2)
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=0), cfg).train(256)
    assert tr.update_history[0].epochs_done < cfg.n_epochs


# ---------------------------------------------------------------------------------- memory
def memory_config(seed: int) -> PPOLSTMConfig:
    return PPOLSTMConfig(num_envs=16, n_steps=256, batch_size=64, n_epochs=4, learning_rate=3e-3,
                         lstm_hidden_size=32, net_arch_pi=[32], net_arch_vf=[32], gamma=0.99,
                         log_std_init=-1.0, ent_coef=0.0, total_timesteps=6144, seed=seed)


def eval_memory(agent: PPOLSTMAgent, wipe_memory: bool) -> float:
    env = CueMemoryEnv(64, delay=3, seed=123)
    obs = env.reset()
    state, start, wins = None, np.ones(64, bool), []
    for _ in range(20):
        action, state = agent.predict(obs, state, np.ones(64, bool) if wipe_memory else start)
        obs, _, term, trunc, info = env.step(action)
        start = term | trunc
        wins += list(info["success"][term])
    return float(np.mean(wins))


def test_memory_task_needs_the_lstm() -> None:
    cfg = memory_config(seed=0)
    tr = PPOLSTMTrainer(CueMemoryEnv(16, delay=3, seed=0), cfg).train()
    assert np.mean([e.success for e in tr.episodes[-200:]]) > 0.95
    assert eval_memory(tr.agent, wipe_memory=False) > 0.95
    # the same network with its memory wiped at every step is at chance
    assert eval_memory(tr.agent, wipe_memory=True) < 0.7

    # a memoryless policy (zero state at every step, 1-step sequences: a feed-forward net)
    # trained the same way stays at chance: the cue is gone when the answer is due
    ff = PPOLSTMTrainer(CueMemoryEnv(16, delay=3, seed=0), cfg.replace(bptt_len=1))
    base_step_from = ff.policy.step_from

    def memoryless_step_from(obs: torch.Tensor, state: RecurrentState) -> Any:
        zero = ff.policy.initial_state(obs.shape[0])
        mean, value, _ = base_step_from(obs, zero)
        return mean, value, zero

    ff.policy.step_from = memoryless_step_from  # type: ignore[method-assign]
    ff.train()
    assert np.mean([e.success for e in ff.episodes[-200:]]) < 0.7


# ----------------------------------------------------------------------------- determinism
def test_same_seed_same_learning_curve() -> None:
    runs = []
    for _ in range(2):
        tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=5), small_config())
        tr.train()
        runs.append(tr)
    a, b = runs
    assert len(a.episodes) > 10
    assert a.episodes == b.episodes
    assert [s.policy_loss for s in a.update_history] == [s.policy_loss for s in b.update_history]
    for k, v in params_of(a).items():
        assert torch.equal(v, params_of(b)[k]), k
    c = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=5), small_config(seed=4)).train()
    assert not torch.equal(params_of(c)["log_std"], params_of(a)["log_std"]) or c.episodes != a.episodes


# ------------------------------------------------------------------------------ checkpoints
def test_checkpoint_resume_equals_uninterrupted_run(tmp_path: Path) -> None:
    cfg = small_config(total_timesteps=256 * 4)
    straight = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg).train()

    first = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg).train(total_timesteps=256 * 2)
    path = first.save_checkpoint(tmp_path / "ck.pt")
    del first
    torch.manual_seed(999)  # resume must not depend on the global RNG state before it
    np.random.seed(999)  # noqa: NPY002
    resumed = PPOLSTMTrainer.resume(path, PointNavEnv(8, max_steps=20, seed=12345))
    assert resumed.num_updates == 2 and resumed.num_timesteps == 512
    resumed.train()
    assert resumed.num_updates == 4
    for k, v in params_of(straight).items():
        assert torch.equal(v, params_of(resumed)[k]), k
    assert straight.episodes == resumed.episodes
    assert [s.value_loss for s in straight.update_history] == [s.value_loss for s in resumed.update_history]
    np.testing.assert_array_equal(straight.obs_rms.mean, resumed.obs_rms.mean)  # type: ignore[union-attr]
    # the file loads with weights_only (no arbitrary unpickling)
    torch.load(path, weights_only=True)


def test_sigint_writes_checkpoint_and_resume_matches(tmp_path: Path) -> None:
    cfg = small_config(total_timesteps=256 * 4, checkpoint_dir=str(tmp_path), checkpoint_every=0)
    straight = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg.replace(checkpoint_dir=None)).train()

    def interrupt(stats: Any) -> None:
        if stats.update == 2:
            os.kill(os.getpid(), signal.SIGINT)

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers can only be installed from the main thread")
    before = signal.getsignal(signal.SIGINT)
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg, on_update=interrupt)
    with pytest.raises(KeyboardInterrupt):
        tr.train()
    assert tr.num_updates == 2
    ck = tmp_path / "checkpoint.pt"
    assert ck.exists() and not list(tmp_path.glob("*.tmp"))
    assert signal.getsignal(signal.SIGINT) is before  # handlers restored
    resumed = PPOLSTMTrainer.resume(ck, PointNavEnv(8, max_steps=20, seed=0))
    resumed.train()
    for k, v in params_of(straight).items():
        assert torch.equal(v, params_of(resumed)[k]), k


def test_periodic_checkpoints(tmp_path: Path) -> None:
    cfg = small_config(total_timesteps=256 * 3, checkpoint_dir=str(tmp_path), checkpoint_every=2)
    PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg).train()
    ck = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert ck["num_updates"] == 2


# ----------------------------------------------------------------------------------- config
def test_config_yaml_round_trip_and_defaults(tmp_path: Path) -> None:
    shipped = PPOLSTMConfig.from_yaml(REPO / "configs" / "ppo_lstm.yaml")
    assert shipped == PPOLSTMConfig()
    d = PPOLSTMConfig()
    assert (d.lstm_hidden_size, d.n_lstm_layers, d.net_arch_pi, d.net_arch_vf, d.activation) == (
        64, 1, [64, 64], [64, 64], "relu")
    assert (d.log_std_init, d.ortho_init, d.gamma, d.gae_lambda, d.clip_range) == (-2.0, False, 0.995, 0.95, 0.2)
    assert (d.learning_rate, d.ent_coef, d.vf_coef, d.max_grad_norm) == (1.0881e-4, 3.65e-6, 0.462, 0.8)
    assert (d.n_epochs, d.n_steps, d.batch_size, d.total_timesteps) == (20, 2048, 512, 1_000_000)
    assert (d.shared_lstm, d.enable_critic_lstm, d.normalize_obs, d.clip_obs) == (False, True, True, 10.0)
    cfg = d.replace(seed=11, bptt_len=None, net_arch_pi=[32, 16], clip_range_vf=0.5)
    p = tmp_path / "c.yaml"
    cfg.to_yaml(p)
    assert PPOLSTMConfig.from_yaml(p) == cfg


def test_config_rejects_unknown_and_misplaced_keys(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("ppo:\n  gamma: 0.99\n  gamm: 0.9\n")
    with pytest.raises(ValueError, match="unknown key 'gamm' in section 'ppo'"):
        PPOLSTMConfig.from_yaml(p)
    p.write_text("policy:\n  gamma: 0.99\n")
    with pytest.raises(ValueError, match="'gamma' belongs in section 'ppo'"):
        PPOLSTMConfig.from_yaml(p)
    p.write_text("training:\n  gamma: 0.99\n")
    with pytest.raises(ValueError, match="unknown section 'training'"):
        PPOLSTMConfig.from_yaml(p)
    with pytest.raises(ValueError, match="unknown PPOLSTMConfig key"):
        PPOLSTMConfig.from_dict({"lr": 1e-3})
    with pytest.raises(ValueError, match="must be an integer"):
        PPOLSTMConfig.from_dict({"n_epochs": "many"})
    with pytest.raises(ValueError, match="multiple of num_envs"):
        PPOLSTMConfig(num_envs=3)
    # YAML 1.1 reads 1e-4 (no dot) as a string: accepted for float fields
    p.write_text("ppo:\n  learning_rate: 1e-4\n")
    assert PPOLSTMConfig.from_yaml(p).learning_rate == 1e-4


# ------------------------------------------------------------------------- model + predict
def test_model_file_and_predict_with_carried_state(tmp_path: Path) -> None:
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=2), small_config(total_timesteps=256)).train()
    path = tr.save_model(tmp_path / "m.safetensors")
    agent = PPOLSTMAgent.load(path)
    assert PPOLSTMAgent.read_metadata(path)["num_timesteps"] == "256"
    rng = np.random.default_rng(0)
    obs_seq = rng.standard_normal((6, 6)).astype(np.float32)
    state_a = state_b = None
    for t, obs in enumerate(obs_seq):
        start = np.array([t == 0])
        a, state_a = agent.predict(obs, state_a, start, deterministic=True)
        b, state_b = tr.predict(obs, state_b, start, deterministic=True)
        assert a.shape == (2,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        np.testing.assert_array_equal(a, b)
    assert state_a[0].shape == (1, 1, 16)
    # batched call == per-vehicle calls; the carried state matters
    batch, _ = agent.predict(obs_seq[:2], None, None)
    np.testing.assert_allclose(batch[0], agent.predict(obs_seq[0])[0], atol=1e-6)  # GEMM rounding
    # the carried state matters: the Gaussian mean differs from a fresh state's (actions may clip)
    with torch.no_grad():
        x = torch.from_numpy(agent.normalize_obs(obs_seq[-1:]))
        st = (torch.from_numpy(state_a[0]), torch.from_numpy(state_a[1]))
        zero = agent.policy.initial_state(1).pi
        carried, _ = agent.policy.actor_step(x, st, torch.zeros(1, dtype=torch.bool))
        fresh, _ = agent.policy.actor_step(x, zero, torch.zeros(1, dtype=torch.bool))
    assert not torch.allclose(carried, fresh)


def test_linear_learning_rate_schedule_sets_each_update_and_resumes(tmp_path: Path) -> None:
    cfg = small_config(learning_rate=1e-3, learning_rate_final=1e-4, total_timesteps=256 * 4)
    seen: list[float] = []
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg)
    tr.on_update = lambda stats: seen.append(tr.optimizer.param_groups[0]["lr"])
    tr.train()
    # the rate used by update k is set after its rollout: 256 k samples of 1024 collected
    assert seen == pytest.approx([1e-3 + (256 * k / 1024) * (1e-4 - 1e-3) for k in (1, 2, 3, 4)])
    constant = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), small_config(learning_rate=1e-3))
    assert constant.learning_rate() == 1e-3
    straight = params_of(tr)
    first = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg.replace(checkpoint_dir=str(tmp_path)))
    first.train(total_timesteps=512)
    resumed = PPOLSTMTrainer.resume(first.save_checkpoint(), PointNavEnv(8, max_steps=20, seed=7)).train()
    for k, v in params_of(resumed).items():
        assert torch.equal(v, straight[k]), k  # the schedule depends only on the samples so far


def test_load_actor_starts_from_a_model_and_warmup_trains_only_the_critic(tmp_path: Path) -> None:
    """``load_actor`` copies a trained network and its observation statistics; during
    ``actor_warmup_updates`` the actor (LSTM, MLP, log std) stays exactly as loaded while the critic learns,
    and afterwards the actor learns too."""
    source = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=2), small_config(total_timesteps=256, seed=5)).train()
    agent = PPOLSTMAgent.load(source.save_model(tmp_path / "m.safetensors"))
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=4), small_config(actor_warmup_updates=2))
    tr.load_actor(agent)
    loaded = params_of(tr)
    for key, value in agent.policy.state_dict().items():
        torch.testing.assert_close(loaded[key], value, rtol=0, atol=0)
    np.testing.assert_array_equal(tr.obs_rms.mean, agent.obs_rms.mean)
    actor = [k for k in loaded if k.startswith(("lstm_actor.", "policy_net.", "action_net.", "log_std"))]
    critic = [k for k in loaded if k not in actor]
    tr.train(512)  # the two warm-up updates
    after = params_of(tr)
    assert all(torch.equal(after[k], loaded[k]) for k in actor)
    assert not all(torch.equal(after[k], loaded[k]) for k in critic)
    tr.train(768)  # a third update: PPO proper
    assert not all(torch.equal(params_of(tr)[k], loaded[k]) for k in actor)


def test_load_actor_refuses_a_different_network(tmp_path: Path) -> None:
    source = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=2), small_config(total_timesteps=256)).train()
    agent = PPOLSTMAgent.load(source.save_model(tmp_path / "m.safetensors"))
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=4), small_config(lstm_hidden_size=8))
    with pytest.raises(ValueError, match="network differs"):
        tr.load_actor(agent)
