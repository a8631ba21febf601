"""The PPO-LSTM trainer on toy envs (geomagnav.agents.ppo_lstm.trainer): it learns with memory, is
deterministic, resumes exactly, saves its model, schedules its rate, starts from a model."""

from __future__ import annotations

import os
import re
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
    RecurrentState,
)
from geomagnav.agents.ppo_lstm.checkpoint import write_checkpoint
from geomagnav.agents.ppo_lstm.toy_envs import CueMemoryEnv, PointNavEnv, policy_params, toy_config

torch.set_num_threads(1)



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
@pytest.mark.parametrize("kernel", ["numba", "onednn"])
def test_same_seed_same_learning_curve(kernel: str) -> None:
    runs = []
    for _ in range(2):
        tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=5), toy_config(lstm_kernel=kernel))
        tr.train()
        runs.append(tr)
    a, b = runs
    assert len(a.episodes) > 10
    assert a.episodes == b.episodes
    assert [s.policy_loss for s in a.update_history] == [s.policy_loss for s in b.update_history]
    for k, v in policy_params(a.policy).items():
        assert torch.equal(v, policy_params(b.policy)[k]), k
    c = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=5), toy_config(seed=4)).train()
    assert not torch.equal(c.policy.log_std, a.policy.log_std) or c.episodes != a.episodes


# ------------------------------------------------------------------------------ checkpoints
@pytest.mark.parametrize("kernel", ["numba", "onednn"])
def test_checkpoint_resume_equals_uninterrupted_run(tmp_path: Path, kernel: str) -> None:
    cfg = toy_config(total_timesteps=256 * 4, lstm_kernel=kernel)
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
    for k, v in policy_params(straight.policy).items():
        assert torch.equal(v, policy_params(resumed.policy)[k]), k
    assert straight.episodes == resumed.episodes
    assert [s.value_loss for s in straight.update_history] == [s.value_loss for s in resumed.update_history]
    np.testing.assert_array_equal(straight.obs_rms.mean, resumed.obs_rms.mean)  # type: ignore[union-attr]
    # the file loads with weights_only (no arbitrary unpickling)
    torch.load(path, weights_only=True)


@pytest.mark.parametrize("key", ["lstm_kernel", "checkpoint_every_s"])
def test_a_checkpoint_whose_config_lacks_a_setting_is_refused_in_one_line(tmp_path: Path, key: str) -> None:
    """Written by an older geomagnav, before the setting existed: resumed on today's default it would go on
    otherwise than it ran (``lstm_kernel``: such a run was on nn.LSTM's update)."""
    state = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), toy_config()).train(total_timesteps=256) \
        .checkpoint_state()
    del state["config"][key]
    path = write_checkpoint(state, tmp_path / "old.pt")
    with pytest.raises(ValueError, match=f"^checkpoint {re.escape(str(path))} was written by an older geomagnav "
                                         f"\\(its config has no '{key}'\\); start a new run$"):
        PPOLSTMTrainer.resume(path, PointNavEnv(8, max_steps=20, seed=0))


def test_sigint_writes_checkpoint_and_resume_matches(tmp_path: Path) -> None:
    cfg = toy_config(total_timesteps=256 * 4, checkpoint_dir=str(tmp_path), checkpoint_every=0)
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
    for k, v in policy_params(straight.policy).items():
        assert torch.equal(v, policy_params(resumed.policy)[k]), k


def test_periodic_checkpoints(tmp_path: Path) -> None:
    cfg = toy_config(total_timesteps=256 * 3, checkpoint_dir=str(tmp_path), checkpoint_every=2)
    PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg).train()
    ck = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert ck["num_updates"] == 2


# ------------------------------------------------------------------------- model + predict
def test_model_file_and_predict_with_carried_state(tmp_path: Path) -> None:
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=2), toy_config(total_timesteps=256)).train()
    (tmp_path / "m.safetensors.tmp").mkdir()  # another writer's temporary file: each write has its own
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
        # the same weights at other addresses (the trainer's are views into one flat buffer) may take another
        # BLAS kernel: ~10 float32 units of an action in [-1, 1]; a wrong weight or state moves it by far more
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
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
    cfg = toy_config(learning_rate=1e-3, learning_rate_final=1e-4, total_timesteps=256 * 4)
    seen: list[float] = []
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg)
    tr.on_update = lambda stats: seen.append(tr.optimizer.param_groups[0]["lr"])
    tr.train()
    # the rate used by update k is set after its rollout: 256 k samples of 1024 collected
    # approx's default relative 1e-6: float64 rounding of the line; neighbouring updates' rates differ by >20 %
    assert seen == pytest.approx([1e-3 + (256 * k / 1024) * (1e-4 - 1e-3) for k in (1, 2, 3, 4)])
    constant = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), toy_config(learning_rate=1e-3))
    assert constant.learning_rate() == 1e-3
    straight = policy_params(tr.policy)
    first = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), cfg.replace(checkpoint_dir=str(tmp_path)))
    first.train(total_timesteps=512)
    resumed = PPOLSTMTrainer.resume(first.save_checkpoint(), PointNavEnv(8, max_steps=20, seed=7)).train()
    for k, v in policy_params(resumed.policy).items():
        assert torch.equal(v, straight[k]), k  # the schedule depends only on the samples so far


def test_load_actor_starts_from_a_model_and_warmup_trains_only_the_critic(tmp_path: Path) -> None:
    """``load_actor`` copies a trained network and its observation statistics; during
    ``actor_warmup_updates`` the actor (LSTM, MLP, log std) stays exactly as loaded while the critic learns,
    and afterwards the actor learns too."""
    source = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=2), toy_config(total_timesteps=256, seed=5)).train()
    agent = PPOLSTMAgent.load(source.save_model(tmp_path / "m.safetensors"))
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=4), toy_config(actor_warmup_updates=2))
    tr.load_actor(agent)
    loaded = policy_params(tr.policy)
    for key, value in agent.policy.state_dict().items():
        torch.testing.assert_close(loaded[key], value, rtol=0, atol=0)
    np.testing.assert_array_equal(tr.obs_rms.mean, agent.obs_rms.mean)
    actor = [k for k in loaded if k.startswith(("lstm_actor.", "policy_net.", "action_net.", "log_std"))]
    critic = [k for k in loaded if k not in actor]
    tr.train(512)  # the two warm-up updates
    after = policy_params(tr.policy)
    assert all(torch.equal(after[k], loaded[k]) for k in actor)
    assert not all(torch.equal(after[k], loaded[k]) for k in critic)
    tr.train(768)  # a third update: PPO proper
    assert not all(torch.equal(policy_params(tr.policy)[k], loaded[k]) for k in actor)


def test_load_actor_refuses_a_different_network(tmp_path: Path) -> None:
    source = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=2), toy_config(total_timesteps=256)).train()
    agent = PPOLSTMAgent.load(source.save_model(tmp_path / "m.safetensors"))
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=4), toy_config(lstm_hidden_size=8))
    with pytest.raises(ValueError, match="network differs"):
        tr.load_actor(agent)
