"""Running observation normalization, numerically the same as SB3's ``VecNormalize`` (obs only)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


class RunningMeanStd:
    """Running mean and (population) variance of vectors, merged batch by batch in float64.

    Same update as ``stable_baselines3.common.running_mean_std.RunningMeanStd`` (Chan et al.'s
    parallel formula; the count starts at ``epsilon`` = 1e-4 so the first batch dominates).

    Args:
        shape: shape of one observation, e.g. ``(obs_dim,)``.
        epsilon: initial pseudo-count.
    """

    def __init__(self, shape: tuple[int, ...], epsilon: float = 1e-4) -> None:
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = float(epsilon)

    def update(self, x: np.ndarray) -> None:
        """Merge a batch ``x`` (B, *shape)."""
        x = np.asarray(x, np.float64)
        batch_mean = x.mean(axis=0)
        batch_var = x.var(axis=0)
        batch_count = x.shape[0]
        delta = batch_mean - self.mean
        tot = self.count + batch_count
        self.mean = self.mean + delta * (batch_count / tot)
        m2 = (self.var * self.count + batch_var * batch_count
              + np.square(delta) * (self.count * batch_count / tot))
        self.var = m2 / tot
        self.count = tot

    def normalize(self, x: np.ndarray, clip: float, eps: float) -> np.ndarray:
        """``clip((x - mean) / sqrt(var + eps), -clip, clip)`` as float32, shape of ``x``."""
        y = (np.asarray(x, np.float64) - self.mean) / np.sqrt(self.var + eps)
        return np.clip(y, -clip, clip).astype(np.float32)

    def state_dict(self) -> dict[str, Any]:
        """Tensors and numbers only (loadable with ``torch.load(weights_only=True)``)."""
        return {"mean": torch.from_numpy(self.mean.copy()), "var": torch.from_numpy(self.var.copy()),
                "count": float(self.count)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        mean = state["mean"]
        var = state["var"]
        self.mean = (mean.numpy() if isinstance(mean, torch.Tensor) else np.asarray(mean)).astype(np.float64)
        self.var = (var.numpy() if isinstance(var, torch.Tensor) else np.asarray(var)).astype(np.float64)
        self.count = float(state["count"])
