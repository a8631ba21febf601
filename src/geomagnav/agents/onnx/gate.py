"""The noise gate of :class:`~geomagnav.agents.gated.NoiseGatedNavigator` as a branchless torch step.

Each vehicle carries its choice (``UNDECIDED`` −1, ``QUIET`` 0, ``NOISY`` 1) and its step count; at step
``decide_at_step`` an undecided vehicle latches onto the noisy member if its long fit's RMS residual
(:func:`.estimator.residual_rms`, the noisy member's estimator after this step) exceeds ``threshold_nT``, else
onto the quiet one; without ``line_fit`` it waits until that fit spans two dimensions (the noisy member's
inputs ``long_fit + 3``, ``+ 4``, its Δp* bearing, are not both zero). Until then the ``lead`` member steers.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from geomagnav.agents.gated import NOISY, QUIET, UNDECIDED, NoiseGatedNavigator
from geomagnav.agents.onnx import estimator
from geomagnav.agents.onnx.ops import Tensor, where


@dataclass(frozen=True)
class GateParams:
    """A pair's gate: its card's ``gate``."""

    threshold_nt: float
    decide_at_step: int
    lead: int
    line_fit: bool
    long_fit: int
    """Column of the noisy member's inputs where its long fit's 10 features start."""

    @classmethod
    def of(cls, pair: NoiseGatedNavigator) -> GateParams:
        assert pair.noisy.kind.long_fit is not None  # the pair's constructor refuses members without a fit
        return cls(pair.threshold_nT, pair.decide_at_step, NOISY if pair.lead == "noisy" else QUIET, pair.line_fit,
                   pair.noisy.kind.long_fit)


def start(choice: Tensor, steps: Tensor, fresh: Tensor) -> tuple[Tensor, Tensor]:
    """The choice and step count (N,) float64 before this step's decision: reset where an episode starts."""
    return where(fresh, float(UNDECIDED), choice), where(fresh, 0.0, steps)


def decide(gate: GateParams, choice: Tensor, steps: Tensor, noisy_memory: Tensor, noisy_inputs: Tensor) -> Tensor:
    """The choice (N,) after this step: undecided vehicles at ``decide_at_step`` or later latch.
    ``noisy_memory`` is the noisy member's memory after this step (its estimator first), ``noisy_inputs`` its
    inputs (N, D) float64."""
    deciding = (choice == UNDECIDED) & (steps >= gate.decide_at_step)
    if not gate.line_fit:
        bearing = noisy_inputs[:, gate.long_fit + 3:gate.long_fit + 5].to(torch.float32)  # as the policy sees them
        deciding = deciding & (bearing != 0.0).any(dim=1)
    noisy = estimator.residual_rms(noisy_memory[:, estimator.LONG_FIT_SLICE]) > gate.threshold_nt
    return torch.where(deciding, where(noisy, float(NOISY), float(QUIET)), choice)


def steering(gate: GateParams, choice: Tensor) -> Tensor:
    """(N,) bool: the noisy member steers (its choice, or the lead while undecided)."""
    return (choice == NOISY) | (choice == UNDECIDED) if gate.lead == NOISY else choice == NOISY
