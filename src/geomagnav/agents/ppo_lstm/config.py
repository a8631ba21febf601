"""Hyperparameters of the recurrent PPO trainer, with the paper's Table 1 values as defaults.

The PPO settings it shares with the memoryless trainer (and their Table 1 defaults) are
:class:`~geomagnav.agents.hyperparameters.PPOHyperparameters`; this adds the LSTM, the update's
refinements, observation normalization and the run's threads and checkpoints. The YAML file groups
the keys into the sections of :data:`SECTIONS` (``configs/ppo_lstm.yaml``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from geomagnav.agents.hyperparameters import PPOHyperparameters, section_field

#: Implementations of the update's sequence LSTM (``PPOLSTMConfig.lstm_kernel``).
LSTM_KERNELS = ("numba", "onednn")

#: Order of the YAML sections, and what each one holds.
SECTIONS: dict[str, str] = {
    "policy": "network architecture (sb3-contrib RecurrentActorCriticPolicy layout)",
    "ppo": "PPO / GAE update (Table 1)",
    "normalization": "running observation normalization (SB3 VecNormalize, obs only)",
    "run": "budget, vectorization, seeding, threads and checkpoints",
}


@dataclass
class PPOLSTMConfig(PPOHyperparameters):
    """Recurrent PPO settings; defaults are the paper's Table 1 (Zhang et al., Sensors 2025)."""

    SECTIONS: ClassVar[dict[str, str]] = SECTIONS

    # ----------------------------------------------------------------------------- policy
    # Units per LSTM layer (Table 1: 64).
    lstm_hidden_size: int = section_field(64, "policy")
    # Stacked LSTM layers (Table 1: 1).
    n_lstm_layers: int = section_field(1, "policy")
    # One LSTM feeding both heads; as in sb3-contrib the value loss then does not train it
    # (the critic sees a detached copy). Default False = sb3-contrib's default layout.
    shared_lstm: bool = section_field(False, "policy")
    # A separate LSTM for the critic (sb3-contrib default True). With both flags False the critic
    # gets a Linear(obs_dim, lstm_hidden_size) instead, exactly like sb3-contrib.
    enable_critic_lstm: bool = section_field(True, "policy")

    # -------------------------------------------------------------------------------- ppo
    # Value clip around the rollout values, in return units; None = no clipping (SB3 default).
    clip_range_vf: float | None = section_field(None, "ppo")
    # Normalize advantages per minibatch to zero mean and unit std (SB3 default True).
    normalize_advantage: bool = section_field(True, "ppo")
    # If set, the learning rate falls linearly from ``learning_rate`` at step 0 to this value at
    # ``total_timesteps`` (SB3's linear schedule), set before each update; None = constant (Table 1).
    learning_rate_final: float | None = section_field(None, "ppo")
    # Adam epsilon; SB3 policies use 1e-5 instead of torch's 1e-8.
    adam_eps: float = section_field(1e-5, "ppo")
    # Longest sequence (steps) the update back-propagates through: each env's rollout is split at
    # episode starts and after every bptt_len steps; a sequence that starts mid-episode starts
    # from the LSTM state stored during the rollout (as sb3-contrib does at its minibatch cuts).
    # None = no extra cut (sequences up to the rollout length, sb3-contrib-like). Measured: the
    # update's cost is flat for 8..64 and grows with longer sequences (padding, +40% for 128 with
    # 16 envs), oneDNN's LSTM cost being per sample, not per sequential step. Every minibatch holds
    # exactly batch_size samples (the last one of an epoch the remainder).
    bptt_len: int | None = section_field(64, "ppo")
    # Updates at the start in which only the critic learns (the policy loss and entropy bonus are left
    # out of the loss): for a run that starts from a trained actor (``train --init``) and an untrained
    # critic, whose first advantages would otherwise be noise. 0 = none (Table 1).
    actor_warmup_updates: int = section_field(0, "ppo")
    # Stop the epochs of an update early when the approximate KL exceeds 1.5 * target_kl;
    # None = never (SB3 default, Table 1).
    target_kl: float | None = section_field(None, "ppo")

    # ---------------------------------------------------------------------- normalization
    # Normalize observations with running mean/var of all observations seen in training.
    normalize_obs: bool = section_field(True, "normalization")
    # Normalized observations are clipped to [-clip_obs, clip_obs] (SB3 VecNormalize: 10).
    clip_obs: float = section_field(10.0, "normalization")
    # Added to the variance before the square root (SB3 VecNormalize: 1e-8).
    norm_epsilon: float = section_field(1e-8, "normalization")

    # -------------------------------------------------------------------------------- run
    # Vehicles stepped together. Must equal the BatchedEnv's num_envs and divide n_steps.
    # 32 chosen for speed (bench.py, PointNavEnv, 1 thread): the update costs the same for any
    # num_envs, the rollout per 2048 samples took 81 / 46 / 25 / 17 ms for 8 / 16 / 32 / 64 envs
    # (per-step Python+torch overhead is per call, not per env). 32 keeps each env's rollout
    # (n_steps // num_envs = 64 steps) as long as bptt_len; 64 would gain only ~4%.
    num_envs: int = section_field(32, "run")
    # torch intra-op threads; 1 was measured faster than 2 for these tiny matrices.
    num_threads: int = section_field(1, "run")
    # The update's sequence LSTM: "numba" (lstm_kernel.py: packed sequences, no padded steps) or
    # "onednn" (nn.LSTM on right-padded minibatches, the older trainer). Same algorithm;
    # float32 results differ by rounding (~1e-6), so a run is bit-identical only to runs of the same
    # kernel. Rollouts and acting use torch.lstm_cell with either. See docs/trainer.md for the timings.
    lstm_kernel: str = section_field("numba", "run")
    # Write a checkpoint every this many updates (0 = none by update count).
    checkpoint_every: int = section_field(50, "run")
    # Also write one after an update when this many seconds of wall time have passed since the last
    # checkpoint (or the start of train()): a kill -9 loses at most this much training plus one update,
    # however long an update takes. 0 = after every update; None = none by time. With both intervals
    # off, checkpoints are written only on SIGINT/SIGTERM and on request. A write of the default run's
    # checkpoint took 13 ms (0.75 MB) after one update and 60 ms (2.1 MB) with the learning curve of a
    # 1M-step run in it, so one a minute costs at most 0.1 % of the wall time.
    checkpoint_every_s: float | None = section_field(60.0, "run")
    # Folder of the checkpoint file (checkpoint.pt); None = no automatic checkpoints.
    checkpoint_dir: str | None = section_field(None, "run")

    @property
    def rollout_steps(self) -> int:
        """Steps per env per rollout: ``n_steps // num_envs``."""
        return self.n_steps // self.num_envs

    def problems(self) -> list[str]:
        checks = (
            (self.lstm_hidden_size >= 1, "lstm_hidden_size must be >= 1"),
            (self.n_lstm_layers >= 1, "n_lstm_layers must be >= 1"),
            (not (self.shared_lstm and self.enable_critic_lstm),
             "shared_lstm and enable_critic_lstm are exclusive (as in sb3-contrib)"),
            (self.clip_range_vf is None or self.clip_range_vf > 0.0, "clip_range_vf must be > 0 or null"),
            (self.learning_rate_final is None or self.learning_rate_final >= 0.0, "learning_rate_final must be >= 0"),
            (self.bptt_len is None or self.bptt_len >= 1, "bptt_len must be >= 1 or null"),
            (self.actor_warmup_updates >= 0, "actor_warmup_updates must be >= 0"),
            (self.target_kl is None or self.target_kl > 0.0, "target_kl must be > 0 or null"),
            (self.clip_obs > 0.0, "clip_obs must be > 0"),
            (self.norm_epsilon >= 0.0, "norm_epsilon must be >= 0"),
            (self.num_threads >= 1, "num_threads must be >= 1"),
            (self.lstm_kernel in LSTM_KERNELS, f"lstm_kernel must be one of {', '.join(LSTM_KERNELS)}"),
            (self.checkpoint_every >= 0, "checkpoint_every must be >= 0"),
            (self.checkpoint_every_s is None or self.checkpoint_every_s >= 0.0,
             "checkpoint_every_s must be >= 0 (seconds) or null"),
        )
        return super().problems() + [msg for ok, msg in checks if not ok]
