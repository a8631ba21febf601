"""The PPO update: clipped surrogate + value MSE + entropy over minibatches of whole sequences,
global gradient clipping, fused Adam (eps from the config) on one flat parameter tensor.

The update never loops over time steps in Python. Each env's rollout is cut into sequences at
episode starts (and every ``bptt_len`` steps), so an episode start can only be a sequence's first
step, whose state is the stored one (zero there); a minibatch of padded sequences then goes through
each LSTM in one ``nn.LSTM`` call (oneDNN's fused RNN kernel on CPU). Minibatches are drawn by
shuffling sequences, concatenating them and cutting every ``batch_size`` samples, so each holds
exactly ``batch_size`` samples; a sequence cut there continues in another minibatch from the LSTM
state stored at that step during the rollout (sb3-contrib does the same at its minibatch cuts).
Advantages are normalized per minibatch. Log-probs of the first epoch equal the rollout's.
"""

from __future__ import annotations

import numpy as np
import torch

from .config import PPOLSTMConfig
from .fused import FusedMinibatch, supports
from .policy import RecurrentActorCritic
from .rollout import RolloutBuffer

#: Names of the loss means :meth:`PPOUpdate.run` returns, in order.
LOSS_KEYS = ("policy_loss", "value_loss", "entropy_loss", "approx_kl", "clip_fraction")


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


def flat_grad_of(flat: torch.nn.Parameter) -> torch.Tensor:
    grad = flat.grad
    assert grad is not None
    return grad


def flatten_parameters(module: torch.nn.Module) -> tuple[torch.nn.Parameter, list[tuple[int, int]]]:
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


class PPOUpdate:
    """The gradient step of PPO-LSTM on ``policy``: owns the flat parameter and its Adam optimizer."""

    def __init__(self, policy: RecurrentActorCritic, config: PPOLSTMConfig) -> None:
        self.policy, self.config = policy, config
        # All parameters (and their gradients) live in one flat tensor, so Adam, the gradient norm
        # and zeroing are one kernel each instead of one per parameter tensor (21 here): Adam's
        # default per-tensor loop cost 590 us per step, fused Adam on one tensor ~60 us.
        self.flat_param, self.param_views = flatten_parameters(policy)
        self.optimizer = torch.optim.Adam([self.flat_param], lr=config.learning_rate, eps=config.adam_eps,
                                          fused=True)
        #: minibatches go through the LSTMs packed (the numba kernel) rather than padded (nn.LSTM)
        self.packed = config.lstm_kernel == "numba"
        #: the whole minibatch in one numba call where the layout allows (fused.py), else None
        self.fused = FusedMinibatch(policy, config.activation, config) \
            if self.packed and supports(policy, config.activation) else None

    def set_learning_rate(self, lr: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def minibatches(self, seq_env: np.ndarray, seq_start: np.ndarray,
                    seq_len: np.ndarray) -> list[tuple[torch.Tensor, ...]]:
        """One epoch's minibatches: ``(flat_idx (L, S), valid (L, S), start_flat (S,), valid_flat (M,))``.

        ``flat`` indexes the (T*N) time-major flattened rollout: ``t * N + env``. Draws the shuffle
        from torch's global RNG. With the numba kernel a minibatch's sequences are ordered longest
        first, so that ``valid_flat`` (time-major) is their packed layout.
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
            if self.packed:  # longest first: valid_flat is then the packed layout of the numba kernel
                by_len = np.argsort(-p_len, kind="stable")
                p_len, p_t0, p_env = p_len[by_len], p_t0[by_len], p_env[by_len]
            steps = np.arange(int(p_len.max()))[:, None]
            valid = steps < p_len[None, :]
            tt = np.where(valid, p_t0[None, :] + steps, p_t0[None, :])
            flat = tt * n_envs + p_env[None, :]
            out.append((torch.from_numpy(flat), torch.from_numpy(valid),
                        torch.from_numpy(p_t0 * n_envs + p_env), torch.from_numpy(flat[valid])))
        return out

    def check_flat_views(self) -> torch.Tensor:
        """The flat gradient, after checking that every parameter and its ``.grad`` still view
        the flat tensors (someone calling ``policy.zero_grad()`` would silently detach them)."""
        flat_grad = self.flat_param.grad
        assert flat_grad is not None
        for p, (off, n) in zip(self.policy.parameters(), self.param_views, strict=True):
            if p.data_ptr() != self.flat_param[off:].data_ptr():
                raise RuntimeError("policy parameters were reallocated; build a new trainer")
            if p.grad is None or p.grad.data_ptr() != flat_grad[off:].data_ptr():
                p.grad = flat_grad[off:off + n].view_as(p)
        return flat_grad

    def evaluate_minibatch(self, buf: RolloutBuffer,
                           mb: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        """Gaussian means (M, act_dim) and values (M,) of a minibatch from :meth:`minibatches`,
        in the order of its ``valid_flat`` indices."""
        flat, valid, flat0, vflat = mb
        obs_f = buf.obs.reshape(self.config.n_steps, buf.obs.shape[-1])
        if self.packed:
            return self.policy.evaluate_packed(obs_f[vflat], buf.stored_states(flat0), valid.sum(1))
        return self.policy.evaluate_sequences(obs_f[flat], buf.stored_states(flat0), valid)

    def _clip_and_step(self, flat_grad: torch.Tensor) -> None:
        # = torch.nn.utils.clip_grad_norm_ over all parameters
        norm = torch.linalg.vector_norm(flat_grad)
        flat_grad.mul_(torch.clamp(self.config.max_grad_norm / (norm + 1e-6), max=1.0))
        self._adam_step()

    def _adam_step(self) -> None:
        """``self.optimizer.step()``, the same kernel on the same state (bit-identical, tested) without
        the ~0.12 ms of Python around it (~5 % of a minibatch): the step count, then fused Adam."""
        state = self.optimizer.state.get(self.flat_param)
        group = self.optimizer.param_groups[0]
        if not state or group["amsgrad"] or group["maximize"] or group["weight_decay"] or not group["fused"]:
            self.optimizer.step()  # the first step creates the state
            return
        torch._foreach_add_([state["step"]], 1)
        torch._fused_adam_([self.flat_param], [flat_grad_of(self.flat_param)], [state["exp_avg"]],
                           [state["exp_avg_sq"]], [], [state["step"]], amsgrad=False, lr=group["lr"],
                           beta1=group["betas"][0], beta2=group["betas"][1], weight_decay=0.0, eps=group["eps"],
                           maximize=False, grad_scale=None, found_inf=None)

    def run(self, buf: RolloutBuffer, actor_weight: float) -> tuple[dict[str, float], int]:
        """``n_epochs`` passes over the rollout in ``buf`` (fewer when ``target_kl`` stops them).

        ``actor_weight``: 0 leaves the policy loss and entropy bonus out (only the critic learns),
        1 is PPO. Returns the means of :data:`LOSS_KEYS` over the minibatches and the epochs done.
        """
        cfg, policy = self.config, self.policy
        n_total, act_dim = cfg.n_steps, buf.actions.shape[-1]
        act_f = buf.actions.reshape(n_total, act_dim)
        logp_f = buf.log_probs.reshape(n_total)
        val_f = buf.values.reshape(n_total)
        adv_f = buf.advantages.reshape(n_total)
        ret_f = buf.returns.reshape(n_total)
        seq_env, seq_start, seq_len = build_sequences(buf.episode_start, cfg.bptt_len)
        flat_grad = self.check_flat_views()
        if self.fused is not None:
            self.fused.bind()
        obs_f = buf.obs.reshape(n_total, buf.obs.shape[-1])
        sums = torch.zeros(5)  # policy, value, entropy loss, approx_kl, clip_fraction
        n_mb = 0
        epochs_done = 0
        for _epoch in range(cfg.n_epochs):
            stop = False
            for mb in self.minibatches(seq_env, seq_start, seq_len):
                vflat = mb[3]
                if self.fused is not None:  # forward, losses and backward in one call
                    flat_grad.zero_()
                    stats = self.fused(obs_f[vflat], buf.stored_states(mb[2]), mb[1].sum(1), act_f[vflat],
                                       logp_f[vflat], adv_f[vflat], ret_f[vflat], val_f[vflat], actor_weight)
                    sums += torch.from_numpy(stats)
                    n_mb += 1
                    if cfg.target_kl is not None and float(stats[3]) > 1.5 * cfg.target_kl:
                        stop = True
                        break
                    self._clip_and_step(flat_grad)
                    continue
                mean, values = self.evaluate_minibatch(buf, mb)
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
                self._clip_and_step(flat_grad)
            epochs_done += 1
            if stop:
                break
        means = (sums / max(n_mb, 1)).tolist()
        return dict(zip(LOSS_KEYS, means, strict=True)), epochs_done
