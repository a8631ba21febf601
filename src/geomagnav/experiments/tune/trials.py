"""One trial: train a config (``geomagnav train``'s code) with progress reports to Optuna's pruner,
then score the model on the study's held-out tasks."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import optuna

from .defaults import ALGOS

if TYPE_CHECKING:  # torch, SB3 and the field load only where a trial trains (workers start fast)
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.agents.sb3_ppo import PPOConfig
    from geomagnav.envs import NavConfig

    from .spec import StudySpec

    Config = PPOLSTMConfig | PPOConfig

#: Training progress reports to the pruner per trial.
REPORTS_PER_TRIAL = 10


def load_config(algo: str, path: str | Path | None) -> Config:
    """The algorithm's config from a sectioned YAML file, or its Table 1 defaults."""
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.agents.sb3_ppo import PPOConfig

    cls = PPOLSTMConfig if algo == "ppo-lstm" else PPOConfig
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}")
    if path is None:
        return cls()
    if not Path(path).is_file():
        raise ValueError(f"config file {path} not found")
    return cls.from_yaml(path)


def train_config(algo: str, config: Config, out: Path, seed: int, nav: NavConfig,
                 on_progress: Callable[[int, float | None], None] | None = None) -> Path:
    """Write ``config`` to ``out/config.yaml`` and train from it (``geomagnav train --config``); returns
    the model card."""
    from geomagnav.experiments.recipe import Recipe
    from geomagnav.experiments.trainers import train_recipe

    out.mkdir(parents=True, exist_ok=True)
    path = out / "config.yaml"
    config.to_yaml(path)
    recipe = Recipe(algorithm=algo, timesteps=config.total_timesteps, seed=seed, nav=nav, config_file=str(path))
    return train_recipe(recipe, out, progress=False, on_progress=on_progress)


def train_trial(trial: optuna.Trial, spec: StudySpec, config: Config, seed: int, prune: bool) -> float:
    """Train ``config`` with ``seed`` for the study's budget into ``OUT/trial-NNNN``, reporting the
    training SR to the pruner (when ``prune``); returns the held-out SR and keeps SR, SPL, the card,
    the seed and the wall time in the trial's user attributes."""
    interval = max(1, spec.timesteps // REPORTS_PER_TRIAL)
    next_report = [interval]

    def on_progress(timesteps: int, sr: float | None) -> None:
        if timesteps < next_report[0]:
            return
        next_report[0] = (timesteps // interval + 1) * interval
        trial.report(0.0 if sr is None else sr, timesteps)
        if prune and trial.should_prune():
            raise optuna.TrialPruned(f"training SR {sr} at {timesteps} steps is below the median")

    started = time.time()
    config = config.replace(total_timesteps=spec.timesteps, seed=seed)
    card = train_config(spec.algo, config, spec.out / f"trial-{trial.number:04d}", seed, spec.evaluation.nav,
                        on_progress)
    result = spec.evaluation.run(spec.algo, card)
    for key, value in {**result, "card": str(card), "seed": seed, "wall_s": round(time.time() - started, 1)}.items():
        trial.set_user_attr(key, value)
    return result["sr"]
