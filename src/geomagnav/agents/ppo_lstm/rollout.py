"""Rollout collection: N vehicles stepped ``rollout_steps`` times under the current policy, into a
time-major buffer, then GAE(lambda) advantages and returns.

Gaussian actions are sampled unclipped (the env gets them clipped to [-1, 1]; log-probs use the
unclipped sample). A truncated episode is bootstrapped by adding ``gamma * V(final_obs)`` to its last
reward, the critic state being the one from before the reset (SB3's rule). Collection runs under
``torch.inference_mode``, and the LSTM states fed in at every step are stored, so that the update
can start a sequence at any step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from geomagnav.envs.protocol import BatchedEnv

from .config import PPOLSTMConfig
from .normalize import RunningMeanStd
from .policy import RecurrentActorCritic, RecurrentState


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


class RolloutBuffer:
    """Preallocated rollout storage, time-major (T, N, ...), with the advantages and returns of the
    last rollout."""

    def __init__(self, n_steps: int, n_envs: int, obs_dim: int, act_dim: int, n_layers: int, hidden: int,
                 critic_lstm: bool) -> None:
        t, n = n_steps, n_envs
        self.n_layers, self.hidden = n_layers, hidden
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
        self.advantages = torch.zeros(t, n)  # set by each rollout
        self.returns = torch.zeros(t, n)

    def stored_states(self, flat0: torch.Tensor) -> RecurrentState:
        """LSTM states at flat positions ``flat0`` (S,) of the (T*N) rollout, as (n_layers, S, hidden)."""
        n_total = self.obs.shape[0] * self.obs.shape[1]

        def g(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(n_total, self.n_layers, self.hidden)[flat0].transpose(0, 1).contiguous()

        vf = None
        if self.h_vf is not None and self.c_vf is not None:
            vf = (g(self.h_vf), g(self.c_vf))
        return RecurrentState((g(self.h_pi), g(self.c_pi)), vf)


#: ``on_done(done, info, steps_in_rollout)``: called at every step where some episode ended, with the
#: (N,) ended flags, the env's ``info`` and the samples collected so far in this rollout.
DoneCallback = Callable[[np.ndarray, dict[str, Any], int], None]


class RolloutCollector:
    """Steps ``env`` with ``policy`` into a :class:`RolloutBuffer`, carrying the env's last
    observation, episode starts and LSTM states from one rollout to the next.

    ``obs_rms``: the running observation statistics, updated with every observation collected
    (None = raw observations).
    """

    def __init__(self, env: BatchedEnv, policy: RecurrentActorCritic, obs_rms: RunningMeanStd | None,
                 config: PPOLSTMConfig) -> None:
        self.env, self.policy, self.obs_rms, self.config = env, policy, obs_rms, config
        n = config.num_envs
        self.buffer = RolloutBuffer(config.rollout_steps, n, int(env.obs_dim), int(env.act_dim),
                                    config.n_lstm_layers, config.lstm_hidden_size, policy.has_critic_lstm)
        self.obs: torch.Tensor | None = None  # (N, obs_dim) normalized, next to act on; None before start
        self.episode_start = np.ones(n, bool)
        self.state = policy.initial_state(n)

    def normalize(self, obs: np.ndarray, update: bool) -> np.ndarray:
        """Raw observations -> the network's inputs; ``update`` first adds them to the statistics."""
        if self.obs_rms is None:
            return np.asarray(obs, np.float32)
        if update:
            self.obs_rms.update(obs)
        return self.obs_rms.normalize(obs, self.config.clip_obs, self.config.norm_epsilon)

    def start(self, seed: int | None) -> None:
        """Reset the env (seeded) and start every vehicle from a zero LSTM state."""
        obs = self.env.reset(seed=seed)
        self.obs = torch.from_numpy(self.normalize(obs, update=True))
        self.episode_start = np.ones(self.config.num_envs, bool)
        self.state = self.policy.initial_state(self.config.num_envs)

    def collect(self, on_done: DoneCallback | None = None) -> None:
        """One rollout into :attr:`buffer`, its advantages and returns included."""
        cfg, buf, policy, env = self.config, self.buffer, self.policy, self.env
        gamma = cfg.gamma
        assert self.obs is not None, "start() the collector first"
        obs_t = self.obs
        ep_start = self.episode_start
        state = self.state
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
                obs_np = self.normalize(next_obs, update=True)
                if done.any():
                    boot = np.flatnonzero(truncated & ~terminated)
                    if boot.size:
                        # SB3: r += gamma * V(final_obs), critic state from before the reset
                        final_obs = np.asarray(info["final_obs"])[boot]
                        fo = torch.from_numpy(self.normalize(final_obs, update=False))
                        idx = torch.from_numpy(boot)
                        sub = RecurrentState(
                            (state.pi[0][:, idx], state.pi[1][:, idx]),
                            None if state.vf is None else (state.vf[0][:, idx], state.vf[1][:, idx]))
                        reward[boot] += gamma * policy.value_from(fo, sub).numpy()
                    if on_done is not None:
                        on_done(done, info, (t + 1) * cfg.num_envs)
                buf.rewards[t] = reward
                buf.dones[t] = done
                obs_t = torch.from_numpy(obs_np)
                ep_start = done
            last_state = policy.reset_state(state, torch.from_numpy(ep_start))
            last_values = policy.value_from(obs_t, last_state).numpy()
        self.obs, self.episode_start, self.state = obs_t, ep_start, state
        adv, ret = compute_gae(buf.rewards, buf.values.numpy(), buf.dones, last_values, gamma, cfg.gae_lambda)
        buf.advantages = torch.from_numpy(adv)
        buf.returns = torch.from_numpy(ret)
