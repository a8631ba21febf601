"""A learned member's actor as a torch step of the navigator's ONNX graph: normalization, LSTM, MLP.

Its inputs are the kind's float64 vector (:mod:`.kinds`); like :class:`~geomagnav.agents.fast_policy.NumpyLSTMActor`
it rounds them to float32 (what :meth:`InputKind.step <geomagnav.inputs.kinds.InputKind.step>` returns),
normalizes them in float64 by the model's running statistics, clips to ±``clip_obs`` and steps the LSTM and the
MLP in float32. A vehicle with a NaN in its inputs or memory gets a NaN action and memory, as in Python (the
reason is in :mod:`geomagnav.agents.export`: onnxruntime's LSTM would make a finite action of it).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from geomagnav.agents.onnx.ops import Tensor, const
from geomagnav.agents.ppo_lstm import PPOLSTMAgent


class ActorStep(torch.nn.Module):
    """One deterministic decision of a PPO-LSTM actor on raw inputs (see the module docstring)."""

    def __init__(self, agent: PPOLSTMAgent) -> None:
        super().__init__()
        self.policy = agent.policy
        rms, cfg = agent.obs_rms, agent.config
        dim = agent.obs_dim
        mean = np.zeros(dim) if rms is None else rms.mean
        scale = np.ones(dim) if rms is None else 1.0 / np.sqrt(rms.var + cfg.norm_epsilon)
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float64))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float64))
        self.clip = math.inf if rms is None else float(cfg.clip_obs)  # no statistics: raw inputs, unclipped
        self.hidden = int(self.policy.hidden_size)

    def forward(self, features: Tensor, h: Tensor, c: Tensor, fresh: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Action (N, 2) float32 and the next h, c (N, hidden) float32 from inputs (N, D) float64 and h, c
        (N, hidden) float32; ``fresh`` rows start from a zero memory."""
        x32 = features.to(torch.float32)
        x = (x32.to(torch.float64) - self.mean) * self.scale
        x = torch.minimum(torch.maximum(x, const(-self.clip)), const(self.clip))
        keep = (~fresh).to(torch.float32)[:, None]
        h0, c0 = h * keep, c * keep
        out, (h1, c1) = self.policy.lstm_actor(x.to(torch.float32)[None], (h0[None], c0[None]))
        action = torch.clamp(self.policy.action_net(self.policy.policy_net(out[0])), -1.0, 1.0)
        nan_rows = torch.isnan(torch.cat([x32, h0, c0], dim=1)).any(dim=1)[:, None]
        nan = torch.tensor(math.nan, dtype=torch.float32)
        return (torch.where(nan_rows, nan, action), torch.where(nan_rows, nan, h1[0]),
                torch.where(nan_rows, nan, c1[0]))
