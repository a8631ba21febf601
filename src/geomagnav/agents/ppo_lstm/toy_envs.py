"""Small NumPy BatchedEnvs for testing and benchmarking the trainer (not the geomagnetic env).

Both follow :class:`geomagnav.envs.protocol.BatchedEnv` (automatic reset, ``info["final_obs"]``,
``success``, ``episode_return``, ``episode_length``) and offer ``get_state``/``set_state`` so
that checkpoints can restore them exactly.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from .config import PPOLSTMConfig


class _Base:
    num_envs: int
    obs_dim: int
    act_dim: int

    def __init__(self, num_envs: int, seed: int | None = None) -> None:
        self.num_envs = int(num_envs)
        self.rng = np.random.default_rng(seed)
        self.t = np.zeros(self.num_envs, np.int64)
        self.ret = np.zeros(self.num_envs, np.float64)

    def _state_extra(self) -> dict[str, Any]:
        return {}

    def _set_state_extra(self, state: dict[str, Any]) -> None:
        pass

    def get_state(self) -> dict[str, Any]:
        """Everything that determines future steps (NumPy arrays, ints, the RNG state dict)."""
        return {"rng": copy.deepcopy(self.rng.bit_generator.state), "t": self.t.copy(), "ret": self.ret.copy(),
                **self._state_extra()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = copy.deepcopy(state["rng"])
        self.t = np.asarray(state["t"]).copy()
        self.ret = np.asarray(state["ret"]).copy()
        self._set_state_extra(state)


class CueMemoryEnv(_Base):
    """Recall a cue: a sign ``c`` in {-1, +1} is shown only in the first observation.

    Observation (6,): ``[cue if t == 0 else 0, t == 0, t / delay, 0, 0, 0]``. After ``delay``
    steps (t == delay) the episode terminates and the reward is ``c * a[0]`` (a in [-1, 1]);
    earlier rewards are 0. Success: ``sign(a[0]) == c`` at the last step. A memoryless policy
    sees the same observation at t == delay for both cues, so its expected return is 0 and its
    success rate 1/2; a recurrent policy can reach return 1 and success 1.
    """

    obs_dim = 6
    act_dim = 2

    def __init__(self, num_envs: int, delay: int = 3, seed: int | None = None) -> None:
        super().__init__(num_envs, seed)
        self.delay = int(delay)
        self.cue = np.ones(self.num_envs)

    def _state_extra(self) -> dict[str, Any]:
        return {"cue": self.cue.copy()}

    def _set_state_extra(self, state: dict[str, Any]) -> None:
        self.cue = np.asarray(state["cue"]).copy()

    def _obs(self) -> np.ndarray:
        o = np.zeros((self.num_envs, self.obs_dim), np.float32)
        first = self.t == 0
        o[:, 0] = np.where(first, self.cue, 0.0)
        o[:, 1] = first
        o[:, 2] = self.t / self.delay
        return o

    def reset(self, seed: int | None = None) -> np.ndarray:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.cue = self.rng.choice([-1.0, 1.0], size=self.num_envs)
        self.t[:] = 0
        self.ret[:] = 0.0
        return self._obs()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = np.clip(np.asarray(actions, np.float64)[:, 0], -1.0, 1.0)
        last = self.t == self.delay
        reward = np.where(last, self.cue * a, 0.0)
        success = last & (np.sign(a) == self.cue)
        self.ret += reward
        self.t += 1
        terminated = last.copy()
        truncated = np.zeros(self.num_envs, bool)
        final_obs = self._obs()
        info = {"final_obs": final_obs, "success": success,
                "episode_return": np.where(terminated, self.ret, 0.0),
                "episode_length": np.where(terminated, self.t, 0)}
        # automatic reset of ended episodes
        if terminated.any():
            k = np.flatnonzero(terminated)
            self.cue[k] = self.rng.choice([-1.0, 1.0], size=k.size)
            self.t[k] = 0
            self.ret[k] = 0.0
        return self._obs(), reward.astype(np.float32), terminated, truncated, info


class PointNavEnv(_Base):
    """2-D point vehicle steered toward a goal; the real env's shapes (obs 6, act 2).

    Unit speed steps of ``step_size`` along the action direction (magnitude clipped to 1);
    reward = decrease of distance to the goal (+10 at arrival). Observation
    ``[dx, dy, |d|, prev_ax, prev_ay, t / max_steps]`` with noise ``obs_noise``. Terminates on
    arrival within ``goal_radius`` (success), truncates after ``max_steps``.
    """

    obs_dim = 6
    act_dim = 2

    def __init__(self, num_envs: int, max_steps: int = 300, step_size: float = 0.05, goal_radius: float = 0.1,
                 obs_noise: float = 0.05, seed: int | None = None) -> None:
        super().__init__(num_envs, seed)
        self.max_steps = int(max_steps)
        self.step_size = float(step_size)
        self.goal_radius = float(goal_radius)
        self.obs_noise = float(obs_noise)
        self.pos = np.zeros((self.num_envs, 2))
        self.goal = np.zeros((self.num_envs, 2))
        self.prev_a = np.zeros((self.num_envs, 2))

    def _state_extra(self) -> dict[str, Any]:
        return {"pos": self.pos.copy(), "goal": self.goal.copy(), "prev_a": self.prev_a.copy()}

    def _set_state_extra(self, state: dict[str, Any]) -> None:
        self.pos = np.asarray(state["pos"]).copy()
        self.goal = np.asarray(state["goal"]).copy()
        self.prev_a = np.asarray(state["prev_a"]).copy()

    def _new(self, k: np.ndarray) -> None:
        self.pos[k] = 0.0
        ang = self.rng.uniform(0, 2 * np.pi, size=k.size)
        r = self.rng.uniform(0.5, 2.0, size=k.size)
        self.goal[k] = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
        self.prev_a[k] = 0.0
        self.t[k] = 0
        self.ret[k] = 0.0

    def _obs(self) -> np.ndarray:
        d = self.goal - self.pos
        o = np.concatenate([d, np.linalg.norm(d, axis=1, keepdims=True), self.prev_a,
                            (self.t / self.max_steps)[:, None]], axis=1)
        o[:, :3] += self.obs_noise * self.rng.standard_normal((self.num_envs, 3))
        return o.astype(np.float32)

    def reset(self, seed: int | None = None) -> np.ndarray:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._new(np.arange(self.num_envs))
        return self._obs()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = np.clip(np.asarray(actions, np.float64), -1.0, 1.0)
        norm = np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1.0)
        a = a / norm
        d0 = np.linalg.norm(self.goal - self.pos, axis=1)
        self.pos += self.step_size * a
        d1 = np.linalg.norm(self.goal - self.pos, axis=1)
        self.prev_a = a
        self.t += 1
        success = d1 < self.goal_radius
        reward = (d0 - d1) + 10.0 * success
        self.ret += reward
        terminated = success
        truncated = (self.t >= self.max_steps) & ~terminated
        done = terminated | truncated
        final_obs = self._obs()
        info = {"final_obs": final_obs, "success": success,
                "episode_return": np.where(done, self.ret, 0.0),
                "episode_length": np.where(done, self.t, 0)}
        obs = final_obs
        if done.any():
            k = np.flatnonzero(done)
            self._new(k)
            obs = final_obs.copy()
            obs[k] = self._obs()[k]
        return obs, reward.astype(np.float32), terminated, truncated, info


def toy_config(**overrides: Any) -> PPOLSTMConfig:
    """A config sized for these envs, a few seconds a run: 8 envs x 32 steps per update, minibatches of
    96 samples (so they cut sequences), BPTT 12, LSTM 16; ``overrides`` replace any field."""
    base: dict[str, Any] = dict(num_envs=8, n_steps=256, batch_size=96, n_epochs=2, bptt_len=12,
                                lstm_hidden_size=16, net_arch_pi=[16], net_arch_vf=[16], learning_rate=1e-3,
                                total_timesteps=256 * 4, seed=3)
    base.update(overrides)
    return PPOLSTMConfig(**base)


def policy_params(policy: torch.nn.Module) -> dict[str, torch.Tensor]:
    """A copy of ``policy``'s state dict (to compare two runs' weights exactly)."""
    return {k: v.detach().clone() for k, v in policy.state_dict().items()}
