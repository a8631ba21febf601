"""Export a PPO-LSTM actor to ONNX for edge devices (the paper deploys on a Jetson Nano).

The graph is one decision step with the normalization inside:

| input | shape | meaning |
|---|---|---|
| ``features`` | (N, D) float32 | the model's inputs, raw units: 14, 35 or 49 (:mod:`geomagnav.inputs.features`) |
| ``h``, ``c`` | (1, N, 64) float32 | the actor's LSTM state (zeros at an episode start) |

| output | shape | meaning |
|---|---|---|
| ``action`` | (N, 2) float32 | the deterministic action, clipped to [-1, 1] |
| ``h_out``, ``c_out`` | (1, N, 64) float32 | the next state |

Non-finite inputs give what the Python actor (:class:`~geomagnav.agents.fast_policy.NumpyLSTMActor`,
:meth:`PPOLSTMAgent.predict <geomagnav.agents.ppo_lstm.PPOLSTMAgent.predict>`) gives. A vehicle with a NaN
anywhere in its ``features``, ``h`` or ``c`` gets a NaN action and a NaN next state (the Python actor's is
NaN where the NaN reached, all of it or one unit of ``c``; either way its later actions are NaN too, until
its state is zeroed); the other vehicles get their usual actions. A ±inf feature is normalized to ±inf and
clipped to ±``clip_obs`` like any out-of-range reading: a finite action, in both. The Python actor's IEEE
arithmetic carries a NaN through the LSTM and the MLP, but onnxruntime's LSTM kernel turns it into finite
numbers (a plausible action), so the graph tests its inputs for NaN (IsNaN) and sets those vehicles'
outputs to NaN itself.

The graph is the policy only: for models with estimator inputs, the navigator's field estimator
(:mod:`geomagnav.inputs.estimator`, a small recursive least-squares fit) runs outside it and feeds
features 14–34 (14–48 with ``estimator-uncertainty``).

A noise-gated pair (:mod:`geomagnav.agents.gated`) is one graph of both members: ``h``, ``c`` and
their outputs are (2, N, 64), member 0 the quiet one and 1 the noisy one, the quiet one stepped on
``features`` and the noisy one on ``noisy_features`` (N, D), each member's inputs as its own card's input
options compute them (the two members may differ there); the extra input ``noisy`` (N,) float32, 1 where
the gate has chosen the noisy member, picks whose action comes out (NaN or ±inf there names no member: a
NaN action, the memories stepped as usual). The gate itself (its step count and the residual threshold)
runs outside, like the estimator.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import torch

from geomagnav.agents.ppo_lstm import PPOLSTMAgent
from geomagnav.atomic import write_atomic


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
        # without statistics the Python actor takes the features as they are, unclipped
        self.clip = math.inf if rms is None else float(cfg.clip_obs)

    def forward(self, features: torch.Tensor, h: torch.Tensor, c: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = torch.clamp((features - self.mean) * self.scale, -self.clip, self.clip)
        out, (h2, c2) = self.policy.lstm_actor(x[None], (h, c))
        action = torch.clamp(self.policy.action_net(self.policy.policy_net(out[0])), -1.0, 1.0)
        # the vehicles whose step the Python actor computes as NaN (see the module docstring); one test of
        # one row per vehicle, as each node costs ~5 µs a step in onnxruntime
        rows = torch.cat([features, h.transpose(0, 1).flatten(1), c.transpose(0, 1).flatten(1)], dim=1)
        nan_rows = torch.isnan(rows).any(dim=1)
        nan = torch.full_like(action[:1, :1], math.nan)
        return (torch.where(nan_rows[:, None], nan, action), torch.where(nan_rows[None, :, None], nan, h2),
                torch.where(nan_rows[None, :, None], nan, c2))


class _PairStep(torch.nn.Module):
    def __init__(self, quiet: PPOLSTMAgent, noisy: PPOLSTMAgent) -> None:
        super().__init__()
        self.quiet, self.noisy = _ActorStep(quiet), _ActorStep(noisy)

    def forward(self, features: torch.Tensor, noisy_features: torch.Tensor, h: torch.Tensor, c: torch.Tensor,
                noisy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        a_quiet, hq, cq = self.quiet(features, h[0:1], c[0:1])
        a_noisy, hn, cn = self.noisy(noisy_features, h[1:2], c[1:2])
        action = torch.where(noisy[:, None] > 0.5, a_noisy, a_quiet)
        # a non-finite choice names no member: no action, while both memories step as usual
        unchosen = ~torch.isfinite(noisy)[:, None]
        action = torch.where(unchosen, torch.full_like(action[:1, :1], math.nan), action)
        return action, torch.cat([hq, hn]), torch.cat([cq, cn])


def export_pair_onnx(quiet: PPOLSTMAgent, noisy: PPOLSTMAgent, path: str | Path) -> Path:
    """Write a noise-gated pair as one ONNX graph (see the module docstring)."""
    if quiet.obs_dim != noisy.obs_dim or quiet.policy.hidden_size != noisy.policy.hidden_size:
        raise ValueError("the pair's members must share their inputs and LSTM size to be one graph "
                         f"(inputs {quiet.obs_dim} and {noisy.obs_dim}, LSTMs {quiet.policy.hidden_size} and "
                         f"{noisy.policy.hidden_size})")
    hidden = quiet.policy.hidden_size
    example = (torch.zeros(1, quiet.obs_dim), torch.zeros(1, quiet.obs_dim), torch.zeros(2, 1, hidden),
               torch.zeros(2, 1, hidden), torch.zeros(1))
    names = ["features", "noisy_features", "h", "c", "noisy"]
    return _export(_PairStep(quiet, noisy).eval(), example, Path(path), names,
                   {"noisy": {0: "n"}, "noisy_features": {0: "n"}})


def export_onnx(agent: PPOLSTMAgent, path: str | Path) -> Path:
    """Write the actor of ``agent`` as an ONNX graph (opset 17) with a dynamic batch size."""
    hidden = agent.policy.hidden_size
    example = (torch.zeros(1, agent.obs_dim), torch.zeros(1, 1, hidden), torch.zeros(1, 1, hidden))
    return _export(_ActorStep(agent).eval(), example, Path(path), ["features", "h", "c"], {})


def _export(step: torch.nn.Module, example: tuple[torch.Tensor, ...], path: Path, inputs: list[str],
            extra_axes: dict[str, dict[int, str]]) -> Path:
    """Trace ``step`` to ONNX at ``path`` (:func:`geomagnav.atomic.write_atomic`), batch axis ``n`` dynamic."""
    graph = io.BytesIO()  # the whole graph first: a failed trace leaves no file behind
    with torch.no_grad():
        torch.onnx.export(step, example, graph, dynamo=False, opset_version=17,
                          input_names=inputs, output_names=["action", "h_out", "c_out"],
                          dynamic_axes={"features": {0: "n"}, "h": {1: "n"}, "c": {1: "n"}, "action": {0: "n"},
                                        "h_out": {1: "n"}, "c_out": {1: "n"}, **extra_axes})
    write_atomic(path, lambda fh: fh.write(graph.getbuffer()))
    return path
