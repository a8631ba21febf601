"""One PPO minibatch (forward, loss, backward) of the default network in one numba call.

With the LSTMs in numba (:mod:`.lstm_kernel`), what is left of a minibatch in torch is some 150
small operations (the actor and critic MLPs, the Gaussian log-density, the clipped surrogate, the
value loss, and their backward), each costing ~10–20 µs of dispatch for a few µs of arithmetic: as
much time as the two LSTMs. Here they are written out once, forward and backward by hand, around
the same LSTM layer kernels, with BLAS GEMMs for every matrix product; gradients are accumulated
into the parameters' ``.grad`` views of the update's flat gradient, so the optimizer step is
unchanged. The numbers are those of the torch graph up to float rounding (tested against it).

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

from .lstm_kernel import _JIT, _tanh, blas, gemm_rm, layer_backward, layer_forward, scratch
from .policy import RecurrentActorCritic, RecurrentState

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def supports(policy: RecurrentActorCritic, activation: str) -> bool:
    """Whether :class:`FusedMinibatch` computes ``policy``'s update."""
    return policy.has_critic_lstm and not policy.shared_lstm and policy.n_layers == 1 and activation in ("relu", "tanh")


@numba.njit(**_JIT)
def _mlp_forward(gemm: Any, x: np.ndarray, ws: Any, bs: Any, relu: bool, iw: np.ndarray,
                 fw: np.ndarray) -> list[np.ndarray]:
    """Linear layers ``ws`` / ``bs`` on x (M, ·), activated but the last; returns every layer's output."""
    n_m = x.shape[0]
    outs = []
    z = x
    for k in range(len(ws)):
        w, b = ws[k], bs[k]
        n_out, n_in = w.shape
        out = np.empty((n_m, n_out), x.dtype)
        for r in range(n_m):
            out[r] = b
        gemm_rm(gemm, 0, 1, n_m, n_out, n_in, 1.0, z, n_in, w, n_in, 1.0, out, n_out, iw, fw)
        if k < len(ws) - 1:
            for r in range(n_m):
                o = out[r]
                if relu:
                    for j in range(n_out):
                        o[j] = max(o[j], 0.0)
                else:
                    for j in range(n_out):
                        o[j] = _tanh(o[j])
        outs.append(out)
        z = out
    return outs


@numba.njit(**_JIT)
def _mlp_backward(gemm: Any, x: np.ndarray, ws: Any, outs: list[np.ndarray], d_out: np.ndarray, gws: Any, gbs: Any,
                  relu: bool, iw: np.ndarray, fw: np.ndarray) -> np.ndarray:
    """Backward of :func:`_mlp_forward` from d_out (M, out): accumulates into ``gws`` / ``gbs`` and
    returns the gradient of x."""
    n_m = x.shape[0]
    dz = d_out
    for k in range(len(ws) - 1, -1, -1):
        w = ws[k]
        n_out, n_in = w.shape
        if k < len(ws) - 1:
            z = outs[k]
            for r in range(n_m):
                dr, zr = dz[r], z[r]
                if relu:
                    for j in range(n_out):
                        dr[j] = dr[j] if zr[j] > 0.0 else 0.0
                else:
                    for j in range(n_out):
                        dr[j] = dr[j] * (1.0 - zr[j] * zr[j])
        z_in = outs[k - 1] if k > 0 else x
        gemm_rm(gemm, 1, 0, n_out, n_in, n_m, 1.0, dz, n_out, z_in, n_in, 1.0, gws[k], n_in, iw, fw)
        db = np.zeros(n_out, np.float64)
        for r in range(n_m):
            for j in range(n_out):
                db[j] += dz[r, j]
        gb = gbs[k]
        for j in range(n_out):
            gb[j] += db[j]
        d_in = np.empty((n_m, n_in), x.dtype)
        gemm_rm(gemm, 0, 0, n_m, n_in, n_out, 1.0, dz, n_out, w, n_in, 0.0, d_in, n_in, iw, fw)
        dz = d_in
    return dz


@numba.njit(**_JIT)
def _lstm_forward(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, h0: np.ndarray, c0: np.ndarray, p: Any,
                  iw: np.ndarray, fw: np.ndarray) -> tuple[np.ndarray, ...]:
    n_m = x.shape[0]
    n_g, n_h = p[1].shape
    h, c = h0.copy(), c0.copy()
    gates = np.empty((n_m, n_g), x.dtype)
    y, cs, tcs, h_prev = (np.empty((n_m, n_h), x.dtype), np.empty((n_m, n_h), x.dtype),
                          np.empty((n_m, n_h), x.dtype), np.empty((n_m, n_h), x.dtype))
    layer_forward(gemm, x, batch_sizes, h, c, p[0], p[1], p[2], p[3], gates, y, cs, tcs, h_prev, iw, fw)
    return y, gates, cs, tcs, h_prev


@numba.njit(**_JIT)
def _lstm_backward(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, c0: np.ndarray, p: Any, g: Any,
                   saved: tuple[np.ndarray, ...], dy: np.ndarray, iw: np.ndarray, fw: np.ndarray) -> None:
    _, gates, cs, tcs, h_prev = saved
    n_b, n_h = c0.shape
    dh, dc = np.zeros((n_b, n_h), x.dtype), np.zeros((n_b, n_h), x.dtype)
    dg = np.empty_like(gates)
    layer_backward(gemm, x, batch_sizes, c0, p[0], p[1], gates, cs, tcs, h_prev, dy, dh, dc, dg,
                   np.empty((0, x.shape[1]), x.dtype), g[0], g[1], g[2], g[3], 1.0, iw, fw)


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
    saved = _lstm_forward(gemm, x, batch_sizes, h0, c0, lstm_p, iw, fw)
    outs = _mlp_forward(gemm, saved[0], ws, bs, relu, iw, fw)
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
    dy = _mlp_backward(gemm, saved[0], ws, outs, d_mean, g_ws, g_bs, relu, iw, fw)
    _lstm_backward(gemm, x, batch_sizes, c0, lstm_p, g_lstm, saved, dy, iw, fw)


@numba.njit(**_JIT)
def critic_half(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, h0: np.ndarray, c0: np.ndarray,
                ret: np.ndarray, old_v: np.ndarray, lstm_p: Any, ws: Any, bs: Any, g_lstm: Any, g_ws: Any, g_bs: Any,
                coef: np.ndarray, relu: bool, stats: np.ndarray) -> None:
    """The critic's part of :func:`ppo_minibatch`: vf_coef times the value loss, its gradient, stat 1."""
    iw, fw = np.zeros(8, np.int32), np.zeros(2, x.dtype)
    n_m = ret.shape[0]
    clip_vf, vf_coef = coef[1], coef[3]
    saved = _lstm_forward(gemm, x, batch_sizes, h0, c0, lstm_p, iw, fw)
    outs = _mlp_forward(gemm, saved[0], ws, bs, relu, iw, fw)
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
    dy = _mlp_backward(gemm, saved[0], ws, outs, d_value, g_ws, g_bs, relu, iw, fw)
    _lstm_backward(gemm, x, batch_sizes, c0, lstm_p, g_lstm, saved, dy, iw, fw)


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
    saved = _lstm_forward(gemm, x, batch_sizes, h0, h0, lstm_p, iw, fw)
    outs = _mlp_forward(gemm, saved[0], ws, bs, relu, iw, fw)
    mean = outs[len(outs) - 1]
    d_mean = np.empty((n_m, n_a), x.dtype)
    loss = 0.0
    for i in range(n_m):
        for a in range(n_a):
            e = float(mean[i, a]) - float(y[i, a])
            loss += e * e
            d_mean[i, a] = 2.0 * e / n_m
    dy = _mlp_backward(gemm, saved[0], ws, outs, d_mean, g_ws, g_bs, relu, iw, fw)
    _lstm_backward(gemm, x, batch_sizes, h0, lstm_p, g_lstm, saved, dy, iw, fw)
    return loss / n_m


def _layers(seq: torch.nn.Sequential, head: torch.nn.Linear) -> list[torch.nn.Linear]:
    return [m for m in seq if isinstance(m, torch.nn.Linear)] + [head]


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
            return tuple(_view(p, grad) for p in ps)

        def mlp(layers: list[torch.nn.Linear], grad: bool) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
            return tuple(_view(m.weight, grad) for m in layers), tuple(_view(m.bias, grad) for m in layers)

        pi, vf = _layers(pol.policy_net, pol.action_net), _layers(pol.value_net_body, pol.value_net)
        self.params = (lstm(pol.lstm_actor, False), lstm(pol.lstm_critic, False), *mlp(pi, False), *mlp(vf, False),
                       _view(pol.log_std, False))
        self.grads = (lstm(pol.lstm_actor, True), lstm(pol.lstm_critic, True), *mlp(pi, True), *mlp(vf, True),
                      _view(pol.log_std, True))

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


def student_gradients(policy: RecurrentActorCritic, activation: str, x: torch.Tensor, batch_sizes: torch.Tensor,
                      y: torch.Tensor) -> float:
    """:func:`student_batch` for ``policy``'s actor (one LSTM layer, relu or tanh): accumulates into
    the actor parameters' ``.grad`` (created, zero, where None) and returns the loss."""
    actor = [*policy.lstm_actor.parameters(), *policy.policy_net.parameters(), *policy.action_net.parameters()]
    for p in actor:
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    m, layers = policy.lstm_actor, _layers(policy.policy_net, policy.action_net)
    lstm_p = tuple(_view(p, False) for p in (m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0, m.bias_hh_l0))
    lstm_g = tuple(_view(p, True) for p in (m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0, m.bias_hh_l0))
    xn = x.contiguous().numpy()
    ws, bs = tuple(_view(k.weight, False) for k in layers), tuple(_view(k.bias, False) for k in layers)
    g_ws, g_bs = tuple(_view(k.weight, True) for k in layers), tuple(_view(k.bias, True) for k in layers)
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
    outs = _mlp_forward(gemm, y, ws, bs, relu, iw, fw)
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
        m, layers = pol.lstm_actor, _layers(pol.policy_net, pol.action_net)
        self.lstm = tuple(_view(p, False) for p in (m.weight_ih_l0, m.weight_hh_l0, m.bias_ih_l0, m.bias_hh_l0))
        self.ws = tuple(_view(k.weight, False) for k in layers)
        self.bs = tuple(_view(k.bias, False) for k in layers)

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


def _view(p: torch.Tensor, grad: bool) -> np.ndarray:
    t = p.grad if grad else p
    assert t is not None and t.is_contiguous()
    return t.detach().numpy()


__all__ = ["FusedMinibatch", "NumbaActor", "actor_act", "gather_normalized", "ppo_minibatch", "scratch",
           "student_batch", "student_gradients", "supports"]
