"""A compiled forward pass of a trained PPO-LSTM actor: the fast inference path of ``evaluate``.

torch spends ~30–70 µs of framework overhead on one small LSTM step; the actor here is one LSTM
(hidden 64) and an MLP of two 64-unit layers, a few small matrix products. Written as NumPy
operations they still cost ~30 µs for one vehicle, almost all of it the ~1 µs a call of some 25
array operations; so the step is one numba kernel (normalization, state reset, LSTM cell, MLP,
clip). For batches (``evaluate`` steps hundreds of vehicles at once) NumPy's vectorized tanh beats
the kernel's scalar one (~11 against ~3 µs a vehicle at N = 300), so batches above
``KERNEL_MAX_BATCH`` take the NumPy operations. Both equal the torch policy's outputs within 1e-5
(tested).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

KERNEL_MAX_BATCH = 8  # vehicles; larger batches run the NumPy operations


def _sigmoid_array(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # the same function, no overflow warning for large |x|


@numba.njit(cache=True, inline="always")
def _sigmoid(x: float) -> float:
    return 0.5 * (1.0 + math.tanh(0.5 * x))  # the same function, no overflow for large |x|


@numba.njit(cache=True)
def _actor_step(x: np.ndarray, h: np.ndarray, c: np.ndarray, keep: np.ndarray, mean: np.ndarray,
                scale: np.ndarray, clip: float, w_ih: np.ndarray, w_hh: np.ndarray, b: np.ndarray,
                mlp_w: tuple[np.ndarray, ...], mlp_b: tuple[np.ndarray, ...], w_out: np.ndarray,
                b_out: np.ndarray, relu: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One deterministic actor step for N vehicles: x (N, in) float64 raw inputs, h and c (N, H)
    float32 states (rows with ``keep`` False start from zero); returns actions (N, A), h, c."""
    n, hsz = h.shape
    xn = np.empty(x.shape, np.float32)
    for r in range(n):
        for k in range(x.shape[1]):
            xn[r, k] = min(max((x[r, k] - mean[k]) * scale[k], -clip), clip)
    h0 = h * keep.reshape(n, 1).astype(np.float32)
    c0 = c * keep.reshape(n, 1).astype(np.float32)
    gates = np.dot(xn, w_ih) + np.dot(h0, w_hh)  # gates i, f, g, o side by side, (N, 4H)
    h1, c1 = np.empty_like(h0), np.empty_like(c0)
    for r in range(n):
        for j in range(hsz):
            i = _sigmoid(gates[r, j] + b[j])
            f = _sigmoid(gates[r, hsz + j] + b[hsz + j])
            g = math.tanh(gates[r, 2 * hsz + j] + b[2 * hsz + j])
            o = _sigmoid(gates[r, 3 * hsz + j] + b[3 * hsz + j])
            c1[r, j] = f * c0[r, j] + i * g
            h1[r, j] = o * math.tanh(c1[r, j])
    z = h1
    for k in range(len(mlp_w)):
        z = np.dot(z, mlp_w[k]) + mlp_b[k]
        z = np.maximum(z, np.float32(0.0)) if relu else np.tanh(z)
    action = np.minimum(np.maximum(np.dot(z, w_out) + b_out, np.float32(-1.0)), np.float32(1.0))
    return action, h1, c1


class NumpyLSTMActor:
    """SB3 ``predict`` of a PPO-LSTM actor (deterministic: the Gaussian mean), in NumPy float32."""

    def __init__(self, agent: Any) -> None:
        policy = agent.policy
        if policy.n_layers != 1 or agent.config.activation not in ("relu", "tanh"):
            raise ValueError("the NumPy actor supports one LSTM layer and relu/tanh MLPs")
        sd = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in policy.state_dict().items()}
        self.w_ih = np.ascontiguousarray(sd["lstm_actor.weight_ih_l0"].T)  # (in, 4H), gates i, f, g, o
        self.w_hh = np.ascontiguousarray(sd["lstm_actor.weight_hh_l0"].T)  # (H, 4H)
        self.b = sd["lstm_actor.bias_ih_l0"] + sd["lstm_actor.bias_hh_l0"]
        layers = sorted({k.split(".")[1] for k in sd if k.startswith("policy_net.")}, key=int)
        self.mlp = [(np.ascontiguousarray(sd[f"policy_net.{i}.weight"].T), sd[f"policy_net.{i}.bias"])
                    for i in layers]
        self.w_out, self.b_out = np.ascontiguousarray(sd["action_net.weight"].T), sd["action_net.bias"]
        self.relu = agent.config.activation == "relu"
        self.hidden = policy.hidden_size
        self.mlp_w = tuple(w for w, _ in self.mlp)  # tuples of same-typed arrays: numba UniTuples
        self.mlp_b = tuple(b for _, b in self.mlp)
        rms, width = agent.obs_rms, self.w_ih.shape[0]
        # no statistics = the identity normalization, with the clip switched off
        self.mean = np.zeros(width) if rms is None else rms.mean.astype(np.float64)
        self.scale = np.ones(width) if rms is None else 1.0 / np.sqrt(rms.var + agent.config.norm_epsilon)
        self.clip = math.inf if rms is None else float(agent.config.clip_obs)
        self.torch_agent = agent  # for stochastic actions, which need torch's generator

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        if not deterministic:
            return self.torch_agent.predict(observation, state, episode_start, deterministic=False)
        x = np.ascontiguousarray(np.asarray(observation, dtype=np.float64).reshape(-1, self.w_ih.shape[0]))
        n, hsz = len(x), self.hidden
        if state is None:
            h, c = np.zeros((n, hsz), np.float32), np.zeros((n, hsz), np.float32)
        else:
            h = np.ascontiguousarray(state[0].reshape(n, hsz), dtype=np.float32)
            c = np.ascontiguousarray(state[1].reshape(n, hsz), dtype=np.float32)
        keep = np.ones(n, dtype=np.bool_) if episode_start is None else \
            ~np.asarray(episode_start, dtype=bool).reshape(n)
        if n <= KERNEL_MAX_BATCH:
            action, h, c = _actor_step(x, h, c, keep, self.mean, self.scale, self.clip, self.w_ih, self.w_hh,
                                       self.b, self.mlp_w, self.mlp_b, self.w_out, self.b_out, self.relu)
        else:
            action, h, c = self._batch_step(x, h * keep[:, None], c * keep[:, None])
        return action, (h[None], c[None])

    def _batch_step(self, x: np.ndarray, h: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`_actor_step` in NumPy operations (states already reset), for large batches."""
        hsz = self.hidden
        x = np.clip((x - self.mean) * self.scale, -self.clip, self.clip).astype(np.float32)
        gates = x @ self.w_ih + h @ self.w_hh + self.b
        i, f, g, o = (gates[:, k * hsz:(k + 1) * hsz] for k in range(4))
        c = _sigmoid_array(f) * c + _sigmoid_array(i) * np.tanh(g)
        h = _sigmoid_array(o) * np.tanh(c)
        z = h
        for w, b in self.mlp:
            z = z @ w + b
            z = np.maximum(z, 0.0) if self.relu else np.tanh(z)
        return np.clip(z @ self.w_out + self.b_out, -1.0, 1.0), h, c
