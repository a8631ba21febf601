"""The search as it ships against a variant of it, on the same tasks, region by region.

``python -m analysis.search_check [--set training|strong|fresh|held-out|...] [--sensor ned|strapdown]
--with revisit_km=30[,walk_ratio=0.3,...] [--fields wmmhr] [--noises none,5] [--tasks 100] [--seed 0]``: per
region, field and noise the SR / SPL of the shipped card for the sensor and region flown with
:class:`~geomagnav.agents.search.StuckSearch` as it ships and with the parameters of ``--with`` (its keyword
arguments: ``revisit_km``, step 4 of :mod:`geomagnav.agents.search`; ``walk_ratio`` and ``walk_km``, step 5;
``patience``, ``improve``, ``leg_km``, ``max_escapes``), on the same tasks (the world protocol's random tasks of
100–500 km, task and env seed ``seed``), the tasks only one of the two reached and McNemar's exact p, then the
figures pooled over the regions. The sets are :mod:`analysis.crust_search`'s; ``training`` (the world's training
boxes, the crustal ones included) is where revisits and valley walks were tried first.
"""

from __future__ import annotations

import argparse
import inspect
from collections.abc import Mapping, Sequence

from analysis.crust_search import SETS, Pair, places, print_pairs
from geomagnav.agents.loading import shipped_name
from geomagnav.agents.registry import make_navigator
from geomagnav.agents.search import StuckSearch
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec

PARAMETERS = tuple(p for p in inspect.signature(StuckSearch).parameters if p != "inner")
"""The search's parameters a variant may set."""


def variant(text: str) -> dict[str, float]:
    """``key=value,...`` as StuckSearch's keyword arguments (numbers); ValueError naming what is wrong."""
    out: dict[str, float] = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if key not in PARAMETERS or not sep:
            raise ValueError(f"a variant sets the search's parameters as key=value ({', '.join(PARAMETERS)}), "
                             f"got {item!r}")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"{key} takes a number, got {value!r}") from None
    StuckSearch(make_navigator("mpsc"), **out)  # refuses what cannot search, in its own words
    return out


def compare(which: str, sensor: str, fields: Sequence[str], noises: Sequence[str], changes: Mapping[str, float],
            tasks: int = 100, seed: int = 0, only: Sequence[str] | None = None) -> list[Pair]:
    """One pair a region × field × noise of ``which`` (or of its regions named in ``only``): the search as
    shipped (``alone``) and with ``changes`` (``searching``)."""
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
                                              **kwargs), drawn, config, grid, seed=seed, progress=False).episodes
                        for kwargs in ({}, changes)]
                out.append(Pair(name, field, noise, *(tuple(bool(e.success) for e in r) for r in runs),
                                *(tuple(float(e.spl) for e in r) for r in runs)))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="training", choices=("held-out", *SETS))
    parser.add_argument("--sensor", default="ned", choices=("ned", "strapdown"))
    parser.add_argument("--with", dest="changes", required=True, help="key=value,... of the search's parameters")
    parser.add_argument("--fields", default="wmmhr")
    parser.add_argument("--noises", default="none,5")
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        changes = variant(args.changes)
    except ValueError as exc:
        parser.error(str(exc))
    pairs = compare(args.set, args.sensor, args.fields.split(","), args.noises.split(","), changes, args.tasks,
                    args.seed)
    print_pairs(["the search as shipped, SR / SPL %", f"with {args.changes}", "only as shipped", "only with it"], pairs)


if __name__ == "__main__":
    main()
