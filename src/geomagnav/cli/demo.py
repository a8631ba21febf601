"""``geomagnav demo``: the main job on embedded defaults, the navigators on city pairs and random tasks."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Self

from geomagnav.cli.options import EnvOptions, add_disturbance_options, add_env_options, add_sensor_options

NAME = "demo"
HELP = "the main job on embedded defaults: navigators on city pairs and random tasks"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav demo`` to its parser."""
    p.add_argument("--out", default="results/demo", help="output folder (default results/demo)")
    add_env_options(p)
    add_sensor_options(p)
    add_disturbance_options(p)


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav demo``."""

    out: str
    """Output folder (default results/demo)."""
    env: EnvOptions
    """The env the demo flies in (its noise is the demo's own)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(out=args.out, env=EnvOptions.from_args(args))


def run(options: Options) -> None:
    """Run the demo into ``options.out``."""
    from geomagnav.experiments.demo import run_demo

    run_demo(Path(options.out), nav=options.env.config())
