"""The search with and without revisits on the same tasks, region by region.

``python -m analysis.revisit_check [--set training|strong|fresh|held-out|...] [--sensor ned|strapdown]
[--revisit-km 30] [--fields wmmhr] [--noises none,5] [--tasks 100] [--seed 0]``: per region, field and noise
the SR / SPL of the shipped card for the sensor and region flown with :class:`~geomagnav.agents.search.StuckSearch`
as it ships (no revisits) and with ``revisit_km`` (:mod:`geomagnav.agents.search`, step 4), on the same tasks (the
world protocol's random tasks of 100–500 km, task and env seed ``seed``), the tasks only one of the two reached
and McNemar's exact p, then the figures pooled over the regions. The sets are :mod:`analysis.crust_search`'s;
``training`` (the world's training boxes, the crustal ones included) is where revisits were tried first, and
the held-out regions were not flown with them when the option was added.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from analysis.crust_search import SETS, Pair, pair_line, places, pooled
from geomagnav.agents.loading import shipped_name
from geomagnav.agents.registry import make_navigator
from geomagnav.agents.search import StuckSearch
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec

REVISIT_KM = 30.0
"""The radius tried first: a little more than the circle (``CIRCLE_KM``, 25 km) a stuck vehicle keeps to."""


def compare(which: str, sensor: str, fields: Sequence[str], noises: Sequence[str], revisit_km: float = REVISIT_KM,
            tasks: int = 100, seed: int = 0, only: Sequence[str] | None = None) -> list[Pair]:
    """One pair a region × field × noise of ``which`` (or of its regions named in ``only``): the search as
    shipped (``alone``) and with revisits (``searching``)."""
    out = []
    for name, region in places(which):
        if only is not None and name not in only:
            continue
        drawn = random_tasks(FieldGrid.load(GridSpec(region=region)), tasks, seed=seed)
        card = shipped_name("ppo-lstm", sensor, region)
        for field in fields:
            grid = FieldGrid.load(GridSpec(region=region, field=field))
            for noise in noises:
                config = NavConfig(grid=grid.spec, sensor=sensor).replace(noise=noise)
                runs = [run_tasks(StuckSearch(make_navigator("ppo-lstm", card, seed=seed, sensor=sensor, region=region),
                                              revisit_km=km), drawn, config, grid, seed=seed, progress=False).episodes
                        for km in (0.0, revisit_km)]
                out.append(Pair(name, field, noise, *(tuple(bool(e.success) for e in r) for r in runs),
                                *(tuple(float(e.spl) for e in r) for r in runs)))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="training", choices=("held-out", *SETS))
    parser.add_argument("--sensor", default="ned", choices=("ned", "strapdown"))
    parser.add_argument("--revisit-km", type=float, default=REVISIT_KM)
    parser.add_argument("--fields", default="wmmhr")
    parser.add_argument("--noises", default="none,5")
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if not args.revisit_km > 0.0:
        parser.error(f"--revisit-km must be > 0 km, got {args.revisit_km}")
    pairs = compare(args.set, args.sensor, args.fields.split(","), args.noises.split(","), args.revisit_km,
                    args.tasks, args.seed)
    print(f"| region | field | noise | the search as shipped, SR / SPL % | with revisits ({args.revisit_km:g} km) | "
          "only as shipped | only with revisits | McNemar p |\n|---|---|---|---|---|---|---|---|")
    for p in [*pairs, *pooled(pairs).values()]:
        print(pair_line(p))


if __name__ == "__main__":
    main()
