"""The recurrent actor-critic: LSTM(s) + actor/critic MLPs + state-independent log std.

Layout is sb3-contrib's ``RecurrentActorCriticPolicy`` (so that comparisons with it are fair):
observation -> ``lstm_actor`` -> MLP ``net_arch_pi`` -> ``action_net`` (Gaussian mean), and
observation -> ``lstm_critic`` -> MLP ``net_arch_vf`` -> ``value_net``. With ``shared_lstm`` the critic
reads a *detached* copy of the actor LSTM output; with neither a shared nor a critic LSTM the
critic gets ``Linear(obs_dim, lstm_hidden_size)`` (no activation), both as in sb3-contrib.

Shapes: LSTM states are ``(n_layers, batch, hidden)`` tensors; a :class:`RecurrentState` holds
``pi = (h, c)`` and ``vf = (h, c)`` (``vf`` is ``None`` when the critic has no LSTM of its own).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import nn

from .config import PPOLSTMConfig
from .lstm_kernel import lstm_packed

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)

LSTMState = tuple[torch.Tensor, torch.Tensor]


class RecurrentState(NamedTuple):
    """Hidden states carried between steps: actor ``(h, c)`` and critic ``(h, c)`` or ``None``."""

    pi: LSTMState
    vf: LSTMState | None


def _mlp(in_dim: int, widths: list[int], activation: type[nn.Module]) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    for w in widths:
        layers += [nn.Linear(in_dim, w), activation()]
        in_dim = w
    return nn.Sequential(*layers), in_dim


def _lstm_step(lstm: nn.LSTM, x: torch.Tensor, state: LSTMState) -> tuple[torch.Tensor, LSTMState]:
    """One time step of ``lstm`` for a batch: x (B, in) -> (output (B, hidden), new state).

    Same math as ``lstm(x[None], state)``, but ``torch.lstm_cell`` per layer: measured 34 us
    against 76 us for a length-1 ``nn.LSTM`` call (oneDNN's set-up dominates one step).
    Outputs agree with the sequence call to ~1e-7.
    """
    h, c = state
    hs: list[torch.Tensor] = []
    cs: list[torch.Tensor] = []
    inp = x
    for k in range(lstm.num_layers):
        hk, ck = torch.lstm_cell(inp, (h[k], c[k]), getattr(lstm, f"weight_ih_l{k}"),
                                 getattr(lstm, f"weight_hh_l{k}"), getattr(lstm, f"bias_ih_l{k}"),
                                 getattr(lstm, f"bias_hh_l{k}"))
        hs.append(hk)
        cs.append(ck)
        inp = hk
    return inp, (torch.stack(hs), torch.stack(cs))


def _reset(state: LSTMState, episode_start: torch.Tensor) -> LSTMState:
    """Zero the states of batch rows whose episode starts now. ``episode_start``: (B,) bool."""
    keep = (~episode_start).to(state[0].dtype).view(1, -1, 1)
    return state[0] * keep, state[1] * keep


class RecurrentActorCritic(nn.Module):
    """Gaussian recurrent policy and value function.

    Args:
        obs_dim: observation size (normalized observations go in).
        act_dim: action size; the Gaussian is over unbounded actions (clipping is the caller's).
        cfg: architecture fields of :class:`PPOLSTMConfig` are used.
    """

    def __init__(self, obs_dim: int, act_dim: int, cfg: PPOLSTMConfig) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.hidden_size = cfg.lstm_hidden_size
        self.n_layers = cfg.n_lstm_layers
        self.shared_lstm = cfg.shared_lstm
        act_cls: type[nn.Module] = {"relu": nn.ReLU, "tanh": nn.Tanh}[cfg.activation]

        self.lstm_actor = nn.LSTM(self.obs_dim, self.hidden_size, num_layers=self.n_layers)
        self.lstm_critic: nn.LSTM | None = None
        self.critic: nn.Linear | None = None
        if cfg.enable_critic_lstm:
            self.lstm_critic = nn.LSTM(self.obs_dim, self.hidden_size, num_layers=self.n_layers)
        elif not cfg.shared_lstm:
            self.critic = nn.Linear(self.obs_dim, self.hidden_size)

        self.policy_net, pi_out = _mlp(self.hidden_size, list(cfg.net_arch_pi), act_cls)
        self.value_net_body, vf_out = _mlp(self.hidden_size, list(cfg.net_arch_vf), act_cls)
        self.action_net = nn.Linear(pi_out, self.act_dim)
        self.value_net = nn.Linear(vf_out, 1)
        self.log_std = nn.Parameter(torch.full((self.act_dim,), float(cfg.log_std_init)))

        if cfg.ortho_init:
            # SB3's ActorCriticPolicy gains; like sb3-contrib the LSTMs keep torch's default init.
            for module, gain in ((self.policy_net, math.sqrt(2)), (self.value_net_body, math.sqrt(2)),
                                 (self.action_net, 0.01), (self.value_net, 1.0)):
                for m in module.modules():
                    if isinstance(m, nn.Linear):
                        nn.init.orthogonal_(m.weight, gain=gain)
                        nn.init.zeros_(m.bias)

    # ------------------------------------------------------------------------- states
    @property
    def has_critic_lstm(self) -> bool:
        return self.lstm_critic is not None

    def initial_state(self, batch: int) -> RecurrentState:
        """Zero states for ``batch`` sequences."""
        shape = (self.n_layers, batch, self.hidden_size)
        pi = (torch.zeros(shape), torch.zeros(shape))
        vf = (torch.zeros(shape), torch.zeros(shape)) if self.has_critic_lstm else None
        return RecurrentState(pi, vf)

    def reset_state(self, state: RecurrentState, episode_start: torch.Tensor) -> RecurrentState:
        """Zero the rows of ``state`` where ``episode_start`` (B,) bool is true."""
        vf = _reset(state.vf, episode_start) if state.vf is not None else None
        return RecurrentState(_reset(state.pi, episode_start), vf)

    # ------------------------------------------------------------------------- heads
    def _value_from_latent(self, latent_vf: torch.Tensor) -> torch.Tensor:
        return self.value_net(self.value_net_body(latent_vf)).squeeze(-1)

    def _critic_latent(self, obs: torch.Tensor, latent_pi: torch.Tensor,
                       vf_out: torch.Tensor | None) -> torch.Tensor:
        if vf_out is not None:
            return vf_out
        if self.shared_lstm:
            return latent_pi.detach()  # sb3-contrib: the value loss does not train a shared LSTM
        assert self.critic is not None
        return self.critic(obs)

    # ------------------------------------------------------------------------- one step
    def step(self, obs: torch.Tensor, state: RecurrentState,
             episode_start: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, RecurrentState]:
        """One time step for B envs (rollouts, evaluation).

        Args:
            obs: (B, obs_dim) normalized observations.
            state: states from the previous step (before any reset).
            episode_start: (B,) bool; rows where it is true start from a zero state.

        Returns:
            ``(mean (B, act_dim), value (B,), new_state)``; call under ``torch.inference_mode``
            when no gradient is needed.
        """
        state = self.reset_state(state, episode_start)
        return self.step_from(obs, state)

    def step_from(self, obs: torch.Tensor,
                  state: RecurrentState) -> tuple[torch.Tensor, torch.Tensor, RecurrentState]:
        """Like :meth:`step` with ``state`` already reset where episodes start."""
        latent_pi, st_pi = _lstm_step(self.lstm_actor, obs, state.pi)
        out_vf: torch.Tensor | None = None
        st_vf = None
        if self.lstm_critic is not None:
            assert state.vf is not None
            out_vf, st_vf = _lstm_step(self.lstm_critic, obs, state.vf)
        mean = self.action_net(self.policy_net(latent_pi))
        value = self._value_from_latent(self._critic_latent(obs, latent_pi, out_vf))
        return mean, value, RecurrentState(st_pi, st_vf)

    def actor_step(self, obs: torch.Tensor, state: LSTMState,
                   episode_start: torch.Tensor) -> tuple[torch.Tensor, LSTMState]:
        """Actor only (what :meth:`predict` needs): ``(mean (B, act_dim), new actor state)``."""
        out, st = _lstm_step(self.lstm_actor, obs, _reset(state, episode_start))
        return self.action_net(self.policy_net(out)), st

    def value_from(self, obs: torch.Tensor, state: RecurrentState) -> torch.Tensor:
        """Critic value (B,) of ``obs`` (B, obs_dim) continuing from ``state`` (no reset).

        Used to bootstrap truncated episodes from ``final_obs`` with the pre-reset state.
        """
        if self.lstm_critic is not None:
            assert state.vf is not None
            return self._value_from_latent(_lstm_step(self.lstm_critic, obs, state.vf)[0])
        if self.shared_lstm:
            return self._value_from_latent(_lstm_step(self.lstm_actor, obs, state.pi)[0])
        assert self.critic is not None
        return self._value_from_latent(self.critic(obs))

    # ------------------------------------------------------------------------- sequences
    def evaluate_sequences(self, obs: torch.Tensor, state0: RecurrentState,
                           valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Run S right-padded sequences with one ``nn.LSTM`` call per LSTM.

        The sequences must not cross an episode start after their first step (the trainer cuts
        them there); ``state0`` is their state at step 0 (zero at an episode start, the state
        stored during the rollout otherwise). Padding sits after the valid steps, so it cannot
        change them (the LSTM is causal).

        Args:
            obs: (L, S, obs_dim) normalized observations, time-major.
            state0: initial states, each tensor (n_layers, S, hidden).
            valid: (L, S) bool, true on real steps.

        Returns:
            ``(mean (M, act_dim), value (M,))`` for the M valid steps in ``valid``'s row-major
            (time-major) order.
        """
        n_rows = valid.numel()
        # one nonzero() for all selections (boolean indexing would repeat it per tensor)
        pos = valid.reshape(n_rows).nonzero().squeeze(1)
        out_pi, _ = self.lstm_actor(obs, state0.pi)
        latent_pi = out_pi.reshape(n_rows, -1).index_select(0, pos)
        out_vf: torch.Tensor | None = None
        if self.lstm_critic is not None:
            assert state0.vf is not None
            y, _ = self.lstm_critic(obs, state0.vf)
            out_vf = y.reshape(n_rows, -1).index_select(0, pos)
        obs_valid = obs.reshape(n_rows, -1).index_select(0, pos) if out_vf is None and not self.shared_lstm else obs
        mean = self.action_net(self.policy_net(latent_pi))
        value = self._value_from_latent(self._critic_latent(obs_valid, latent_pi, out_vf))
        return mean, value

    def evaluate_packed(self, obs: torch.Tensor, state0: RecurrentState,
                        batch_sizes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`evaluate_sequences` for packed sequences, by the numba kernel (:mod:`.lstm_kernel`).

        Args:
            obs: (M, obs_dim) the valid steps of S sequences ordered longest first, time-major
                (``PackedSequence.data``).
            state0: their initial states, each tensor (n_layers, S, hidden), in the same order.
            batch_sizes: (L,) int64, sequences running at each step.

        Returns:
            ``(mean (M, act_dim), value (M,))`` in ``obs``'s order.
        """
        latent_pi, _ = lstm_packed(self.lstm_actor, obs, batch_sizes, state0.pi)
        out_vf: torch.Tensor | None = None
        if self.lstm_critic is not None:
            assert state0.vf is not None
            out_vf, _ = lstm_packed(self.lstm_critic, obs, batch_sizes, state0.vf)
        mean = self.action_net(self.policy_net(latent_pi))
        value = self._value_from_latent(self._critic_latent(obs, latent_pi, out_vf))
        return mean, value

    # ------------------------------------------------------------------------- Gaussian
    def log_prob(self, mean: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Log density (B,) of unclipped ``actions`` (B, act_dim) under N(mean, exp(log_std)^2)."""
        z = (actions - mean) * torch.exp(-self.log_std)
        return -0.5 * z.square().sum(-1) - (self.log_std.sum() + self.act_dim * _LOG_SQRT_2PI)

    def entropy(self) -> torch.Tensor:
        """Entropy (scalar) of the diagonal Gaussian; it does not depend on the state."""
        return self.log_std.sum() + self.act_dim * (0.5 + _LOG_SQRT_2PI)
