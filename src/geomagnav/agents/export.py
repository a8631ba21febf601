"""Export a PPO-LSTM actor to ONNX for edge devices (the paper deploys on a Jetson Nano).

The graph is one decision step with the normalization inside:

| input | shape | meaning |
|---|---|---|
| ``features`` | (N, D) float32 | the model's inputs, raw units: 14, 35 or 49 (:mod:`geomagnav.agents.features`) |
| ``h``, ``c`` | (1, N, 64) float32 | the actor's LSTM state (zeros at an episode start) |

| output | shape | meaning |
|---|---|---|
| ``action`` | (N, 2) float32 | the deterministic action, clipped to [-1, 1] |
| ``h_out``, ``c_out`` | (1, N, 64) float32 | the next state |

The graph is the policy only: for models with estimator inputs, the navigator's field estimator
(:mod:`geomagnav.agents.estimator`, a small recursive least-squares fit) runs outside it and feeds
features 14–34 (14–48 with ``estimator-uncertainty``). A noise-gated pair exports one graph per member.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from geomagnav.agents.ppo_lstm import PPOLSTMAgent


class _ActorStep(torch.nn.Module):
    def __init__(self, agent: PPOLSTMAgent) -> None:
        super().__init__()
        self.policy = agent.policy
        rms, cfg = agent.obs_rms, agent.config
        dim = agent.obs_dim
        mean = np.zeros(dim) if rms is None else rms.mean
        scale = np.ones(dim) if rms is None else 1.0 / np.sqrt(rms.var + cfg.norm_epsilon)
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
        self.clip = float(cfg.clip_obs)

    def forward(self, features: torch.Tensor, h: torch.Tensor, c: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = torch.clamp((features - self.mean) * self.scale, -self.clip, self.clip)
        out, (h2, c2) = self.policy.lstm_actor(x[None], (h, c))
        action = self.policy.action_net(self.policy.policy_net(out[0]))
        return torch.clamp(action, -1.0, 1.0), h2, c2


def export_onnx(agent: PPOLSTMAgent, path: str | Path) -> Path:
    """Write the actor of ``agent`` as an ONNX graph (opset 17) with a dynamic batch size."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    step = _ActorStep(agent).eval()
    hidden = agent.policy.hidden_size
    example = (torch.zeros(1, agent.obs_dim), torch.zeros(1, 1, hidden), torch.zeros(1, 1, hidden))
    tmp = path.with_name(path.name + ".tmp")
    with torch.no_grad():
        torch.onnx.export(step, example, str(tmp), dynamo=False, opset_version=17,
                          input_names=["features", "h", "c"], output_names=["action", "h_out", "c_out"],
                          dynamic_axes={"features": {0: "n"}, "h": {1: "n"}, "c": {1: "n"}, "action": {0: "n"},
                                        "h_out": {1: "n"}, "c_out": {1: "n"}})
    tmp.replace(path)
    return path
