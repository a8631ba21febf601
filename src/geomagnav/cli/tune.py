"""``geomagnav tune``: an Optuna study of a learned navigator's hyperparameters (a SQLite file by
default, any RDB URL for many workers)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Self

from geomagnav.cli.common import StudyOptions, add_study_options
from geomagnav.cli.options import add_disturbance_options, add_sensor_options, write_json

NAME = "tune"
HELP = "Optuna hyperparameter study (SQLite file by default, any RDB URL for many workers)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav tune`` to its parser."""
    add_study_options(p, NAME)
    p.add_argument("--trials", type=int, required=True, help="the study ends with N trials complete or pruned")
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial (default 0)")
    p.add_argument("--config", metavar="YAML", help="base config the sampled values override (default Table 1)")
    p.add_argument("--sampler-seed", type=int, help="seed of the TPE sampler (default random)")
    add_sensor_options(p)
    add_disturbance_options(p)


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav tune``."""

    study: StudyOptions
    """The study: algorithm, storage, evaluation, env and outputs."""
    trials: int
    """The study ends with this many trials complete or pruned."""
    seed: int
    """Training seed of every trial (default 0)."""
    config: str | None
    """YAML of the base config the sampled values override (None: Table 1)."""
    sampler_seed: int | None
    """Seed of the TPE sampler (None: random)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(study=StudyOptions.from_args(args), trials=args.trials, seed=args.seed, config=args.config,
                   sampler_seed=args.sampler_seed)


def run(options: Options) -> None:
    """Run (or join) the study and print and write its summary."""
    from geomagnav.experiments.tune.study import describe_tune, tune

    s = options.study
    s.check_positive("trials", options.trials)
    nav = s.env.config()
    summary = tune(s.algo, options.trials, s.storage, s.name, s.timeout, s.timesteps, options.seed, s.out,
                   options.config, nav, s.eval_tasks, s.eval_seed, s.heartbeat, options.sampler_seed)
    print("\n".join(describe_tune(summary)))
    write_json(s.json, summary)
