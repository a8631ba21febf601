"""One PPO minibatch (forward, loss, backward) of the default network in one numba call.

With the LSTMs in numba (:mod:`.lstm_kernel`), what is left of a minibatch in torch is some 150
small operations (the actor and critic MLPs, the Gaussian log-density, the clipped surrogate, the
value loss, and their backward), each costing ~10–20 µs of dispatch for a few µs of arithmetic: as
much time as the two LSTMs. Here they are written out once, forward and backward by hand, around
the same LSTM layer kernels, with BLAS GEMMs for every matrix product; gradients are accumulated
into the parameters' ``.grad`` views of the update's flat gradient, so the optimizer step is
unchanged. The numbers are those of the torch graph up to float rounding (tested against it).

The layers' forward and backward are in :mod:`.fused_layers`; the actor alone (a DAgger student's batch
and its flight) is in :mod:`.fused_actor`, whose names import from here too.

Layouts: separate actor and critic LSTMs (sb3-contrib's default), one LSTM layer, ``relu`` or
``tanh`` MLPs of any widths. Others take :meth:`RecurrentActorCritic.evaluate_packed` (numba
LSTMs, torch heads) instead.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import torch

from .fused_actor import NumbaActor, actor_act, gather_normalized, student_batch, student_gradients
from .fused_layers import linear_layers, lstm_backward, lstm_forward, mlp_backward, mlp_forward, numpy_view
from .lstm_kernel import _JIT, blas, scratch
from .policy import RecurrentActorCritic, RecurrentState

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def supports(policy: RecurrentActorCritic, activation: str) -> bool:
    """Whether :class:`FusedMinibatch` computes ``policy``'s update."""
    return policy.has_critic_lstm and not policy.shared_lstm and policy.n_layers == 1 and activation in ("relu", "tanh")


@numba.njit(**_JIT)
def actor_half(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, h0: np.ndarray, c0: np.ndarray, act: np.ndarray,
               old_logp: np.ndarray, adv: np.ndarray, lstm_p: Any, ws: Any, bs: Any, log_std: np.ndarray,
               g_lstm: Any, g_ws: Any, g_bs: Any, g_log_std: np.ndarray, coef: np.ndarray, relu: bool,
               stats: np.ndarray) -> None:
    """The actor's part of :func:`ppo_minibatch`: the clipped surrogate and entropy bonus, their
    gradients, and stats 0, 2, 3, 4."""
    iw, fw = np.zeros(8, np.int32), np.zeros(2, x.dtype)
    n_m, n_a = act.shape
    eps, ent_coef, weight = coef[0], coef[2], coef[4]
    saved = lstm_forward(gemm, x, batch_sizes, h0, c0, lstm_p, iw, fw)
    outs = mlp_forward(gemm, saved[0], ws, bs, relu, iw, fw)
    mean = outs[len(outs) - 1]
    sum_ls = 0.0
    inv_std = np.empty(n_a, np.float64)
    for a in range(n_a):
        sum_ls += log_std[a]
        inv_std[a] = math.exp(-float(log_std[a]))
    const = sum_ls + n_a * _LOG_SQRT_2PI
    mu, sd = 0.0, 1.0
    if coef[5] != 0.0 and n_m > 1:
        for i in range(n_m):
            mu += adv[i]
        mu /= n_m
        var = 0.0
        for i in range(n_m):
            var += (adv[i] - mu) ** 2
        sd = math.sqrt(var / (n_m - 1)) + 1e-8
    d_mean = np.empty((n_m, n_a), x.dtype)
    d_ls = np.zeros(n_a, np.float64)
    pg_sum, kl_sum, clipped_n = 0.0, 0.0, 0
    lo, hi = 1.0 - eps, 1.0 + eps
    z = np.empty(n_a, np.float64)
    for i in range(n_m):
        a_n = (adv[i] - mu) / sd
        zz = 0.0
        for a in range(n_a):
            z[a] = (act[i, a] - mean[i, a]) * inv_std[a]
            zz += z[a] * z[a]
        log_ratio = -0.5 * zz - const - old_logp[i]
        ratio = math.exp(log_ratio)
        s1, s2 = a_n * ratio, a_n * min(max(ratio, lo), hi)
        pg_sum += min(s1, s2)
        kl_sum += (ratio - 1.0) - log_ratio
        clipped_n += abs(ratio - 1.0) > eps
        # torch: min's gradient splits ties, clamp passes inside [lo, hi] inclusive
        d_ratio = -a_n / n_m if (lo <= ratio <= hi or s1 < s2) else 0.0
        d_logp = weight * d_ratio * ratio
        for a in range(n_a):
            d_mean[i, a] = d_logp * z[a] * inv_std[a]
            d_ls[a] += d_logp * (z[a] * z[a] - 1.0)
    for a in range(n_a):
        g_log_std[a] += d_ls[a] - weight * ent_coef
    stats[0], stats[2] = -pg_sum / n_m, -(sum_ls + n_a * (0.5 + _LOG_SQRT_2PI))
    stats[3], stats[4] = kl_sum / n_m, clipped_n / n_m
    dy = mlp_backward(gemm, saved[0], ws, outs, d_mean, g_ws, g_bs, relu, iw, fw)
    lstm_backward(gemm, x, batch_sizes, c0, lstm_p, g_lstm, saved, dy, iw, fw)


@numba.njit(**_JIT)
def critic_half(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, h0: np.ndarray, c0: np.ndarray,
                ret: np.ndarray, old_v: np.ndarray, lstm_p: Any, ws: Any, bs: Any, g_lstm: Any, g_ws: Any, g_bs: Any,
                coef: np.ndarray, relu: bool, stats: np.ndarray) -> None:
    """The critic's part of :func:`ppo_minibatch`: vf_coef times the value loss, its gradient, stat 1."""
    iw, fw = np.zeros(8, np.int32), np.zeros(2, x.dtype)
    n_m = ret.shape[0]
    clip_vf, vf_coef = coef[1], coef[3]
    saved = lstm_forward(gemm, x, batch_sizes, h0, c0, lstm_p, iw, fw)
    outs = mlp_forward(gemm, saved[0], ws, bs, relu, iw, fw)
    value = outs[len(outs) - 1]
    d_value = np.empty((n_m, 1), x.dtype)
    v_sum = 0.0
    for i in range(n_m):
        v = float(value[i, 0])
        passes = True
        if not math.isnan(clip_vf):
            dv = v - old_v[i]
            passes = -clip_vf <= dv <= clip_vf
            v = old_v[i] + min(max(dv, -clip_vf), clip_vf)
        err = ret[i] - v
        v_sum += err * err
        d_value[i, 0] = -2.0 * vf_coef * err / n_m if passes else 0.0
    stats[1] = v_sum / n_m
    dy = mlp_backward(gemm, saved[0], ws, outs, d_value, g_ws, g_bs, relu, iw, fw)
    lstm_backward(gemm, x, batch_sizes, c0, lstm_p, g_lstm, saved, dy, iw, fw)


@numba.njit(**_JIT)
def ppo_minibatch(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, h0_pi: np.ndarray, c0_pi: np.ndarray,
                  h0_vf: np.ndarray, c0_vf: np.ndarray, act: np.ndarray, old_logp: np.ndarray, adv: np.ndarray,
                  ret: np.ndarray, old_v: np.ndarray, lstm_pi: Any, lstm_vf: Any, pi_w: Any, pi_b: Any, vf_w: Any,
                  vf_b: Any, log_std: np.ndarray, g_lstm_pi: Any, g_lstm_vf: Any, g_pi_w: Any, g_pi_b: Any,
                  g_vf_w: Any, g_vf_b: Any, g_log_std: np.ndarray, coef: np.ndarray, relu: bool,
                  stats: np.ndarray) -> None:
    """The update of one minibatch of packed sequences (``evaluate_packed``'s layout): the loss
    ``actor_weight (policy loss + ent_coef entropy loss) + vf_coef value loss`` of ``update.run``,
    forward and backward; gradients are accumulated into the ``g_*`` arrays. The actor and critic
    share no parameters, so it is the sum of two independent halves.

    coef: clip_range, clip_range_vf (NaN: none), ent_coef, vf_coef, actor_weight, normalize_advantage
    (0 / 1). stats (5,): set to the policy, value and entropy losses, approx KL and clip fraction.
    """
    actor_half(gemm, x, batch_sizes, h0_pi, c0_pi, act, old_logp, adv, lstm_pi, pi_w, pi_b, log_std, g_lstm_pi,
               g_pi_w, g_pi_b, g_log_std, coef, relu, stats)
    critic_half(gemm, x, batch_sizes, h0_vf, c0_vf, ret, old_v, lstm_vf, vf_w, vf_b, g_lstm_vf, g_vf_w, g_vf_b,
                coef, relu, stats)


class FusedMinibatch:
    """:func:`ppo_minibatch` bound to a policy: its parameters and their ``.grad`` as NumPy views.

    Call :meth:`bind` after the parameters or gradients may have been re-pointed (the update does, each
    time it checks its flat views), then call the object per minibatch.
    """

    def __init__(self, policy: RecurrentActorCritic, activation: str, config: Any) -> None:
        if not supports(policy, activation):
            raise ValueError("the fused minibatch needs separate actor and critic LSTMs of one layer "
                             "and relu or tanh MLPs")
        self.policy, self.relu = policy, activation == "relu"
        clip_vf = math.nan if config.clip_range_vf is None else float(config.clip_range_vf)
        self.coef = np.array([config.clip_range, clip_vf, config.ent_coef, config.vf_coef, 1.0,
                              float(config.normalize_advantage)], np.float64)
        self.stats = np.zeros(5, np.float32)
        self.bind()

    def bind(self) -> None:
        pol = self.policy
        assert pol.lstm_critic is not None

        def lstm(m: torch.nn.LSTM, grad: bool) -> tuple[np.ndarray, ...]:
            ps = (m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0, m.bias_hh_l0)
            return tuple(numpy_view(p, grad) for p in ps)

        def mlp(layers: list[torch.nn.Linear], grad: bool) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
            return tuple(numpy_view(m.weight, grad) for m in layers), tuple(numpy_view(m.bias, grad) for m in layers)

        pi, vf = linear_layers(pol.policy_net, pol.action_net), linear_layers(pol.value_net_body, pol.value_net)
        self.params = (lstm(pol.lstm_actor, False), lstm(pol.lstm_critic, False), *mlp(pi, False), *mlp(vf, False),
                       numpy_view(pol.log_std, False))
        self.grads = (lstm(pol.lstm_actor, True), lstm(pol.lstm_critic, True), *mlp(pi, True), *mlp(vf, True),
                      numpy_view(pol.log_std, True))

    def __call__(self, obs: torch.Tensor, state0: RecurrentState, batch_sizes: torch.Tensor, actions: torch.Tensor,
                 old_log_prob: torch.Tensor, advantages: torch.Tensor, returns: torch.Tensor, old_values: torch.Tensor,
                 actor_weight: float) -> np.ndarray:
        """Accumulate the minibatch's gradients into the bound ``.grad`` views; returns the 5 loss
        statistics of :data:`.update.LOSS_KEYS` (float32, reused between calls)."""
        assert state0.vf is not None
        self.coef[4] = actor_weight
        x = obs.contiguous().numpy()
        ppo_minibatch(blas()[x.dtype == np.float64], x, batch_sizes.numpy(), state0.pi[0][0].numpy(),
                      state0.pi[1][0].numpy(), state0.vf[0][0].numpy(), state0.vf[1][0].numpy(),
                      actions.contiguous().numpy(), old_log_prob.contiguous().numpy(),
                      advantages.contiguous().numpy(), returns.contiguous().numpy(), old_values.contiguous().numpy(),
                      *self.params, *self.grads, self.coef, self.relu, self.stats)
        return self.stats


__all__ = ["FusedMinibatch", "NumbaActor", "actor_act", "gather_normalized", "ppo_minibatch", "scratch",
           "student_batch", "student_gradients", "supports"]
