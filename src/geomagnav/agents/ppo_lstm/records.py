"""What the trainer reports: one record per finished episode and one per update, and their callbacks."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode, as reported by the env's ``info`` (the learning curve's points)."""

    timestep: int  # training samples collected when it ended (all envs together)
    env_index: int  # which of the N vehicles
    success: bool  # info["success"]
    episode_return: float  # info["episode_return"] (undiscounted, env's reward units)
    episode_length: int  # info["episode_length"] (steps)


@dataclass(frozen=True)
class UpdateStats:
    """Diagnostics of one PPO update (means over its minibatches)."""

    update: int  # 1-based update counter
    timesteps: int  # samples collected so far
    policy_loss: float
    value_loss: float
    entropy_loss: float  # -entropy (SB3's sign)
    approx_kl: float
    clip_fraction: float
    explained_variance: float
    std: float  # mean action std, exp(log_std)
    epochs_done: int  # < n_epochs only when target_kl stopped the update early
    rollout_s: float  # wall time of the rollout (s)
    update_s: float  # wall time of the gradient update (s)
    fps: float  # samples per second over rollout + update


EpisodeCallback = Callable[[EpisodeRecord], None]
UpdateCallback = Callable[[UpdateStats], bool | None]
