"""The selection set of the world navigators: training regions only, never the held-out ones.

Choosing between trained models (a teacher, a stage, a budget) on the held-out regions would make
them a training set. Choices are made here instead: every fourth of the world's training regions
(:data:`VALIDATION_STRIDE`: 8 of the 31, the paper's first), :data:`VALIDATION_TASKS` random tasks
each drawn with seed :data:`VALIDATION_SEED` — a seed no protocol's task set uses — and the env seeded
the same. Pooled SR, SPL and false-success rate per navigator and noise. ``--rest``: the other 23
training regions instead, with seed :data:`REST_SEED`, a check of a choice beyond the selection set's
eight (still no held-out region).

``python -m geomagnav.paper.validation --agent ppo-lstm --model CARD --sensor strapdown
[--noises none,100] [--field wmmhr] [--external quiet] [--bias 200|200,200,0] [--heading-error 0.1] [--per-region]
[--rest]`` (``--heading-error``: the heading reference's stated 1σ, degrees, with ``--sensor heading-ref``)
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import Any

from geomagnav.agents.base import Navigator
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.sensor import parse_bias
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.metrics import summarize
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions

VALIDATION_STRIDE = 4
VALIDATION_TASKS = 60
VALIDATION_SEED = 1
REST_SEED = 2


def validation_regions(rest: bool = False) -> list[tuple[str, Any]]:
    """The training regions of the selection set (name, Region), or with ``rest`` the others."""
    train = list(world_regions("train"))
    return [r for i, r in enumerate(train) if (i % VALIDATION_STRIDE == 0) != rest]


def validate(agent: str | Callable[[], Navigator], model: str | None, sensor: str,
             noises: Sequence[str] = ("none", "100"), tasks: int = VALIDATION_TASKS, seed: int | None = None,
             rest: bool = False, **env: Any) -> dict[str, dict[str, float]]:
    """noise -> pooled ``sr``, ``spl``, ``false_success_rate``, ``n_tasks`` of ``agent`` (``model``) over the
    selection set (with ``rest`` the other training regions), and under ``regions`` the same per region
    (name -> metrics); ``agent``: a registered name or a function that builds a fresh navigator (its
    ``model`` then unused); ``seed``: tasks' and env's, by default :data:`VALIDATION_SEED` (with ``rest``
    :data:`REST_SEED`); ``env``: further :class:`NavConfig` fields (``external``, ``bias_nT``,
    ``heading_error_deg``) and ``field`` (the grid's)."""
    seed = (REST_SEED if rest else VALIDATION_SEED) if seed is None else seed
    field = env.pop("field", GridSpec.field)
    keys = ("sr", "spl", "false_success_rate", "n_tasks")
    out: dict[str, dict[str, Any]] = {}
    for noise in noises:
        episodes, per_region = [], {}
        for name, region in validation_regions(rest):
            grid = FieldGrid.load(GridSpec(region=region, field=field))
            config = NavConfig(grid=grid.spec, sensor=sensor, **env).replace(noise=noise)
            navigator = (make_navigator(agent, model, seed=seed, sensor=sensor, region=region)
                         if isinstance(agent, str) else agent())
            run = run_tasks(navigator, random_tasks(grid, tasks, seed=seed), config, grid, seed=seed, progress=False)
            episodes += run.episodes
            metrics = run.metrics()
            per_region[name] = {k: metrics[k] for k in keys}
        m = summarize(episodes)
        out[noise] = {**{k: m[k] for k in keys}, "regions": per_region}
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="ppo-lstm")
    parser.add_argument("--model", help="a card's path or a shipped model's name (default: the agent's own)")
    parser.add_argument("--sensor", default="ned")
    parser.add_argument("--noises", default="none,100", help="comma-separated noises (default none,100)")
    parser.add_argument("--field", default=GridSpec.field)
    parser.add_argument("--external", default=None, help="external variation (none, quiet, storm)")
    parser.add_argument("--bias", default=None, metavar="NT|BX,BY,BZ",
                        help="hard-iron bias, nT: every axis or per axis")
    parser.add_argument("--heading-error", type=float, default=None, metavar="DEG",
                        help="the heading reference's stated error, 1σ degrees (--sensor heading-ref)")
    parser.add_argument("--per-region", action="store_true", help="also print each region's SR and SPL")
    parser.add_argument("--rest", action="store_true",
                        help=f"the other training regions instead, task and env seed {REST_SEED}")
    args = parser.parse_args(argv)
    env: dict[str, Any] = {"field": args.field}
    if args.external is not None:
        env["external"] = args.external
    if args.bias is not None:
        env["bias_nT"] = parse_bias(args.bias)
    if args.heading_error is not None:
        env["heading_error_deg"] = args.heading_error
    result = validate(args.agent, args.model, args.sensor, args.noises.split(","), rest=args.rest, **env)
    for noise, m in result.items():
        print(f"{args.agent} ({args.model or 'default'}) {args.sensor} noise {noise}: SR {100 * m['sr']:.1f} % "
              f"SPL {100 * m['spl']:.1f} % false {100 * m['false_success_rate']:.1f} % ({m['n_tasks']} tasks)")
        if args.per_region:
            for name, r in m["regions"].items():
                print(f"  {name}: SR {100 * r['sr']:.1f} % SPL {100 * r['spl']:.1f} % ({r['n_tasks']} tasks)")


if __name__ == "__main__":
    main()
