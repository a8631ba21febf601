"""The heading reference away from home: the held-out world regions under ``heading-ref`` at one stated error.

The world protocol's regions and tasks (``geomagnav reproduce --world``: ``tasks`` random tasks of 100–500 km
per held-out region, task and env seed ``seed``), flown under ``--sensor heading-ref --heading-error DEG`` at
no noise and 100 nT by the default ``ppo-lstm`` (which chooses its reading by the stated error,
:mod:`geomagnav.agents.referenced`), ``mpsc`` and ``kalman``; prints each region's SR / SPL and the pooled
figures with false successes. No choice was made on these regions.

``python -m geomagnav.analysis.heading_world [--error 0.3] [--tasks 50] [--seed 0]``
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

from geomagnav.envs import NavConfig
from geomagnav.field import GridSpec
from geomagnav.field.world import world_regions
from geomagnav.paper.flights import fly

AGENTS = ("ppo-lstm", "mpsc", "kalman")
NOISES = ("none", "100")


@dataclass(frozen=True)
class Row:
    """One region × noise × navigator: SR, SPL and false-success rate (fractions) over ``n_tasks``."""

    region: str
    noise: str
    agent: str
    n_tasks: int
    sr: float
    spl: float
    false_success_rate: float


def heading_world(error_deg: float, tasks: int, seed: int, agents: Sequence[str] = AGENTS,
                  regions: Sequence[str] | None = None) -> list[Row]:
    """The rows of every held-out region (or of ``regions``) at the stated error ``error_deg``."""
    places = [(n, r) for n, r in world_regions("held_out") if regions is None or n in regions]
    flights = fly(places, tasks, seed, ["heading-ref"], list(NOISES), lambda noise: GridSpec.field,
                  lambda noise, grid, sensor: NavConfig(grid=grid, sensor=sensor,
                                                        heading_error_deg=error_deg).replace(noise=noise),
                  lambda sensor, region: [(a, None, None) for a in agents])
    rows = []
    for f in flights:
        m = f.run.metrics()
        rows.append(Row(f.place, f.setting, f.label, len(f.run.tasks), m["sr"], m["spl"], m["false_success_rate"]))
    return rows


def pooled(rows: Sequence[Row]) -> dict[tuple[str, str], tuple[float, float, float]]:
    """(noise, navigator) -> SR, SPL, false-success rate over every region's tasks (weighted by task count)."""
    out = {}
    for key in dict.fromkeys((r.noise, r.agent) for r in rows):
        group = [r for r in rows if (r.noise, r.agent) == key]
        n = sum(r.n_tasks for r in group)
        out[key] = tuple(sum(getattr(r, k) * r.n_tasks for r in group) / n for k in ("sr", "spl", "false_success_rate"))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--error", type=float, default=0.3, help="stated heading error, 1σ degrees (default 0.3)")
    parser.add_argument("--tasks", type=int, default=50, help="random tasks per held-out region (default 50)")
    parser.add_argument("--seed", type=int, default=0, help="task and env seed (default 0)")
    args = parser.parse_args(argv)
    rows = heading_world(args.error, args.tasks, args.seed)
    print("| region | noise | navigator | SR % | SPL % |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r.region} | {r.noise} | `{r.agent}` | {100 * r.sr:.0f} | {100 * r.spl:.1f} |")
    print("\n| noise | navigator | pooled SR % | pooled SPL % | false % |\n|---|---|---|---|---|")
    for (noise, agent), (sr, spl, false) in pooled(rows).items():
        print(f"| {noise} | `{agent}` | {100 * sr:.1f} | {100 * spl:.1f} | {100 * false:.1f} |")


if __name__ == "__main__":
    main()
