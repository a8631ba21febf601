"""``geomagnav evaluate``: a navigator on many tasks, its SR, SPL and the other metrics."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Self

import numpy as np

from geomagnav.cli.common import RunOptions, add_run_options, print_metrics
from geomagnav.cli.options import CLIError, add_disturbance_options, add_sensor_options, write_json

NAME = "evaluate"
HELP = "run a navigator on many tasks and report SR, SPL and the other metrics"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav evaluate`` to its parser."""
    add_run_options(p)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--tasks", type=int, default=300, help="number of random tasks (default 300)")
    group.add_argument("--tasks-file", metavar="F", help="JSON task file instead of random tasks")
    add_sensor_options(p)
    add_disturbance_options(p)


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav evaluate``."""

    run: RunOptions
    """The navigator, its env and outputs."""
    tasks: int
    """Number of random tasks (default 300; unused with ``tasks_file``)."""
    tasks_file: str | None
    """JSON task file flown instead of random tasks (None: random tasks)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(run=RunOptions.from_args(args), tasks=args.tasks, tasks_file=args.tasks_file)


def run(options: Options) -> None:
    """Fly the navigator on the tasks; print its metrics, write its JSON and trajectory map."""
    from geomagnav.envs.tasks import load_task_file, random_tasks
    from geomagnav.experiments.evaluate import run_json, run_tasks
    from geomagnav.field import FieldGrid

    opts = options.run
    config = opts.env.config()
    navigator = opts.navigator(config)
    grid = FieldGrid.load(config.grid)
    if options.tasks_file:
        tasks = load_task_file(options.tasks_file, grid.region)
    else:
        if options.tasks < 1:
            raise CLIError(f"--tasks must be positive, got {options.tasks}")
        tasks = random_tasks(grid, options.tasks, seed=opts.seed, min_km=config.task_km[0],
                             max_km=config.task_km[1])
    label = navigator.name  # e.g. ppo-lstm-heading-oracle for a model with privileged inputs
    result = run_tasks(navigator, tasks, config, grid, seed=opts.seed, label=label)
    record = run_json(result, grid, config, opts.model, opts.seed)
    print_metrics(label, result.metrics())
    write_json(opts.json, record)
    if opts.plot:
        from geomagnav.experiments.figures import plot_trajectories

        starts = np.array([e.trajectory[0] for e in result.episodes])
        targets = np.array([e.target for e in result.episodes])
        plot_trajectories(grid, {label: [e.trajectory for e in result.episodes]}, starts, targets, opts.plot,
                          title=f"{label}, {len(tasks)} tasks, noise {config.noise.name}", zoom=False)
        print(f"wrote {opts.plot}")
