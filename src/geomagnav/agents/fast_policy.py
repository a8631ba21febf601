"""Compiled forward passes of the trained actors, PPO-LSTM's and PPO's MLP: the inference path of ``evaluate``.

The PPO-LSTM actor is one LSTM (hidden 64) and an MLP of two 64-unit layers, PPO's that MLP alone. One
numba kernel each computes it (normalization, state reset, LSTM cell, MLP, clip) row by row, so that
**a vehicle's action is a function of its own inputs and memory alone**: the same bits whatever
vehicles fly beside it, and on every x86 CPU for the same inputs. Written by hand because the
libraries give neither:

- torch spends ~30–70 µs of framework overhead on one small LSTM step, and NumPy's ~25 array
  operations ~30 µs for one vehicle.
- BLAS (NumPy's ``@``, numba's ``np.dot``, torch) chooses its kernel and so its summation order by
  the matrix's shape and the CPU: a vehicle's action moved by up to ~2e-7 with the size of its batch
  (``python -m analysis.batch_dependence``), and a gated pair's sub-batches or a search's restart
  then changed its batch-mates' flights. Here each output sums its inputs in index order; LLVM
  vectorizes across outputs only, and numba without ``fastmath`` neither reorders nor fuses
  (no FMA), so no vector width changes a bit.
- libm's ``tanhf`` is one call per element, which LLVM cannot vectorize: the kernels use
  :func:`~geomagnav.agents.rational_tanh.rational_tanh`, arithmetic only, within 3.9e-7 of tanh.

Both equal the torch policies' outputs within 1e-5 (tested). The LSTM step takes about 2.6 µs a
vehicle for hundreds, where BLAS took 1.2–1.7 and torch takes 2 (``geomagnav bench --suite decision``).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from geomagnav.agents.rational_tanh import rational_tanh

_F = np.float32


@numba.njit(cache=True, inline="always")
def _sigmoid(x: float) -> float:
    return _F(0.5) * (_F(1.0) + rational_tanh(_F(0.5) * x))  # the same function, no overflow for large |x|


@numba.njit(cache=True, inline="always")
def _add_product(v: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """``out += v @ w`` for one vehicle, each output summed over ``v``'s entries in index order.

    Four entries a pass over the outputs, added one after the other: the same roundings as one entry a
    pass, with a quarter of the loads and stores of ``out`` (~1.3× faster)."""
    whole = w.shape[0] - w.shape[0] % 4
    for k in range(0, whole, 4):
        v0, v1, v2, v3 = v[k], v[k + 1], v[k + 2], v[k + 3]
        for j in range(w.shape[1]):
            out[j] = (((out[j] + v0 * w[k, j]) + v1 * w[k + 1, j]) + v2 * w[k + 2, j]) + v3 * w[k + 3, j]
    for k in range(whole, w.shape[0]):
        vk = v[k]
        for j in range(w.shape[1]):
            out[j] += vk * w[k, j]


@numba.njit(cache=True, inline="always")
def _head(z: np.ndarray, layer: np.ndarray, mlp_w: tuple[np.ndarray, ...], mlp_b: tuple[np.ndarray, ...],
          w_out: np.ndarray, b_out: np.ndarray, relu: bool, action: np.ndarray) -> None:
    """The MLP and the clipped action layer of one vehicle, its features in ``z``'s first entries
    (``z`` and ``layer``: scratch of the widest layer, overwritten); writes ``action``."""
    for k in range(len(mlp_w)):
        m = mlp_w[k].shape[1]
        layer[:m] = mlp_b[k]
        _add_product(z, mlp_w[k], layer)
        for j in range(m):
            z[j] = max(layer[j], _F(0.0)) if relu else rational_tanh(layer[j])
    action[:] = b_out
    _add_product(z, w_out, action)
    for j in range(action.shape[0]):
        action[j] = min(max(action[j], _F(-1.0)), _F(1.0))


@numba.njit(cache=True, inline="always")
def _normalize(x: np.ndarray, mean: np.ndarray, scale: np.ndarray, clip: float, out: np.ndarray) -> None:
    for k in range(x.shape[0]):
        out[k] = min(max((x[k] - mean[k]) * scale[k], -clip), clip)


@numba.njit(cache=True, error_model="numpy")
def _actor_step(x: np.ndarray, h: np.ndarray, c: np.ndarray, keep: np.ndarray, mean: np.ndarray,
                scale: np.ndarray, clip: float, w_ih: np.ndarray, w_hh: np.ndarray, b: np.ndarray,
                mlp_w: tuple[np.ndarray, ...], mlp_b: tuple[np.ndarray, ...], w_out: np.ndarray,
                b_out: np.ndarray, relu: bool, widest: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One deterministic LSTM actor step for N vehicles: x (N, in) float64 raw inputs, h and c (N, H)
    float32 states (rows with ``keep`` False start from zero); returns actions (N, A), h, c."""
    n, hsz = h.shape
    action = np.empty((n, w_out.shape[1]), np.float32)
    h1, c1 = np.empty_like(h), np.empty_like(c)
    xn = np.empty(x.shape[1], np.float32)
    gates = np.empty(4 * hsz, np.float32)  # i, f, g, o side by side
    z, layer = np.empty(max(widest, hsz), np.float32), np.empty(max(widest, hsz), np.float32)
    for r in range(n):
        _normalize(x[r], mean, scale, clip, xn)
        gates[:] = b
        _add_product(xn, w_ih, gates)
        if keep[r]:
            _add_product(h[r], w_hh, gates)
        for j in range(hsz):
            c0 = c[r, j] if keep[r] else _F(0.0)
            cj = _sigmoid(gates[hsz + j]) * c0 + _sigmoid(gates[j]) * rational_tanh(gates[2 * hsz + j])
            c1[r, j] = cj
            h1[r, j] = _sigmoid(gates[3 * hsz + j]) * rational_tanh(cj)
        z[:hsz] = h1[r]
        _head(z, layer, mlp_w, mlp_b, w_out, b_out, relu, action[r])
    return action, h1, c1


@numba.njit(cache=True, error_model="numpy")
def _mlp_step(x: np.ndarray, mean: np.ndarray, scale: np.ndarray, clip: float, mlp_w: tuple[np.ndarray, ...],
              mlp_b: tuple[np.ndarray, ...], w_out: np.ndarray, b_out: np.ndarray, relu: bool,
              widest: int) -> np.ndarray:
    """The deterministic actions (N, A) of an MLP actor for x (N, in) float64 raw inputs."""
    action = np.empty((x.shape[0], w_out.shape[1]), np.float32)
    z, layer = np.empty(max(widest, x.shape[1]), np.float32), np.empty(max(widest, x.shape[1]), np.float32)
    for r in range(x.shape[0]):
        _normalize(x[r], mean, scale, clip, z)
        _head(z, layer, mlp_w, mlp_b, w_out, b_out, relu, action[r])
    return action


class _Head:
    """An actor's MLP and action layer, transposed for :func:`_head`, from a torch ``state_dict``."""

    def __init__(self, sd: dict[str, np.ndarray], prefix: str, activation: str) -> None:
        if activation not in ("relu", "tanh"):
            raise ValueError(f"the NumPy actor supports relu and tanh MLPs, not {activation!r}")
        layers = sorted({k[len(prefix):].split(".")[0] for k in sd if k.startswith(prefix)}, key=int)
        if not layers:
            raise ValueError("the NumPy actor needs an MLP of at least one layer")
        # tuples of same-typed arrays: numba UniTuples
        self.mlp_w = tuple(np.ascontiguousarray(sd[f"{prefix}{i}.weight"].T) for i in layers)
        self.mlp_b = tuple(np.ascontiguousarray(sd[f"{prefix}{i}.bias"]) for i in layers)
        self.w_out, self.b_out = np.ascontiguousarray(sd["action_net.weight"].T), sd["action_net.bias"]
        self.relu = activation == "relu"
        self.widest = max(w.shape[1] for w in self.mlp_w)

    def args(self) -> tuple[Any, ...]:
        return self.mlp_w, self.mlp_b, self.w_out, self.b_out, self.relu, self.widest


class NumpyLSTMActor:
    """SB3 ``predict`` of a PPO-LSTM actor (deterministic: the Gaussian mean), in float32, row by row."""

    def __init__(self, agent: Any) -> None:
        policy = agent.policy
        if policy.n_layers != 1:
            raise ValueError("the NumPy actor supports one LSTM layer")
        sd = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in policy.state_dict().items()}
        self.w_ih = np.ascontiguousarray(sd["lstm_actor.weight_ih_l0"].T)  # (in, 4H), gates i, f, g, o
        self.w_hh = np.ascontiguousarray(sd["lstm_actor.weight_hh_l0"].T)  # (H, 4H)
        self.b = sd["lstm_actor.bias_ih_l0"] + sd["lstm_actor.bias_hh_l0"]
        self.head = _Head(sd, "policy_net.", agent.config.activation)
        self.hidden = policy.hidden_size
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
        action, h, c = _actor_step(x, h, c, keep, self.mean, self.scale, self.clip, self.w_ih, self.w_hh,
                                   self.b, *self.head.args())
        return action, (h[None], c[None])


class NumpyMLPActor:
    """The deterministic actions of an SB3 ``ActorCriticPolicy`` (an MLP actor, the Gaussian mean) on raw
    inputs normalized by ``mean`` and ``var`` and clipped to ``clip``, in float32, row by row."""

    def __init__(self, policy: Any, mean: np.ndarray, var: np.ndarray, eps: float, clip: float) -> None:
        sd = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in policy.state_dict().items()}
        activation = {"ReLU": "relu", "Tanh": "tanh"}.get(getattr(policy.activation_fn, "__name__", ""), "?")
        self.head = _Head(sd, "mlp_extractor.policy_net.", activation)
        self.mean = np.asarray(mean, dtype=np.float64)
        self.scale = 1.0 / np.sqrt(np.asarray(var, dtype=np.float64) + eps)
        self.clip = float(clip)

    def actions(self, observation: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(np.asarray(observation, dtype=np.float64).reshape(-1, len(self.mean)))
        return _mlp_step(x, self.mean, self.scale, self.clip, *self.head.args())
