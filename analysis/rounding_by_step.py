"""Where in an episode a float32 unit of the readings moves a recurrent DAgger student's action.

``python -m analysis.rounding_by_step --model CARD [--vehicles 64] [--steps 300] [--seed 5]``

The sensitivity test (:mod:`geomagnav.experiments.sensitivity`) replays short flights (60 steps) in the paper's
region. A student is trained on its own recipe's world, on episodes of up to hundreds of steps, and a recurrent
one sums every step's rounding into its memory. This flies one DAgger round of the card's recipe by its teacher
(its env, inputs, teacher and lead; ``vehicles`` × ``steps``, env seed ``seed``) with the inputs' rounding twin
(:func:`geomagnav.experiments.flatness.rounding_twin`: every reading multiplied by 1 ± 1e-7), and reports the
change of the student's action along each step's own rounding move (``LSTMStudent.rounding_change``, the
penalty's quantity, every step's move at once, as the replay as flown has it), by the step of the episode.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from geomagnav.agents.loading import read_card
from geomagnav.agents.ppo_lstm.agent import PPOLSTMAgent
from geomagnav.experiments.imitation_flights import collect, episodes
from geomagnav.experiments.imitation_students import LSTMStudent
from geomagnav.experiments.recipe import Recipe

BUCKETS = ((0, 5), (5, 20), (20, 60), (60, 200), (200, 10**9))
"""Steps of the episode the rows pool."""


def step_changes(card: Path, vehicles: int = 64, steps: int = 300, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """The change (M,) of the student's action (the norm over its two components) along each flown step's rounding
    move, and the step of its episode (M,) each was taken at."""
    recipe = Recipe.from_card(read_card(card, "ppo-lstm"))
    if recipe.imitation is None or recipe.algorithm != "ppo-lstm":
        raise ValueError(f"{card} is not a recurrent DAgger student (a ppo-lstm card with a teacher)")
    icfg = dataclasses.replace(recipe.imitation, num_envs=vehicles, steps=steps, flatness=1.0,
                               flatness_along="rounding")
    flown = collect(recipe.nav, recipe.inputs, icfg, seed, None)
    agent = PPOLSTMAgent.load(card.with_suffix(".safetensors"))
    student = LSTMStudent(flown.inputs.shape[2], recipe.config, icfg)
    student.policy, student.obs_rms = agent.policy, agent.obs_rms
    changes, at = [], []
    flights = episodes(*flown)
    for k in range(0, len(flights), 64):
        with torch.no_grad():
            change, mask = student.rounding_change(flights[k:k + 64])
        valid = mask.numpy().astype(bool)
        changes.append(change.norm(dim=-1).numpy()[valid])
        at.append(np.broadcast_to(np.arange(valid.shape[0])[:, None], valid.shape)[valid])
    return np.concatenate(changes), np.concatenate(at)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="a recurrent DAgger student's card")
    parser.add_argument("--vehicles", type=int, default=64)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args(argv)
    try:
        change, at = step_changes(args.model, args.vehicles, args.steps, args.seed)
    except ValueError as exc:
        parser.error(str(exc))
    total = float(np.square(change).sum())
    print(f"{args.model}: {len(change)} steps, p90 of the change {np.percentile(change, 90):.1e}")
    print("| steps of the episode | steps | p90 of the change | share of the squared change |")
    print("|---|---|---|---|")
    for lo, hi in BUCKETS:
        rows = (at >= lo) & (at < hi)
        if rows.any():
            share = float(np.square(change[rows]).sum()) / max(total, 1e-300)
            print(f"| {lo}–{hi if hi < 10**9 else ''} | {int(rows.sum())} | {np.percentile(change[rows], 90):.1e} "
                  f"| {100 * share:.1f} % |")


if __name__ == "__main__":
    main()
