"""``geomagnav sweep``: one config trained with K seeds, the mean and 95 % CI of its held-out SR and SPL."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Self

from geomagnav.cli.common import StudyOptions, add_study_options
from geomagnav.cli.options import add_disturbance_options, add_sensor_options, write_json

NAME = "sweep"
HELP = "train one config with K seeds; mean and 95 %% CI of the held-out SR and SPL"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav sweep`` to its parser."""
    add_study_options(p, NAME)
    p.add_argument("--seeds", type=int, required=True, metavar="K", help="training seeds S..S+K-1")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first training seed (default 0)")
    p.add_argument("--config", metavar="YAML", help="the config (default Table 1), e.g. the best.yaml of a tune")
    add_sensor_options(p)
    add_disturbance_options(p)


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav sweep``."""

    study: StudyOptions
    """The study: algorithm, storage, evaluation, env and outputs."""
    seeds: int
    """Number of training seeds, S..S+K-1."""
    seed: int
    """The first training seed S (default 0)."""
    config: str | None
    """YAML of the config trained (None: Table 1)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(study=StudyOptions.from_args(args), seeds=args.seeds, seed=args.seed, config=args.config)


def run(options: Options) -> None:
    """Train and evaluate every seed (as a study, so that workers share it); print and write the result."""
    from geomagnav.experiments.tune.sweep import describe_sweep, sweep

    s = options.study
    s.check_positive("seeds", options.seeds)
    nav = s.env.config()
    result = sweep(s.algo, options.seeds, options.config, s.timesteps, s.storage, s.name, options.seed, s.out,
                   nav, s.eval_tasks, s.eval_seed, s.heartbeat, s.timeout)
    print("\n".join(describe_sweep(result)))
    write_json(s.json, result)
