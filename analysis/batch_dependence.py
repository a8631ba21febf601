"""How much a vehicle's action depends on how many vehicles are flown beside it.

``python -m analysis.batch_dependence [--models NAME,NAME] [--vehicles 100] [--seed 0]``: for each shipped
model (a single card, not a pair; ``ppo-lstm*`` cards fly the PPO-LSTM actor, other ``ppo*`` cards the MLP
one), ``vehicles`` random standard-normal inputs of its width fed to its actor
(:mod:`geomagnav.agents.fast_policy`, from a zero memory) as one batch, then the first ``m`` of them alone for
``m`` = 1, half and all but one: the largest difference of an action component between the two and the share
of the ``m`` vehicles whose action differs at all.

The actors compute row by row, each output summed in index order, so every row prints 0. When their matrix
products went through BLAS, whose kernels sum in an order that depends on the number of rows, a vehicle's
action moved by 1.2e-7 to 1.8e-7 with its batch, and a gated pair's sub-batches or ``+search``'s restarts
changed the last bits of every other vehicle's flight in that batch (docs/reproducibility.md).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Single shipped PPO-LSTM cards measured by default: the members the world defaults fly.
MODELS = ("ppo-lstm-world-noise", "ppo-lstm-world-noisefree", "ppo-lstm-strapdown-noise", "ppo-lstm-strapdown-kalman",
          "ppo-world")


@dataclass(frozen=True)
class Split:
    """One model, the first ``alone`` of ``batch`` vehicles flown alone."""

    model: str
    batch: int
    alone: int
    largest: float
    """The largest |difference| of an action component between the two (the action's units, [-1, 1])."""
    differing: float
    """The share of the ``alone`` vehicles whose action differs in any bit."""


def splits(policy: Any, width: int, vehicles: int, seed: int, model: str = "") -> list[Split]:
    """:class:`Split` of ``policy`` (anything with SB3's ``predict``) on ``vehicles`` random inputs of ``width``."""
    x = np.random.default_rng(seed).normal(0.0, 1.0, (vehicles, width))
    whole, _ = policy.predict(x, None, np.ones(vehicles, dtype=bool), deterministic=True)
    out = []
    for m in dict.fromkeys((1, max(1, vehicles // 2), max(1, vehicles - 1))):
        part, _ = policy.predict(x[:m], None, np.ones(m, dtype=bool), deterministic=True)
        diff = np.abs(np.asarray(whole)[:m] - np.asarray(part))
        out.append(Split(model, vehicles, m, float(diff.max()), float(np.mean(diff.max(axis=1) > 0))))
    return out


def main(argv: Sequence[str] | None = None) -> None:
    from geomagnav.agents.loading import load_learned_navigator

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default=",".join(MODELS), help="comma-separated shipped single cards")
    parser.add_argument("--vehicles", type=int, default=100, help="vehicles in the whole batch (default 100)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.vehicles < 2:
        parser.error("--vehicles must be at least 2")
    print("| model | batch | flown alone | largest action difference | vehicles differing % |")
    print("|---|---|---|---|---|")
    for name in args.models.split(","):
        navigator = load_learned_navigator("ppo-lstm" if name.startswith("ppo-lstm") else "ppo", name)
        for s in splits(navigator.policy, navigator.kind.width, args.vehicles, args.seed, name):
            print(f"| {s.model} | {s.batch} | {s.alone} | {s.largest:.2g} | {100 * s.differing:.0f} |")


if __name__ == "__main__":
    main()
