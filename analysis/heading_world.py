"""The heading reference away from home: the held-out world regions under ``heading-ref`` at one stated error.

The world protocol's regions and tasks (``geomagnav reproduce --world``: ``tasks`` random tasks of 100–500 km
per held-out region, task and env seed ``seed``), flown under ``--sensor heading-ref --heading-error DEG`` at
no noise and 100 nT by the default ``ppo-lstm`` (which chooses its reading by the stated error,
:mod:`geomagnav.agents.referenced`), ``mpsc`` and ``kalman``; prints each region's SR / SPL, the pooled
figures with false successes, and per region the default against ``mpsc`` on the same tasks: McNemar's
exact p for SR and a paired bootstrap interval of the SPL difference
(:mod:`geomagnav.experiments.stats`). No choice was made on these regions.

``python -m analysis.heading_world [--error 0.3] [--tasks 50] [--seed 0] [--field igrf14|wmmhr] [--noises none,100]``:
``--field wmmhr`` flies the same tasks on the crust too.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

from geomagnav.envs import NavConfig
from geomagnav.experiments.stats import Interval, mcnemar_p, paired_bootstrap_interval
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
    successes: tuple[bool, ...] = ()
    spls: tuple[float, ...] = ()
    """Per task, in the task order every navigator of the region shares."""


def heading_world(error_deg: float, tasks: int, seed: int, agents: Sequence[str] = AGENTS,
                  regions: Sequence[str] | None = None, field: str = GridSpec.field,
                  noises: Sequence[str] = NOISES) -> list[Row]:
    """The rows of every held-out region (or of ``regions``) at the stated error ``error_deg``, on ``field``."""
    places = [(n, r) for n, r in world_regions("held_out") if regions is None or n in regions]
    flights = fly(places, tasks, seed, ["heading-ref"], list(noises), lambda noise: field,
                  lambda noise, grid, sensor: NavConfig(grid=grid, sensor=sensor,
                                                        heading_error_deg=error_deg).replace(noise=noise),
                  lambda sensor, region: [(a, None, None) for a in agents])
    rows = []
    for f in flights:
        m = f.run.metrics()
        rows.append(Row(f.place, f.setting, f.label, len(f.run.tasks), m["sr"], m["spl"], m["false_success_rate"],
                        tuple(bool(e.success) for e in f.run.episodes), tuple(float(e.spl) for e in f.run.episodes)))
    return rows


def pooled(rows: Sequence[Row]) -> dict[tuple[str, str], tuple[float, float, float]]:
    """(noise, navigator) -> SR, SPL, false-success rate over every region's tasks (weighted by task count)."""
    out = {}
    for key in dict.fromkeys((r.noise, r.agent) for r in rows):
        group = [r for r in rows if (r.noise, r.agent) == key]
        n = sum(r.n_tasks for r in group)
        out[key] = tuple(sum(getattr(r, k) * r.n_tasks for r in group) / n for k in ("sr", "spl", "false_success_rate"))
    return out


def paired(rows: Sequence[Row], a: str = "ppo-lstm", b: str = "mpsc") -> list[tuple[str, str, float, Interval]]:
    """Per region and noise: McNemar's p of ``a``'s SR against ``b``'s and the bootstrap interval of their
    SPL difference (a − b, fractions), on the tasks both flew."""
    by = {(r.region, r.noise, r.agent): r for r in rows}
    out = []
    for region, noise in dict.fromkeys((r.region, r.noise) for r in rows):
        ra, rb = by.get((region, noise, a)), by.get((region, noise, b))
        if ra is not None and rb is not None:
            out.append((region, noise, mcnemar_p(ra.successes, rb.successes),
                        paired_bootstrap_interval(ra.spls, rb.spls)))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--error", type=float, default=0.3, help="stated heading error, 1σ degrees (default 0.3)")
    parser.add_argument("--tasks", type=int, default=50, help="random tasks per held-out region (default 50)")
    parser.add_argument("--seed", type=int, default=0, help="task and env seed (default 0)")
    parser.add_argument("--field", default=GridSpec.field, choices=("igrf14", "wmmhr"),
                        help="the field flown (default igrf14; wmmhr: the core and the crust)")
    parser.add_argument("--noises", default=",".join(NOISES), help="comma-separated noises (default none,100)")
    args = parser.parse_args(argv)
    noises = [n for n in args.noises.split(",") if n]
    rows = heading_world(args.error, args.tasks, args.seed, field=args.field, noises=noises)
    print("| region | noise | navigator | SR % | SPL % |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r.region} | {r.noise} | `{r.agent}` | {100 * r.sr:.0f} | {100 * r.spl:.1f} |")
    print("\n| noise | navigator | pooled SR % | pooled SPL % | false % |\n|---|---|---|---|---|")
    for (noise, agent), (sr, spl, false) in pooled(rows).items():
        print(f"| {noise} | `{agent}` | {100 * sr:.1f} | {100 * spl:.1f} | {100 * false:.1f} |")
    comparisons = paired(rows)
    print("\n`ppo-lstm` against `mpsc`, same tasks: McNemar p of SR, SPL difference [95 % paired bootstrap], points")
    print("\n| region | noise | p (SR) | SPL difference |\n|---|---|---|---|")
    for region, noise, p, d in comparisons:
        print(f"| {region} | {noise} | {p:.3f} | {100 * d.value:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}] |")
    for noise in noises:
        mine = [c for c in comparisons if c[1] == noise]
        print(f"\n{noise}: SPL at least 10 points above mpsc in {sum(c[3].value >= 0.10 for c in mine)} of "
              f"{len(mine)} regions, significantly above (interval above 0) in {sum(c[3].low > 0 for c in mine)}")


if __name__ == "__main__":
    main()
