"""Recurrent PPO (PPO-LSTM) trainer on a :class:`~geomagnav.envs.protocol.BatchedEnv`.

Algorithm as sb3-contrib's ``RecurrentPPO`` + SB3 ``VecNormalize`` (obs only): Gaussian actions
sampled unclipped (the env gets them clipped to [-1, 1], log-probs use the unclipped sample),
GAE(lambda) with truncated episodes bootstrapped by adding ``gamma * V(final_obs)`` (critic state
from before the reset) to the last reward, clipped surrogate + value MSE + entropy, global
gradient clipping, Adam with eps 1e-5, per-minibatch advantage normalization.

Where it differs from sb3-contrib, for speed (results are the same up to float rounding where
noted):

- The update never loops over time steps in Python. Each env's rollout is cut into sequences at
  episode starts (and every ``bptt_len`` steps); an episode start can then only be a sequence's
  first step, so its state is just the stored one (zero there), and a whole minibatch of padded
  sequences goes through each LSTM in one ``nn.LSTM`` call (oneDNN's fused RNN kernel on CPU).
- Minibatches are drawn by shuffling sequences, concatenating them and cutting every
  ``batch_size`` samples, so each holds exactly ``batch_size`` samples; a sequence cut there
  continues in another minibatch from the LSTM state stored at that step during the rollout
  (sb3-contrib does the same at its minibatch cuts).
- Rollouts run under ``torch.inference_mode``; the LSTM states at every step are stored so any
  step can start a sequence. Log-probs of the first update epoch equal the rollout's.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import random
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from geomagnav.envs.protocol import BatchedEnv

from .agent import PPOLSTMAgent
from .config import PPOLSTMConfig
from .normalize import RunningMeanStd
from .policy import RecurrentActorCritic, RecurrentState

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "geomagnav.ppo_lstm.checkpoint/1"
CHECKPOINT_NAME = "checkpoint.pt"


# ================================================================================ helpers
def seed_everything(seed: int) -> None:
    """Seed python's ``random``, NumPy's global RNG and torch's global RNG with ``seed``."""
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 -- the legacy global RNG is what we must seed
    torch.manual_seed(seed)


def compute_gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, last_values: np.ndarray,
                gamma: float, gae_lambda: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(lambda) advantages and returns, SB3's recursion.

    Args:
        rewards: (T, N) rewards; truncated steps already include ``gamma * V(final_obs)``.
        values: (T, N) critic values of the observations the actions were taken at.
        dones: (T, N) true where the episode ended (terminated or truncated) after step t.
        last_values: (N,) values of the observations after the last step.
        gamma, gae_lambda: discount and trace decay.

    Returns:
        ``(advantages, returns)``, each (T, N) float32, ``returns = advantages + values``.
    """
    rewards = np.asarray(rewards, np.float32)
    values = np.asarray(values, np.float32)
    not_done = 1.0 - np.asarray(dones, np.float32)
    n_steps = rewards.shape[0]
    adv = np.zeros_like(rewards)
    last = np.zeros_like(rewards[0])
    next_values = np.asarray(last_values, np.float32)
    for t in range(n_steps - 1, -1, -1):
        delta = rewards[t] + gamma * next_values * not_done[t] - values[t]
        last = delta + (gamma * gae_lambda) * not_done[t] * last
        adv[t] = last
        next_values = values[t]
    return adv, adv + values


def build_sequences(episode_start: np.ndarray,
                    bptt_len: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cut each env's rollout at episode starts and every ``bptt_len`` steps.

    Args:
        episode_start: (T, N) bool, true where step t is an episode's first step.
        bptt_len: longest sequence; None = rollout length.

    Returns:
        ``(env, start, length)``, int64 arrays (K,), env-major then time order.
    """
    n_steps, n_envs = episode_start.shape
    max_len = n_steps if bptt_len is None else int(bptt_len)
    envs: list[np.ndarray] = []
    starts: list[np.ndarray] = []
    lengths: list[np.ndarray] = []
    for e in range(n_envs):
        cuts = np.flatnonzero(episode_start[:, e])
        bounds = np.unique(np.concatenate(([0], cuts, [n_steps])))
        seg_start, seg_len = bounds[:-1], np.diff(bounds)
        # split long segments into max_len pieces
        n_pieces = -(-seg_len // max_len)
        rep_start = np.repeat(seg_start, n_pieces)
        first = np.repeat(np.cumsum(n_pieces) - n_pieces, n_pieces)
        k = np.arange(rep_start.size) - first
        s = rep_start + k * max_len
        end = np.minimum(np.repeat(seg_start + seg_len, n_pieces), s + max_len)
        envs.append(np.full(s.size, e, np.int64))
        starts.append(s.astype(np.int64))
        lengths.append((end - s).astype(np.int64))
    return np.concatenate(envs), np.concatenate(starts), np.concatenate(lengths)


def _flatten_parameters(module: torch.nn.Module) -> tuple[torch.nn.Parameter, list[tuple[int, int]]]:
    """Move ``module``'s parameters and gradients into one flat Parameter / gradient each.

    Every parameter's ``.data`` and ``.grad`` become views of the flat tensors, so the module
    works as before while an optimizer over ``[flat]`` updates all of them at once (autograd
    accumulates into an existing ``.grad`` in place). Returns the flat Parameter and the
    ``(offset, numel)`` of each parameter in ``module.parameters()`` order.
    """
    params = list(module.parameters())
    flat = torch.nn.Parameter(torch.cat([p.detach().reshape(-1) for p in params]))
    flat.grad = torch.zeros_like(flat)
    views: list[tuple[int, int]] = []
    off = 0
    with torch.no_grad():
        for p in params:
            n = p.numel()
            p.data = flat.data[off:off + n].view_as(p)
            p.grad = flat.grad[off:off + n].view_as(p)
            views.append((off, n))
            off += n
    return flat, views


def _to_safe(obj: Any) -> Any:
    """Make ``obj`` loadable with ``torch.load(weights_only=True)``: NumPy -> tensors (marked)."""
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _to_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_safe(v) for v in obj)
    return obj


def _from_safe(obj: Any) -> Any:
    """Inverse of :func:`_to_safe`."""
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy().copy()
        return {k: _from_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_from_safe(v) for v in obj)
    return obj


def _rng_state() -> dict[str, Any]:
    np_state = np.random.get_state()  # noqa: NPY002 -- checkpoint the legacy global RNG
    py_version, py_internal, py_gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {"name": np_state[0], "keys": torch.from_numpy(np_state[1].astype(np.int64)),
                  "pos": int(np_state[2]), "has_gauss": int(np_state[3]),
                  "cached_gaussian": float(np_state[4])},
        "python": {"version": py_version, "internal": list(py_internal), "gauss_next": py_gauss},
    }


def _set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    s = state["numpy"]
    np.random.set_state((s["name"], s["keys"].numpy().astype(np.uint32), s["pos"],  # noqa: NPY002
                         s["has_gauss"], s["cached_gaussian"]))
    p = state["python"]
    random.setstate((p["version"], tuple(p["internal"]), p["gauss_next"]))


def atomic_torch_save(obj: Any, path: str | Path) -> Path:
    """``torch.save`` to a temp file in the same folder, fsync, then ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# ================================================================================ records
@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode, as reported by the env's ``info`` (the learning curve's points)."""

    timestep: int  # training samples collected when it ended (all envs together)
    env_index: int  # which of the N vehicles
    success: bool  # info["success"]
    episode_return: float  # info["episode_return"] (undiscounted, env's reward units)
    episode_length: int  # info["episode_length"] (steps)


@dataclass(frozen=True)
class UpdateStats:
    """Diagnostics of one PPO update (means over its minibatches)."""

    update: int  # 1-based update counter
    timesteps: int  # samples collected so far
    policy_loss: float
    value_loss: float
    entropy_loss: float  # -entropy (SB3's sign)
    approx_kl: float
    clip_fraction: float
    explained_variance: float
    std: float  # mean action std, exp(log_std)
    epochs_done: int  # < n_epochs only when target_kl stopped the update early
    rollout_s: float  # wall time of the rollout (s)
    update_s: float  # wall time of the gradient update (s)
    fps: float  # samples per second over rollout + update


def _episodes_to_columns(episodes: list[EpisodeRecord]) -> dict[str, torch.Tensor]:
    """The learning curve as five tensors (compact, weights_only-loadable)."""
    return {"timestep": torch.tensor([e.timestep for e in episodes], dtype=torch.int64),
            "env_index": torch.tensor([e.env_index for e in episodes], dtype=torch.int64),
            "success": torch.tensor([e.success for e in episodes], dtype=torch.bool),
            "episode_return": torch.tensor([e.episode_return for e in episodes], dtype=torch.float64),
            "episode_length": torch.tensor([e.episode_length for e in episodes], dtype=torch.int64)}


def _episodes_from_columns(cols: dict[str, torch.Tensor]) -> list[EpisodeRecord]:
    lists = {k: v.tolist() for k, v in cols.items()}
    return [EpisodeRecord(*row) for row in zip(lists["timestep"], lists["env_index"], lists["success"],
                                                lists["episode_return"], lists["episode_length"], strict=True)]


EpisodeCallback = Callable[[EpisodeRecord], None]
UpdateCallback = Callable[[UpdateStats], bool | None]


class _Rollout:
    """Preallocated rollout storage, time-major (T, N, ...)."""

    def __init__(self, n_steps: int, n_envs: int, obs_dim: int, act_dim: int, n_layers: int, hidden: int,
                 critic_lstm: bool) -> None:
        t, n = n_steps, n_envs
        self.obs = torch.zeros(t, n, obs_dim)
        self.actions = torch.zeros(t, n, act_dim)
        self.log_probs = torch.zeros(t, n)
        self.values = torch.zeros(t, n)
        self.rewards = np.zeros((t, n), np.float32)
        self.dones = np.zeros((t, n), bool)
        self.episode_start = np.zeros((t, n), bool)
        # states fed into the LSTM at step t (after the reset): (T, N, n_layers, hidden)
        shape = (t, n, n_layers, hidden)
        self.h_pi, self.c_pi = torch.zeros(shape), torch.zeros(shape)
        self.h_vf = torch.zeros(shape) if critic_lstm else None
        self.c_vf = torch.zeros(shape) if critic_lstm else None


# ================================================================================ trainer
class PPOLSTMTrainer:
    """Train a :class:`RecurrentActorCritic` with PPO on ``env``.

    Args:
        env: a BatchedEnv; ``env.num_envs`` must equal ``config.num_envs``. If it has
            ``get_state()``/``set_state(state)``, checkpoints include its state so that resuming
            reproduces an uninterrupted run exactly.
        config: hyperparameters.
        on_episode: called with every finished episode.
        on_update: called after every update; returning ``False`` stops training.

    Side effects: ``torch.set_num_threads(config.num_threads)`` and ``seed_everything(config.seed)``.
    """

    def __init__(self, env: BatchedEnv, config: PPOLSTMConfig, *, on_episode: EpisodeCallback | None = None,
                 on_update: UpdateCallback | None = None) -> None:
        config.validate()
        if int(env.num_envs) != config.num_envs:
            raise ValueError(f"env.num_envs={env.num_envs} but config.num_envs={config.num_envs}")
        self.env = env
        self.config = config
        self.on_episode = on_episode
        self.on_update = on_update
        torch.set_num_threads(config.num_threads)
        seed_everything(config.seed)

        self.obs_dim = int(env.obs_dim)
        self.act_dim = int(env.act_dim)
        self.policy = RecurrentActorCritic(self.obs_dim, self.act_dim, config)
        # All parameters (and their gradients) live in one flat tensor, so Adam, the gradient norm
        # and zeroing are one kernel each instead of one per parameter tensor (21 here): Adam's
        # default per-tensor loop cost 590 us per step, fused Adam on one tensor ~60 us.
        self._flat_param, self._param_views = _flatten_parameters(self.policy)
        self.optimizer = torch.optim.Adam([self._flat_param], lr=config.learning_rate, eps=config.adam_eps,
                                          fused=True)
        self.obs_rms = RunningMeanStd((self.obs_dim,)) if config.normalize_obs else None

        self.num_timesteps = 0
        self.num_updates = 0
        self.num_episodes = 0
        self.episodes: list[EpisodeRecord] = []  # learning curve
        self.update_history: list[UpdateStats] = []
        self.timings = {"rollout_s": 0.0, "update_s": 0.0}
        self.interrupted: int | None = None  # signal number that stopped the last train()

        n = config.num_envs
        self._buf = _Rollout(config.rollout_steps, n, self.obs_dim, self.act_dim, config.n_lstm_layers,
                             config.lstm_hidden_size, self.policy.has_critic_lstm)
        self._obs: torch.Tensor | None = None  # (N, obs_dim) normalized, next to act on
        self._episode_start = np.ones(n, bool)
        self._state = self.policy.initial_state(n)
        self._stop_signal: int | None = None
        self._advantages = torch.zeros(config.rollout_steps, n)  # (T, N), set by each rollout
        self._returns = torch.zeros(config.rollout_steps, n)

    # ---------------------------------------------------------------------------- public
    @property
    def agent(self) -> PPOLSTMAgent:
        """An evaluator sharing this trainer's network and normalizer (SB3 ``predict``)."""
        return PPOLSTMAgent(self.policy, self.obs_rms, self.config)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """See :meth:`PPOLSTMAgent.predict`."""
        return self.agent.predict(observation, state, episode_start, deterministic)

    def load_actor(self, agent: PPOLSTMAgent) -> None:
        """Start from ``agent``'s network and observation statistics (same architecture and inputs):
        fine-tuning a trained actor, e.g. a DAgger student whose critic was never trained (see
        ``actor_warmup_updates``). Call before :meth:`train`."""
        if agent.obs_dim != self.obs_dim or agent.act_dim != self.act_dim:
            raise ValueError(f"the initial model has {agent.obs_dim} inputs and {agent.act_dim} actions; "
                             f"this env {self.obs_dim} and {self.act_dim}")
        try:
            self.policy.load_state_dict(agent.policy.state_dict())  # copies into the flat parameter views
        except RuntimeError as exc:
            raise ValueError(f"the initial model's network differs from this config's: {exc}") from None
        if self.obs_rms is not None and agent.obs_rms is not None:
            self.obs_rms.load_state_dict(agent.obs_rms.state_dict())

    def save_model(self, path: str | Path, extra_metadata: dict[str, str] | None = None) -> Path:
        """Write the final model (safetensors, no pickle); load it with ``PPOLSTMAgent.load``."""
        meta = {"num_timesteps": str(self.num_timesteps), "seed": str(self.config.seed),
                "train_wall_s": f"{self.timings['rollout_s'] + self.timings['update_s']:.1f}"}
        meta.update(extra_metadata or {})
        return self.agent.save(path, meta)

    def train(self, total_timesteps: int | None = None) -> PPOLSTMTrainer:
        """Collect and update until ``num_timesteps >= total_timesteps`` (default: the config's).

        The target counts samples since the start of training (a resumed trainer continues to
        it). On SIGINT/SIGTERM the current update finishes, a checkpoint is written (when
        ``config.checkpoint_dir`` is set), and ``KeyboardInterrupt`` (SIGINT) or
        ``SystemExit(128 + signum)`` (SIGTERM) is raised.
        """
        target = self.config.total_timesteps if total_timesteps is None else int(total_timesteps)
        self.interrupted = None
        self._stop_signal = None
        old_handlers = self._install_signal_handlers()
        try:
            if self._obs is None:
                self._start_env(self.config.seed)
            while self.num_timesteps < target:
                stats = self._iteration()
                self.update_history.append(stats)
                stop = False
                if self.on_update is not None and self.on_update(stats) is False:
                    stop = True
                every = self.config.checkpoint_every
                if self.config.checkpoint_dir and every and self.num_updates % every == 0:
                    self.save_checkpoint()
                if self._stop_signal is not None:
                    self.interrupted = self._stop_signal
                    if self.config.checkpoint_dir:
                        path = self.save_checkpoint()
                        log.warning("signal %d: checkpoint written to %s", self._stop_signal, path)
                    break
                if stop:
                    break
        finally:
            self._restore_signal_handlers(old_handlers)
        if self.interrupted is not None:
            if self.interrupted == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(128 + int(self.interrupted))
        return self

    # ---------------------------------------------------------------------------- env
    def _normalize(self, obs: np.ndarray, update: bool) -> np.ndarray:
        if self.obs_rms is None:
            return np.asarray(obs, np.float32)
        if update:
            self.obs_rms.update(obs)
        return self.obs_rms.normalize(obs, self.config.clip_obs, self.config.norm_epsilon)

    def _start_env(self, seed: int | None) -> None:
        obs = self.env.reset(seed=seed)
        self._obs = torch.from_numpy(self._normalize(obs, update=True))
        self._episode_start = np.ones(self.config.num_envs, bool)
        self._state = self.policy.initial_state(self.config.num_envs)

    # ---------------------------------------------------------------------------- rollout
    def _collect_rollout(self) -> None:
        cfg, buf, policy, env = self.config, self._buf, self.policy, self.env
        gamma = cfg.gamma
        assert self._obs is not None
        obs_t = self._obs
        ep_start = self._episode_start
        state = self._state
        with torch.inference_mode():
            std = torch.exp(policy.log_std)
            # log N(a; mu, std) with a = mu + std * eps is this constant minus |eps|^2 / 2
            logp_const = -(policy.log_std.sum() + policy.act_dim * 0.5 * np.log(2.0 * np.pi))
            for t in range(cfg.rollout_steps):
                if ep_start.any():
                    state = policy.reset_state(state, torch.from_numpy(ep_start))
                buf.h_pi[t] = state.pi[0].transpose(0, 1)
                buf.c_pi[t] = state.pi[1].transpose(0, 1)
                if state.vf is not None:
                    assert buf.h_vf is not None and buf.c_vf is not None
                    buf.h_vf[t] = state.vf[0].transpose(0, 1)
                    buf.c_vf[t] = state.vf[1].transpose(0, 1)
                mean, value, state = policy.step_from(obs_t, state)
                noise = torch.randn(mean.shape)
                action = mean + std * noise
                buf.obs[t] = obs_t
                buf.actions[t] = action
                buf.log_probs[t] = logp_const - 0.5 * noise.square().sum(-1)
                buf.values[t] = value
                buf.episode_start[t] = ep_start

                next_obs, reward, terminated, truncated, info = env.step(np.clip(action.numpy(), -1.0, 1.0))
                terminated = np.asarray(terminated, bool)
                truncated = np.asarray(truncated, bool)
                done = terminated | truncated
                reward = np.array(reward, np.float32)
                obs_np = self._normalize(next_obs, update=True)
                if done.any():
                    boot = np.flatnonzero(truncated & ~terminated)
                    if boot.size:
                        # SB3: r += gamma * V(final_obs), critic state from before the reset
                        final_obs = np.asarray(info["final_obs"])[boot]
                        fo = torch.from_numpy(self._normalize(final_obs, update=False))
                        idx = torch.from_numpy(boot)
                        sub = RecurrentState(
                            (state.pi[0][:, idx], state.pi[1][:, idx]),
                            None if state.vf is None else (state.vf[0][:, idx], state.vf[1][:, idx]))
                        reward[boot] += gamma * policy.value_from(fo, sub).numpy()
                    self._record_episodes(done, info, (t + 1) * cfg.num_envs)
                buf.rewards[t] = reward
                buf.dones[t] = done
                obs_t = torch.from_numpy(obs_np)
                ep_start = done
            last_state = policy.reset_state(state, torch.from_numpy(ep_start))
            last_values = policy.value_from(obs_t, last_state).numpy()
        self._obs, self._episode_start, self._state = obs_t, ep_start, state
        self.num_timesteps += cfg.n_steps
        adv, ret = compute_gae(buf.rewards, buf.values.numpy(), buf.dones, last_values, gamma, cfg.gae_lambda)
        self._advantages = torch.from_numpy(adv)
        self._returns = torch.from_numpy(ret)

    def _record_episodes(self, done: np.ndarray, info: dict[str, Any], steps_in_rollout: int) -> None:
        success = np.asarray(info.get("success", np.zeros_like(done)), bool)
        ret = np.asarray(info.get("episode_return", np.zeros(done.shape)), np.float64)
        length = np.asarray(info.get("episode_length", np.zeros(done.shape)), np.int64)
        ts = self.num_timesteps + steps_in_rollout
        for k in np.flatnonzero(done):
            rec = EpisodeRecord(ts, int(k), bool(success[k]), float(ret[k]), int(length[k]))
            self.episodes.append(rec)
            self.num_episodes += 1
            if self.on_episode is not None:
                self.on_episode(rec)

    # ---------------------------------------------------------------------------- update
    def _minibatches(self, seq_env: np.ndarray, seq_start: np.ndarray,
                     seq_len: np.ndarray) -> list[tuple[torch.Tensor, ...]]:
        """One epoch's minibatches: ``(flat_idx (L, S), valid (L, S), start_flat (S,), valid_flat (M,))``.

        ``flat`` indexes the (T*N) time-major flattened rollout: ``t * N + env``.
        """
        n_envs, total, bs = self.config.num_envs, self.config.n_steps, self.config.batch_size
        perm = torch.randperm(seq_len.size).numpy()
        lens = seq_len[perm]
        cum_end = np.cumsum(lens)
        cum_start = cum_end - lens
        out = []
        for lo in range(0, total, bs):
            hi = min(lo + bs, total)
            i0 = int(np.searchsorted(cum_end, lo, side="right"))
            i1 = int(np.searchsorted(cum_start, hi, side="left"))
            sel = perm[i0:i1]
            off = np.maximum(lo - cum_start[i0:i1], 0)
            end = np.minimum(hi, cum_end[i0:i1]) - cum_start[i0:i1]
            p_len = end - off
            p_t0 = seq_start[sel] + off
            p_env = seq_env[sel]
            steps = np.arange(int(p_len.max()))[:, None]
            valid = steps < p_len[None, :]
            tt = np.where(valid, p_t0[None, :] + steps, p_t0[None, :])
            flat = tt * n_envs + p_env[None, :]
            out.append((torch.from_numpy(flat), torch.from_numpy(valid),
                        torch.from_numpy(p_t0 * n_envs + p_env), torch.from_numpy(flat[valid])))
        return out

    def _check_flat_views(self) -> torch.Tensor:
        """The flat gradient, after checking that every parameter and its ``.grad`` still view
        the flat tensors (someone calling ``policy.zero_grad()`` would silently detach them)."""
        flat_grad = self._flat_param.grad
        assert flat_grad is not None
        for p, (off, n) in zip(self.policy.parameters(), self._param_views, strict=True):
            if p.data_ptr() != self._flat_param[off:].data_ptr():
                raise RuntimeError("policy parameters were reallocated; build a new trainer")
            if p.grad is None or p.grad.data_ptr() != flat_grad[off:].data_ptr():
                p.grad = flat_grad[off:off + n].view_as(p)
        return flat_grad

    def _stored_states(self, flat0: torch.Tensor) -> RecurrentState:
        """Rollout LSTM states at flat positions ``flat0`` (S,), as (n_layers, S, hidden)."""
        buf, n_total = self._buf, self.config.n_steps
        nl, hs = self.config.n_lstm_layers, self.config.lstm_hidden_size

        def g(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(n_total, nl, hs)[flat0].transpose(0, 1).contiguous()

        vf = None
        if buf.h_vf is not None and buf.c_vf is not None:
            vf = (g(buf.h_vf), g(buf.c_vf))
        return RecurrentState((g(buf.h_pi), g(buf.c_pi)), vf)

    def _evaluate_minibatch(self, mb: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        """Gaussian means (M, act_dim) and values (M,) of a minibatch from :meth:`_minibatches`,
        in the order of its ``valid_flat`` indices."""
        flat, valid, flat0, _ = mb
        obs_f = self._buf.obs.reshape(self.config.n_steps, self.obs_dim)
        return self.policy.evaluate_sequences(obs_f[flat], self._stored_states(flat0), valid)

    def _update(self) -> tuple[dict[str, float], int]:
        cfg, buf, policy = self.config, self._buf, self.policy
        n_total = cfg.n_steps
        act_f = buf.actions.reshape(n_total, self.act_dim)
        logp_f = buf.log_probs.reshape(n_total)
        val_f = buf.values.reshape(n_total)
        adv_f = self._advantages.reshape(n_total)
        ret_f = self._returns.reshape(n_total)
        seq_env, seq_start, seq_len = build_sequences(buf.episode_start, cfg.bptt_len)
        flat_grad = self._check_flat_views()
        actor_weight = 0.0 if self.num_updates < cfg.actor_warmup_updates else 1.0
        sums = torch.zeros(5)  # policy, value, entropy loss, approx_kl, clip_fraction
        n_mb = 0
        epochs_done = 0
        for _epoch in range(cfg.n_epochs):
            stop = False
            for mb in self._minibatches(seq_env, seq_start, seq_len):
                vflat = mb[3]
                mean, values = self._evaluate_minibatch(mb)
                log_prob = policy.log_prob(mean, act_f[vflat])
                adv = adv_f[vflat]
                if cfg.normalize_advantage and adv.numel() > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                log_ratio = log_prob - logp_f[vflat]
                ratio = torch.exp(log_ratio)
                clipped = torch.clamp(ratio, 1.0 - cfg.clip_range, 1.0 + cfg.clip_range)
                pg_loss = -torch.min(adv * ratio, adv * clipped).mean()
                if cfg.clip_range_vf is not None:
                    old_v = val_f[vflat]
                    values = old_v + torch.clamp(values - old_v, -cfg.clip_range_vf, cfg.clip_range_vf)
                v_loss = (ret_f[vflat] - values).square().mean()
                ent_loss = -policy.entropy()  # state-independent: mean over steps is itself
                loss = actor_weight * (pg_loss + cfg.ent_coef * ent_loss) + cfg.vf_coef * v_loss
                with torch.no_grad():
                    approx_kl = ((ratio - 1.0) - log_ratio).mean()
                    clip_frac = ((ratio - 1.0).abs() > cfg.clip_range).float().mean()
                    sums += torch.stack([pg_loss.detach(), v_loss.detach(), ent_loss.detach(),
                                         approx_kl, clip_frac])
                n_mb += 1
                if cfg.target_kl is not None and float(approx_kl) > 1.5 * cfg.target_kl:
                    stop = True
                    break
                flat_grad.zero_()
                loss.backward()  # accumulates into flat_grad through the per-parameter views
                # = torch.nn.utils.clip_grad_norm_ over all parameters
                norm = torch.linalg.vector_norm(flat_grad)
                flat_grad.mul_(torch.clamp(cfg.max_grad_norm / (norm + 1e-6), max=1.0))
                self.optimizer.step()
            epochs_done += 1
            if stop:
                break
        means = (sums / max(n_mb, 1)).tolist()
        keys = ("policy_loss", "value_loss", "entropy_loss", "approx_kl", "clip_fraction")
        return dict(zip(keys, means, strict=True)), epochs_done

    def learning_rate(self) -> float:
        """The learning rate of the next update: constant, or linear in the samples collected so far."""
        cfg = self.config
        if cfg.learning_rate_final is None:
            return cfg.learning_rate
        progress = min(1.0, self.num_timesteps / cfg.total_timesteps)
        return cfg.learning_rate + progress * (cfg.learning_rate_final - cfg.learning_rate)

    def _iteration(self) -> UpdateStats:
        t0 = time.perf_counter()
        self._collect_rollout()
        t1 = time.perf_counter()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate()
        losses, epochs_done = self._update()
        t2 = time.perf_counter()
        self.num_updates += 1
        self.timings["rollout_s"] += t1 - t0
        self.timings["update_s"] += t2 - t1
        values = self._buf.values.numpy().ravel()
        returns = self._returns.numpy().ravel()
        var_r = float(np.var(returns))
        ev = float("nan") if var_r == 0 else 1.0 - float(np.var(returns - values)) / var_r
        return UpdateStats(update=self.num_updates, timesteps=self.num_timesteps, explained_variance=ev,
                           std=float(torch.exp(self.policy.log_std.detach()).mean()), epochs_done=epochs_done,
                           rollout_s=t1 - t0, update_s=t2 - t1, fps=self.config.n_steps / (t2 - t0), **losses)

    # ---------------------------------------------------------------------------- signals
    def _install_signal_handlers(self) -> dict[int, Any]:
        if threading.current_thread() is not threading.main_thread():
            return {}
        old: dict[int, Any] = {}

        def handler(signum: int, _frame: Any) -> None:
            self._stop_signal = signum
            # a second signal acts at once, with the previous behaviour
            for s, h in old.items():
                signal.signal(s, h)

        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.getsignal(s)
            signal.signal(s, handler)
        return old

    @staticmethod
    def _restore_signal_handlers(old: dict[int, Any]) -> None:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)

    # ---------------------------------------------------------------------------- checkpoints
    def checkpoint_state(self) -> dict[str, Any]:
        """Everything needed to continue training exactly (tensors, numbers, strings, lists)."""
        env_state = None
        get_state = getattr(self.env, "get_state", None)
        if callable(get_state):
            env_state = _to_safe(get_state())
        st = self._state
        rollout = None
        if self._obs is not None:
            rollout = {"obs": self._obs.clone(),
                       "episode_start": torch.from_numpy(self._episode_start.copy()),
                       "h_pi": st.pi[0].clone(), "c_pi": st.pi[1].clone(),
                       "h_vf": None if st.vf is None else st.vf[0].clone(),
                       "c_vf": None if st.vf is None else st.vf[1].clone()}
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "policy": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "obs_rms": None if self.obs_rms is None else self.obs_rms.state_dict(),
            "rng": _rng_state(),
            "num_timesteps": self.num_timesteps,
            "num_updates": self.num_updates,
            "num_episodes": self.num_episodes,
            "timings": dict(self.timings),
            "episodes": _episodes_to_columns(self.episodes),
            "update_history": [dataclasses.asdict(s) for s in self.update_history],
            "rollout": rollout,
            "env_state": env_state,
        }

    def save_checkpoint(self, path: str | Path | None = None) -> Path:
        """Write :meth:`checkpoint_state` atomically (default ``checkpoint_dir/checkpoint.pt``)."""
        if path is None:
            if not self.config.checkpoint_dir:
                raise ValueError("no checkpoint path given and config.checkpoint_dir is not set")
            path = Path(self.config.checkpoint_dir) / CHECKPOINT_NAME
        return atomic_torch_save(self.checkpoint_state(), path)

    def load_checkpoint(self, path: str | Path) -> None:
        """Restore a checkpoint written by :meth:`save_checkpoint` (``weights_only`` load).

        The env state is restored when the env has ``set_state`` and the checkpoint holds one;
        otherwise the env is reset (seeded by ``seed + num_updates``) and the LSTM states zeroed,
        so training continues but no longer reproduces the uninterrupted run.
        """
        ck = torch.load(path, map_location="cpu", weights_only=True)
        if ck.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a PPO-LSTM checkpoint (format {ck.get('format')!r})")
        if (ck["obs_dim"], ck["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"{path}: checkpoint dims {(ck['obs_dim'], ck['act_dim'])} != env "
                             f"{(self.obs_dim, self.act_dim)}")
        self.policy.load_state_dict(ck["policy"])
        self.optimizer.load_state_dict(ck["optimizer"])
        if self.obs_rms is not None and ck["obs_rms"] is not None:
            self.obs_rms.load_state_dict(ck["obs_rms"])
        self.num_timesteps = int(ck["num_timesteps"])
        self.num_updates = int(ck["num_updates"])
        self.num_episodes = int(ck["num_episodes"])
        self.timings = {k: float(v) for k, v in ck["timings"].items()}
        self.episodes = _episodes_from_columns(ck["episodes"])
        self.update_history = [UpdateStats(**s) for s in ck["update_history"]]
        set_state = getattr(self.env, "set_state", None)
        ro = ck["rollout"]
        if ro is not None and ck["env_state"] is not None and callable(set_state):
            set_state(_from_safe(ck["env_state"]))
            self._obs = ro["obs"]
            self._episode_start = ro["episode_start"].numpy().copy()
            vf = None if ro["h_vf"] is None else (ro["h_vf"], ro["c_vf"])
            self._state = RecurrentState((ro["h_pi"], ro["c_pi"]), vf)
        elif ro is not None:
            log.warning("env has no get_state/set_state: resetting it; the resumed run will differ")
            self._start_env(self.config.seed + self.num_updates)
        else:
            self._obs = None
        _set_rng_state(ck["rng"])

    @classmethod
    def resume(cls, path: str | Path, env: BatchedEnv, *, on_episode: EpisodeCallback | None = None,
               on_update: UpdateCallback | None = None, **config_changes: Any) -> PPOLSTMTrainer:
        """A trainer rebuilt from a checkpoint's config (optionally changed, e.g.
        ``total_timesteps``) with its full state restored."""
        ck = torch.load(path, map_location="cpu", weights_only=True)
        config = PPOLSTMConfig.from_dict({**ck["config"], **config_changes})
        trainer = cls(env, config, on_episode=on_episode, on_update=on_update)
        trainer.load_checkpoint(path)
        return trainer
