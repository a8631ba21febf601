"""A NumPy forward pass of a trained PPO-LSTM actor: the fast inference path of ``evaluate``.

torch spends ~30–70 µs of framework overhead on one small LSTM step; the actor here is one LSTM
(hidden 64) and an MLP of two 64-unit layers, a few small matrix products that NumPy runs in about
ten microseconds for one vehicle. Outputs equal the torch policy's within 1e-5 (tested).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # the same function, no overflow warning for large |x|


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
        rms = agent.obs_rms
        self.mean = None if rms is None else rms.mean.astype(np.float64)
        self.scale = None if rms is None else 1.0 / np.sqrt(rms.var + agent.config.norm_epsilon)
        self.clip = agent.config.clip_obs
        self.torch_agent = agent  # for stochastic actions, which need torch's generator

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        if not deterministic:
            return self.torch_agent.predict(observation, state, episode_start, deterministic=False)
        x = np.asarray(observation, dtype=np.float64)
        x = x.reshape(1, -1) if x.ndim == 1 else x
        n, hsz = len(x), self.hidden
        if self.mean is not None:
            x = np.clip((x - self.mean) * self.scale, -self.clip, self.clip)
        x = x.astype(np.float32)
        if state is None:
            h, c = np.zeros((n, hsz), np.float32), np.zeros((n, hsz), np.float32)
        else:
            h, c = state[0].reshape(n, hsz), state[1].reshape(n, hsz)
        if episode_start is not None:
            keep = ~np.asarray(episode_start, dtype=bool).reshape(n, 1)
            h, c = h * keep, c * keep
        gates = x @ self.w_ih + h @ self.w_hh + self.b
        i, f, g, o = (gates[:, k * hsz:(k + 1) * hsz] for k in range(4))
        c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(g)
        h = _sigmoid(o) * np.tanh(c)
        z = h
        for w, b in self.mlp:
            z = z @ w + b
            z = np.maximum(z, 0.0) if self.relu else np.tanh(z)
        action = np.clip(z @ self.w_out + self.b_out, -1.0, 1.0)
        return action, (h[None], c[None])
