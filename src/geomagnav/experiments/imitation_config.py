"""The settings of a DAgger run (:mod:`geomagnav.experiments.imitate`): the teacher's, the lead's, the
rounds' sizes and the student's fit; the student's network comes from its own config."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geomagnav.agents.gated import MIN_DECIDE_STEP

FLATNESS_ALONG = ("scale", "rounding")
"""What the flatness penalty moves the inputs by (:attr:`ImitationConfig.flatness_along`)."""


@dataclass(frozen=True)
class ImitationConfig:
    """DAgger settings (the student's network comes from a :class:`PPOLSTMConfig`)."""

    teacher: str = "filter-oracle"
    """The privileged navigator whose actions are the labels."""
    teacher_margin: float = 1.0
    """filter-oracle's pull-back of its aim along the estimate's long axis, in σ (0: straight at it)."""
    teacher_forgetting: float = 0.98
    """filter-oracle's forgetting per step."""
    teacher_linearization: str = "trapezoid"
    """filter-oracle's gradient of a past constraint: ``trapezoid`` or ``tangent``."""
    teacher_weave_deg: float = 20.0
    """filter-oracle's end-game weave across the target's line, degrees (0: none)."""
    lead: str = ""
    """A learned model (a shipped name or a card's path) that flies every episode from its start, teacher
    and student watching, its moves the labels there, until a noise-gated pair led by it would hand the
    vehicle over (:mod:`geomagnav.agents.gated`, a pair with ``line_fit``): for its first ``lead_steps`` steps.
    The start such a pair gives the student as its quiet member (``""``: none; ``train --lead``)."""
    lead_steps: int = 4
    """The steps of each episode that ``lead`` flies (the pair's ``decide_at_step``)."""
    num_envs: int = 512
    """Vehicles flown together in each round."""
    steps: int = 1000
    """Env steps of each vehicle per round (autoreset): ``num_envs × steps`` samples a round."""
    epochs_first: int = 8
    """Passes over the teacher's own round before the student first flies."""
    epochs: int = 4
    """After each later round: this many times its own number of episodes, drawn from all rounds."""
    batch_episodes: int = 64
    """Episodes per gradient step."""
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    flatness: float = 0.0
    """Weight of the rounding-flatness penalty on the student's fit (:mod:`geomagnav.experiments.flatness`: the
    squared action change a float32 unit of the readings makes through the inputs; 0: none)."""
    flatness_along: str = "scale"
    """What the penalty moves the inputs by: ``scale``, each input's rounding scale (the 90th percentile over the
    sensitivity flights) with random signs; ``rounding``, each step's own move under a float32 unit of its
    readings (:mod:`geomagnav.experiments.flatness`)."""
    flatness_tail: float = 1.0
    """The share of each batch's steps the penalty weighs: those whose action moves most (1: every step). The
    sensitivity bound is on the 90th percentile of the moves, so a tail below 1 leaves alone the steps already far
    under it (:func:`geomagnav.experiments.flatness.masked_mean_square`)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.flatness, int | float) and np.isfinite(self.flatness) and self.flatness >= 0):
            raise ValueError(f"flatness must be a finite weight >= 0, got {self.flatness!r}")
        if self.flatness_along not in FLATNESS_ALONG:
            raise ValueError(f"flatness_along must be one of {', '.join(FLATNESS_ALONG)}, got {self.flatness_along!r}")
        if not (isinstance(self.flatness_tail, int | float) and 0.0 < self.flatness_tail <= 1.0):
            raise ValueError(f"flatness_tail must be a share of the steps in (0, 1], got {self.flatness_tail!r}")
        if self.lead_steps < MIN_DECIDE_STEP:  # no pair hands a vehicle over earlier: a start none gives
            raise ValueError(f"lead_steps must be at least {MIN_DECIDE_STEP} (a gate's earliest decision), "
                             f"got {self.lead_steps}")

    def rounds(self, timesteps: int) -> int:
        """Rounds (the teacher's first included) that collect at least ``timesteps`` samples."""
        return max(1, -(-int(timesteps) // (self.num_envs * self.steps)))
