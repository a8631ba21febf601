"""The same tasks in a wider operating area: how much of a region's failures is its box's edge.

``python -m analysis.operating_area [--region NAME ...] [--sensor ned|strapdown|heading-ref] [--field wmmhr]
[--margin 5] [--noise none] [--tasks 100] [--seed 0]``: the world protocol's tasks of held-out regions (all
fourteen unless named, then pooled; random tasks of 100–500 km on each box, task and env seed ``seed``, as
``geomagnav reproduce --world`` draws them; ``heading-ref`` at its stated error of 0.3°), flown by the default
``ppo-lstm`` and by its card alone (``--model``, without the search where the default searches) twice: in the
region's own box, where leaving it ends the episode as a failure, and in the box widened by ``margin`` degrees on
every side (:meth:`Region.widened`: clipped at ±70° latitude and to 20° of longitude, the limits of a region).
The tasks and their targets are the same; only the area a vehicle may cross to reach them grows. A vehicle knows
neither box: the difference is what the protocol's edge costs, not what it tells.
"""

from __future__ import annotations

import argparse

from geomagnav.agents.loading import searches_by_default, shipped_name
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec, Region
from geomagnav.field.world import world_regions
from geomagnav.paper.world import heading_error_deg


def fly(region: Region, area: Region, sensor: str, field: str, noise: str, tasks: int, seed: int
        ) -> dict[str, dict[str, float]]:
    """SR, SPL and false-success rate of the default and of its card alone on ``region``'s tasks, flown in ``area``."""
    drawn = random_tasks(FieldGrid.load(GridSpec(region=region, field=field)), tasks, seed=seed)
    grid = FieldGrid.load(GridSpec(region=area, field=field))
    config = NavConfig(grid=grid.spec, sensor=sensor, heading_error_deg=heading_error_deg(sensor)).replace(noise=noise)
    card = shipped_name("ppo-lstm", sensor, area) if searches_by_default("ppo-lstm", sensor, area) else None
    out = {}
    for label, model in (("default", None), ("card alone", card)):
        if label == "card alone" and model is None:
            continue  # the default flies its card as it is
        navigator = make_navigator("ppo-lstm", model, seed=seed, sensor=sensor, region=area)
        out[label] = run_tasks(navigator, drawn, config, grid, seed=seed, progress=False).metrics()
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    regions = dict(world_regions("held_out"))
    parser.add_argument("--region", action="append", choices=sorted(regions),
                        help="a held-out world region (repeatable; default: all fourteen, and their pooled figures)")
    parser.add_argument("--sensor", default="ned", choices=("ned", "strapdown", "heading-ref"))
    parser.add_argument("--field", default="wmmhr")
    parser.add_argument("--margin", type=float, default=5.0, help="degrees added on every side (default 5)")
    parser.add_argument("--noise", default="none")
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.margin <= 0:
        parser.error("--margin must be > 0 degrees")
    print("| region | operating area | navigator | SR % | SPL % | false % |")
    print("|---|---|---|---|---|---|")
    pooled: dict[tuple[str, str], list[dict[str, float]]] = {}
    for name in args.region or regions:
        region = regions[name]
        for kind, area in (("own box", region), (f"widened by {args.margin:g}°", region.widened(args.margin))):
            box = f"{area.lat_min:g}..{area.lat_max:g}° N, {area.lon_min:g}..{area.lon_max:g}° E"
            for label, m in fly(region, area, args.sensor, args.field, args.noise, args.tasks, args.seed).items():
                pooled.setdefault((kind, label), []).append(m)
                print(f"| {name} | {box} | {label} | {100 * m['sr']:.1f} | {100 * m['spl']:.1f} | "
                      f"{100 * m['false_success_rate']:.1f} |", flush=True)
    for (kind, label), group in pooled.items():  # every region flies the same number of tasks
        means = {k: 100 * sum(m[k] for m in group) / len(group) for k in ("sr", "spl", "false_success_rate")}
        print(f"| pooled ({len(group)}) | {kind} | {label} | {means['sr']:.1f} | {means['spl']:.1f} | "
              f"{means['false_success_rate']:.1f} |")


if __name__ == "__main__":
    main()
