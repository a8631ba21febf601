"""A navigator with and without ``+search`` (:mod:`geomagnav.agents.search`) on the same tasks, region by region.

``python -m analysis.crust_search [--set held-out|strong|dev|paper] [--sensor ned|strapdown|heading-ref]
[--heading-error DEG] [--fields igrf14,wmmhr] [--noises none,5] [--agent ppo-lstm] [--tasks 100] [--seed 0]``:
per region, field and noise the SR / SPL of ``AGENT`` without and with its search (``AGENT+search``; a default
that searches already, away from the paper's region, flies its card alone as the first) on the same tasks
(random tasks of 100–500 km, task and env seed ``seed``, as ``geomagnav reproduce --world`` draws them), the
tasks only one of the two reached and McNemar's exact p, then the figures pooled over the regions.

The sets: ``held-out``, the world's 14 held-out regions; ``strong``, the two boxes of the Bangui anomaly
(1–11° N, 13–23° E and 5–15° N, 15–25° E); ``dev``, the Kursk anomaly (46–56° N, 32–42° E) and the Urals
(50–60° N, 50–60° E); ``paper``, the paper's region (where the shipped models trained); ``training``, the
world's training boxes, the two crustal ones included (the shipped world cards trained on them on IGRF-14 only);
``fresh``, four boxes
of 107–123 nT of crust RMS, 3° or more from every world box and from ``dev`` (``python -m analysis.crust_scan
--top 300``), which no training, choice or earlier flight touched: they were named to check the search as a
default after it was made one. The search was
designed on ``dev`` and ``paper``; ``strong`` and the first 12 held-out regions were measured on a first
version of it (without its circling and end-game tests), so for the search theirs are selection figures, and
Kursk (held out from every training since) is its design region. Yukon was first flown with the search as it is
now: no choice of it was made there.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

from geomagnav.agents.loading import searches_by_default, shipped_name
from geomagnav.envs import NavConfig
from geomagnav.experiments.stats import mcnemar_p
from geomagnav.field import Region
from geomagnav.field.world import world_regions
from geomagnav.paper.flights import fly

SETS: dict[str, tuple[tuple[str, Region], ...]] = {  # Kursk and Bangui are the world sets' own boxes
    "strong": (("Bangui", dict(world_regions("train_crust"))["Bangui"]),
               ("Bangui north", Region(5.0, 15.0, 15.0, 25.0))),
    "dev": (("Kursk", dict(world_regions("held_out"))["Kursk"]), ("Urals", Region(50.0, 60.0, 50.0, 60.0))),
    "paper": (("the paper's region", Region()),),
    "fresh": (("Yakutia", Region(55.0, 65.0, 120.0, 130.0)), ("Canadian Shield", Region(55.0, 65.0, -105.0, -95.0)),
              ("Labrador", Region(50.0, 60.0, -70.0, -60.0)), ("British Columbia", Region(50.0, 60.0, -125.0, -115.0))),
    "training": world_regions("train") + world_regions("train_crust"),
}


@dataclass(frozen=True)
class Pair:
    """One region × field × noise: the navigator's and its ``+search`` twin's arrivals and SPLs, task by task."""

    region: str
    field: str
    noise: str
    alone: tuple[bool, ...]
    searching: tuple[bool, ...]
    alone_spl: tuple[float, ...]
    searching_spl: tuple[float, ...]

    @property
    def only_alone(self) -> int:
        return sum(a and not s for a, s in zip(self.alone, self.searching, strict=True))

    @property
    def only_searching(self) -> int:
        return sum(s and not a for a, s in zip(self.alone, self.searching, strict=True))


def places(which: str) -> tuple[tuple[str, Region], ...]:
    """The named regions of the set ``which`` (module docstring)."""
    if which == "held-out":
        return world_regions("held_out")
    if which not in SETS:
        raise ValueError(f"unknown set {which!r}; choose held-out, {', '.join(SETS)}")
    return SETS[which]


def compare(which: str, sensor: str, fields: Sequence[str], noises: Sequence[str], agent: str = "ppo-lstm",
            tasks: int = 100, seed: int = 0, heading_error_deg: float = 0.0,
            only: Sequence[str] | None = None) -> list[Pair]:
    """The pairs of every region of ``which`` (or of those named in ``only``) × field × noise."""
    settings = [(f, n) for f in fields for n in noises]
    regions = [(name, region) for name, region in places(which) if only is None or name in only]
    flights = fly(regions, tasks, seed, [sensor], settings, lambda setting: setting[0],
                  lambda setting, grid, s: NavConfig(grid=grid, sensor=s,
                                                     heading_error_deg=heading_error_deg).replace(noise=setting[1]),
                  lambda s, region: [(agent, alone_model(agent, s, region), None), (f"{agent}+search", None, None)])
    runs = {(f.place, f.setting, f.agent): f.run for f in flights}
    out = []
    for (place, setting, name), run in runs.items():
        if name != agent or (place, setting, f"{agent}+search") not in runs:
            continue
        twin = runs[(place, setting, f"{agent}+search")]
        out.append(Pair(place, setting[0], setting[1], tuple(bool(e.success) for e in run.episodes),
                        tuple(bool(e.success) for e in twin.episodes), tuple(float(e.spl) for e in run.episodes),
                        tuple(float(e.spl) for e in twin.episodes)))
    return out


def alone_model(agent: str, sensor: str, region: Region) -> str | None:
    """The model that flies ``agent`` without its search: the shipped card by name where the default searches
    already (:func:`~geomagnav.agents.loading.searches_by_default`), else None (the default)."""
    return shipped_name(agent, sensor, region) if searches_by_default(agent, sensor, region) else None


def pooled(pairs: Sequence[Pair]) -> dict[tuple[str, str], Pair]:
    """(field, noise) -> one pair holding every region's tasks."""
    out = {}
    for key in dict.fromkeys((p.field, p.noise) for p in pairs):
        group = [p for p in pairs if (p.field, p.noise) == key]
        out[key] = Pair("pooled", *key, *(sum((getattr(p, k) for p in group), ()) for k in
                                           ("alone", "searching", "alone_spl", "searching_spl")))
    return out


def pair_line(p: Pair) -> str:
    """One table row of a pair: both SR / SPL, the discordant tasks and McNemar's exact p."""

    def pct(xs: tuple[float, ...]) -> str:
        return f"{100 * sum(xs) / len(xs):.1f}"

    return (f"| {p.region} | {p.field} | {p.noise} | {pct(p.alone)} / {pct(p.alone_spl)} | {pct(p.searching)} / "
            f"{pct(p.searching_spl)} | {p.only_alone} | {p.only_searching} | {mcnemar_p(p.alone, p.searching):.3f} |")


def print_pairs(columns: Sequence[str], pairs: Sequence[Pair]) -> None:
    """The table of ``pairs`` and their pooled rows; ``columns`` names the two flights' SR / SPL and the tasks only
    each reached (four headings)."""
    print(f"| region | field | noise | {' | '.join(columns)} | McNemar p |\n|---|---|---|---|---|---|---|---|")
    for p in [*pairs, *pooled(pairs).values()]:
        print(pair_line(p))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="held-out", choices=("held-out", *SETS))
    parser.add_argument("--sensor", default="ned")
    parser.add_argument("--heading-error", type=float, default=0.0, help="heading-ref's stated error, degrees")
    parser.add_argument("--fields", default="igrf14,wmmhr")
    parser.add_argument("--noises", default="none,5")
    parser.add_argument("--agent", default="ppo-lstm")
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    pairs = compare(args.set, args.sensor, args.fields.split(","), args.noises.split(","), args.agent, args.tasks,
                    args.seed, args.heading_error)
    print_pairs([f"`{args.agent}` SR / SPL %", "`+search`", "only alone", "only searching"], pairs)


if __name__ == "__main__":
    main()
