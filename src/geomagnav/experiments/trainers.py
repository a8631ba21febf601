"""Train a recipe (:class:`~geomagnav.experiments.recipe.Recipe`): the one entry point that picks its trainer,
for ``geomagnav train``, ``geomagnav reproduce`` and ``geomagnav tune`` alike.

| the recipe | its trainer |
|---|---|
| ``imitation`` given | DAgger into the actor of its algorithm (:func:`~geomagnav.experiments.imitate.imitate`) |
| ``ppo-lstm`` | our recurrent PPO (:func:`~geomagnav.experiments.train.train_ppo_lstm`) |
| ``ppo`` | Stable-Baselines3 PPO (:func:`~geomagnav.experiments.train_ppo.train_ppo`) |
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import ProgressCallback, train_ppo_lstm


def train_recipe(recipe: Recipe, out: Path, *, resume: bool = False, progress: bool = True,
                 on_progress: ProgressCallback | None = None,
                 on_round: Callable[[int, int, float], None] | None = None) -> Path:
    """Train ``recipe`` into the run folder ``out`` (``resume``: from its checkpoint); returns the model card.

    ``progress``: a progress bar (PPO); ``on_progress(timesteps, sr)``: after every PPO update
    (:data:`~geomagnav.experiments.train.ProgressCallback`); ``on_round(round, rounds, loss)``: after every DAgger
    round's fit."""
    if recipe.imitation is not None:  # torch and SB3 load only where a run trains
        from geomagnav.experiments.imitate import imitate

        return imitate(out, recipe, resume, on_round)
    if recipe.algorithm == "ppo-lstm":
        return train_ppo_lstm(out, recipe, resume, progress, on_progress)
    from geomagnav.experiments.train_ppo import train_ppo

    return train_ppo(out, recipe, resume, progress, on_progress)
