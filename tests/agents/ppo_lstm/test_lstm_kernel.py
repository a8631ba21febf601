"""The numba LSTM (geomagnav.agents.ppo_lstm.lstm_kernel) and the fused PPO minibatch
(geomagnav.agents.ppo_lstm.fused) against torch: outputs and every gradient.

"Equal within 1e-5" is relative to each tensor's largest entry: max |ours - torch| <= 1e-5 max |torch|
in float32 (a weight gradient sums thousands of terms; oneDNN's own float32 sum is ~1e-6 of it from
the float64 one), 1e-12 in float64.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch
from torch.nn.utils.rnn import PackedSequence, pack_padded_sequence

from geomagnav.agents.ppo_lstm import PPOLSTMTrainer, build_sequences
from geomagnav.agents.ppo_lstm.lstm_kernel import blas, lstm, lstm_packed, scipy_blas
from geomagnav.agents.ppo_lstm.toy_envs import PointNavEnv, toy_config

torch.set_num_threads(1)

TOL = {torch.float32: 1e-5, torch.float64: 1e-12}


def assert_near(ours: torch.Tensor, ref: torch.Tensor, dtype: torch.dtype, what: str) -> None:
    scale = float(ref.abs().max())
    err = float((ours - ref).abs().max())
    assert err <= TOL[dtype] * max(scale, 1e-30), f"{what}: max error {err:.3g} of scale {scale:.3g}"


def outputs_and_grads(module: torch.nn.LSTM, x: torch.Tensor, h0: torch.Tensor, c0: torch.Tensor,
                      run: Callable[..., tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]],
                      weights: torch.Tensor) -> dict[str, torch.Tensor]:
    """y, h_n, c_n and the gradients of a random linear function of all three with respect to the
    inputs, both initial states and every weight."""
    m = copy.deepcopy(module)
    leaves = [t.clone().requires_grad_() for t in (x, h0, c0)]
    y, (h, c) = run(m, *leaves)
    ((y * weights).sum() + 1.3 * h.sum() - 0.7 * c.sum()).backward()
    out = {"y": y.detach(), "h_n": h.detach(), "c_n": c.detach()}
    out |= {f"d_{name}": t.grad for name, t in zip(("x", "h0", "c0"), leaves, strict=True)}
    return out | {f"d_{name}": p.grad for name, p in m.named_parameters()}


@pytest.mark.parametrize(("dtype", "steps", "seqs", "layers"), [
    (torch.float32, 64, 12, 1), (torch.float32, 400, 64, 1), (torch.float32, 30, 5, 2),
    (torch.float64, 64, 12, 1), (torch.float64, 30, 5, 2)])
def test_packed_lstm_equals_nn_lstm(dtype: torch.dtype, steps: int, seqs: int, layers: int) -> None:
    # the PPO minibatch (64 steps, a dozen sequences cut at episode starts), the DAgger batch (64 whole
    # episodes up to 400 steps), and a stacked LSTM; sequences of random lengths, packed
    g = torch.Generator().manual_seed(steps + seqs)
    module = torch.nn.LSTM(14, 64, num_layers=layers).to(dtype)
    lengths = torch.randint(1, steps + 1, (seqs,), generator=g).sort(descending=True).values
    lengths[0] = steps
    x = torch.randn(steps, seqs, 14, generator=g, dtype=dtype)
    h0, c0 = (0.5 * torch.randn(layers, seqs, 64, generator=g, dtype=dtype) for _ in range(2))
    packed = pack_padded_sequence(x, lengths)
    weights = torch.randn(packed.data.shape[0], 64, generator=g, dtype=dtype)

    def theirs(m: torch.nn.LSTM, data: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> Any:
        out, state = m(PackedSequence(data, packed.batch_sizes), (h, c))
        return out.data, state

    def ours(m: torch.nn.LSTM, data: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> Any:
        return lstm_packed(m, data, packed.batch_sizes, (h, c))

    ref = outputs_and_grads(module, packed.data, h0, c0, theirs, weights)
    got = outputs_and_grads(module, packed.data, h0, c0, ours, weights)
    assert ref.keys() == got.keys() and len(ref) == 6 + 4 * layers
    for name in ref:
        assert_near(got[name], ref[name], dtype, name)


def test_full_length_lstm_equals_nn_lstm_with_either_blas() -> None:
    g = torch.Generator().manual_seed(0)
    module = torch.nn.LSTM(14, 64)
    x = torch.randn(64, 8, 14, generator=g)
    h0, c0 = (0.5 * torch.randn(1, 8, 64, generator=g) for _ in range(2))
    weights = torch.randn(64, 8, 64, generator=g)
    ref = outputs_and_grads(module, x, h0, c0, lambda m, a, h, c: m(a, (h, c)), weights)
    got = outputs_and_grads(module, x, h0, c0, lambda m, a, h, c: lstm(m, a, (h, c)), weights)
    for name in ref:
        assert_near(got[name], ref[name], torch.float32, name)
    # SciPy's BLAS, the fallback where torch's library has no MKL
    try:
        blas.cache_clear()
        import geomagnav.agents.ppo_lstm.lstm_kernel as kernel

        kernel_blas = kernel.blas
        kernel.blas = scipy_blas  # type: ignore[assignment]
        got = outputs_and_grads(module, x, h0, c0, lambda m, a, h, c: lstm(m, a, (h, c)), weights)
    finally:
        kernel.blas = kernel_blas  # type: ignore[assignment]
    for name in ref:
        assert_near(got[name], ref[name], torch.float32, name)


# ------------------------------------------------------------------------------- fused minibatch
def torch_minibatch(tr: PPOLSTMTrainer, args: tuple[Any, ...], actor_weight: float) -> list[float]:
    """update.run's loss on the torch graph (numba LSTMs, torch heads), backward into the flat gradient."""
    obs, state0, batch_sizes, act, old_logp, adv, ret, old_v = args
    cfg, pol = tr.config, tr.policy
    mean, values = pol.evaluate_packed(obs, state0, batch_sizes)
    logp = pol.log_prob(mean, act)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    log_ratio = logp - old_logp
    ratio = torch.exp(log_ratio)
    pg = -torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - cfg.clip_range, 1 + cfg.clip_range)).mean()
    if cfg.clip_range_vf is not None:
        values = old_v + torch.clamp(values - old_v, -cfg.clip_range_vf, cfg.clip_range_vf)
    v_loss = (ret - values).square().mean()
    ent = -pol.entropy()
    (actor_weight * (pg + cfg.ent_coef * ent) + cfg.vf_coef * v_loss).backward()
    return [pg.item(), v_loss.item(), ent.item(), ((ratio - 1) - log_ratio).mean().item(),
            ((ratio - 1).abs() > cfg.clip_range).float().mean().item()]


@pytest.mark.parametrize(("layout", "actor_weight"), [
    (dict(), 1.0), (dict(activation="tanh", clip_range_vf=0.05, net_arch_pi=[16, 8], net_arch_vf=[]), 1.0),
    (dict(), 0.0)])
def test_fused_minibatch_equals_the_torch_graph(layout: dict[str, Any], actor_weight: float) -> None:
    cfg = toy_config(**layout)
    tr = PPOLSTMTrainer(PointNavEnv(cfg.num_envs, max_steps=7, seed=0), cfg)
    tr.rollout.start(cfg.seed)
    tr._collect_rollout()
    tr._collect_rollout()  # sequences that start mid-episode from stored states
    buf, up = tr.rollout.buffer, tr.update
    assert up.fused is not None
    with torch.no_grad():  # away from the rollout's policy, so that ratios are clipped on both sides
        up.flat_param.add_(0.05 * torch.randn(up.flat_param.shape, generator=torch.Generator().manual_seed(1)))
    mb = up.minibatches(*build_sequences(buf.episode_start, cfg.bptt_len))[0]
    v, n, a = mb[3], cfg.n_steps, buf.actions.shape[-1]
    args = (buf.obs.reshape(n, -1)[v], buf.stored_states(mb[2]), mb[1].sum(1), buf.actions.reshape(n, a)[v],
            buf.log_probs.reshape(n)[v], buf.advantages.reshape(n)[v], buf.returns.reshape(n)[v],
            buf.values.reshape(n)[v])
    grad = up.check_flat_views()
    grad.zero_()
    up.fused.bind()
    stats = up.fused(*args, actor_weight).copy()
    fused = grad.clone()
    grad.zero_()
    ref = torch_minibatch(tr, args, actor_weight)
    assert 0.0 < ref[4] < 1.0  # some ratios clipped, some not
    # the float32 losses by two implementations: the module's 1e-5 relative; atol for the KL, near 0
    np.testing.assert_allclose(stats, ref, rtol=1e-5, atol=1e-7)
    for (name, _), (off, k) in zip(tr.policy.named_parameters(), up.param_views, strict=True):
        assert_near(fused[off:off + k], grad[off:off + k], torch.float32, name)
    if actor_weight == 0.0:
        assert not fused[up.param_views[0][0]:up.param_views[0][0] + up.param_views[0][1]].any()  # log_std
