"""The PPO-LSTM actor alone in numba: a DAgger student's batch (forward, loss, backward in one call) and
a deterministic step of N vehicles, what a student flies with (``experiments.imitate``).

Built from the blocks of :mod:`.fused_layers`, as the fused PPO minibatch (:mod:`.fused`) is; the numbers
are those of the torch graph up to float rounding (tested against it).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import torch

from .fused_layers import linear_layers, lstm_backward, lstm_forward, mlp_backward, mlp_forward, numpy_view
from .lstm_kernel import _JIT, blas, layer_forward
from .policy import RecurrentActorCritic


@numba.njit(**_JIT)
def student_batch(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, y: np.ndarray, lstm_p: Any, ws: Any, bs: Any,
                  g_lstm: Any, g_ws: Any, g_bs: Any, relu: bool) -> float:
    """The DAgger student's batch (``experiments.imitate``): the actor's Gaussian mean on packed
    episodes from a zero state, its mean squared error per step against the labels y (M, A), whose
    gradient is accumulated into the ``g_*`` arrays; returns the loss."""
    iw, fw = np.zeros(8, np.int32), np.zeros(2, x.dtype)
    n_m, n_a = y.shape
    n_b, n_h = batch_sizes[0], lstm_p[1].shape[1]
    h0 = np.zeros((n_b, n_h), x.dtype)
    saved = lstm_forward(gemm, x, batch_sizes, h0, h0, lstm_p, iw, fw)
    outs = mlp_forward(gemm, saved[0], ws, bs, relu, iw, fw)
    mean = outs[len(outs) - 1]
    d_mean = np.empty((n_m, n_a), x.dtype)
    loss = 0.0
    for i in range(n_m):
        for a in range(n_a):
            e = float(mean[i, a]) - float(y[i, a])
            loss += e * e
            d_mean[i, a] = 2.0 * e / n_m
    dy = mlp_backward(gemm, saved[0], ws, outs, d_mean, g_ws, g_bs, relu, iw, fw)
    lstm_backward(gemm, x, batch_sizes, h0, lstm_p, g_lstm, saved, dy, iw, fw)
    return loss / n_m


def student_gradients(policy: RecurrentActorCritic, activation: str, x: torch.Tensor, batch_sizes: torch.Tensor,
                      y: torch.Tensor) -> float:
    """:func:`student_batch` for ``policy``'s actor (one LSTM layer, relu or tanh): accumulates into
    the actor parameters' ``.grad`` (created, zero, where None) and returns the loss."""
    actor = [*policy.lstm_actor.parameters(), *policy.policy_net.parameters(), *policy.action_net.parameters()]
    for p in actor:
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    m, layers = policy.lstm_actor, linear_layers(policy.policy_net, policy.action_net)
    lstm_p = tuple(numpy_view(p, False) for p in (m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0, m.bias_hh_l0))
    lstm_g = tuple(numpy_view(p, True) for p in (m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0, m.bias_hh_l0))
    xn = x.contiguous().numpy()
    ws, bs = tuple(numpy_view(k.weight, False) for k in layers), tuple(numpy_view(k.bias, False) for k in layers)
    g_ws, g_bs = tuple(numpy_view(k.weight, True) for k in layers), tuple(numpy_view(k.bias, True) for k in layers)
    return student_batch(blas()[xn.dtype == np.float64], xn, batch_sizes.numpy(), y.contiguous().numpy(), lstm_p,
                         ws, bs, lstm_g, g_ws, g_bs, activation == "relu")


@numba.njit(**_JIT)
def gather_normalized(x: np.ndarray, rows: np.ndarray, mean: np.ndarray, std: np.ndarray, clip: float) -> np.ndarray:
    """``clip((x[rows] - mean) / std, -clip, clip)`` as float32, in float64 arithmetic: what
    ``RunningMeanStd.normalize(x[rows], clip, eps)`` gives with ``std = sqrt(var + eps)``, bit for bit,
    in one pass instead of five."""
    out = np.empty((rows.shape[0], x.shape[1]), np.float32)
    for i in range(rows.shape[0]):
        xr, o = x[rows[i]], out[i]
        for k in range(x.shape[1]):
            o[k] = min(max((float(xr[k]) - mean[k]) / std[k], -clip), clip)
    return out


@numba.njit(**_JIT)
def actor_act(gemm: Any, obs: np.ndarray, mean: np.ndarray, std: np.ndarray, clip: float, starts: np.ndarray,
              h: np.ndarray, c: np.ndarray, lstm_p: Any, ws: Any, bs: Any, relu: bool) -> np.ndarray:
    """One deterministic actor step for N vehicles: raw obs (N, D) normalized as ``RunningMeanStd``
    does (float64, then float32), states h, c (N, H) zeroed where ``starts`` and advanced in place;
    returns the actions (N, A) clipped to [-1, 1]."""
    iw, fw = np.zeros(8, np.int32), np.zeros(2, h.dtype)
    n, d = obs.shape
    x = np.empty((n, d), h.dtype)
    for r in range(n):
        for k in range(d):
            x[r, k] = min(max((float(obs[r, k]) - mean[k]) / std[k], -clip), clip)
        if starts[r]:
            h[r] = 0.0
            c[r] = 0.0
    n_g, n_h = lstm_p[1].shape
    gates, y = np.empty((n, n_g), h.dtype), np.empty((n, n_h), h.dtype)
    cs, tcs, h_prev = np.empty((n, n_h), h.dtype), np.empty((n, n_h), h.dtype), np.empty((n, n_h), h.dtype)
    layer_forward(gemm, x, np.full(1, n, np.int64), h, c, lstm_p[0], lstm_p[1], lstm_p[2], lstm_p[3], gates, y, cs,
                  tcs, h_prev, iw, fw)
    outs = mlp_forward(gemm, y, ws, bs, relu, iw, fw)
    act = outs[len(outs) - 1]
    for r in range(n):
        for a in range(act.shape[1]):
            act[r, a] = min(max(act[r, a], -1.0), 1.0)
    return act


class NumbaActor:
    """SB3 ``predict`` (deterministic) of a PPO-LSTM actor of one layer with relu or tanh MLPs, by the
    numba kernels: what a DAgger student flies with (``lstm_kernel: numba``). Its actions equal
    :meth:`PPOLSTMAgent.predict`'s up to float rounding (~1e-7, tested); the weights are read at every call."""

    def __init__(self, agent: Any) -> None:
        pol = agent.policy
        if pol.n_layers != 1 or agent.config.activation not in ("relu", "tanh") or agent.obs_rms is None:
            raise ValueError("the numba actor needs one LSTM layer, relu or tanh MLPs and observation statistics")
        self.agent, self.relu = agent, agent.config.activation == "relu"
        m, layers = pol.lstm_actor, linear_layers(pol.policy_net, pol.action_net)
        self.lstm = tuple(numpy_view(p, False) for p in (m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0, m.bias_hh_l0))
        self.ws = tuple(numpy_view(k.weight, False) for k in layers)
        self.bs = tuple(numpy_view(k.bias, False) for k in layers)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        if not deterministic:
            raise ValueError("the numba actor acts deterministically only")
        agent, cfg = self.agent, self.agent.config
        obs = np.ascontiguousarray(np.asarray(observation, np.float32).reshape(-1, agent.obs_dim))
        n = obs.shape[0]
        if state is None:
            shape = (n, agent.policy.hidden_size)
            h, c = np.zeros(shape, np.float32), np.zeros(shape, np.float32)
        else:  # copies: the kernel advances them in place
            h, c = np.array(state[0][0], np.float32), np.array(state[1][0], np.float32)
        starts = np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        rms = agent.obs_rms
        act = actor_act(blas()[0], obs, rms.mean, np.sqrt(rms.var + cfg.norm_epsilon), float(cfg.clip_obs), starts,
                        h, c, self.lstm, self.ws, self.bs, self.relu)
        return act, (h[None], c[None])
