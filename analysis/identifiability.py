"""How often a task has a ghost or a deceptive downhill, and what navigators make of such tasks.

:mod:`geomagnav.envs.identifiability` defines a task's signature set and its ghosts (points no map-free
navigator can tell from its target by the field): on H and Z for a strapdown magnetometer, on X, Y and Z
(the env's own arrival test) for the NED reading; and its downhill (the signature distance followed from the
start), which on a deceptive task comes to rest away from the target. This script counts them per region and
flies navigators on the same tasks: SR on the tasks without a ghost — split into the **clear** ones (the downhill
reaches the target) and the **deceptive** ones (it rests elsewhere) — and on those with a ghost.

``python -m analysis.identifiability [--set selection|train|held-out|table2] [--sensor strapdown|ned]
[--field igrf14|wmmhr] [--external none|quiet|storm] [--agents ppo-lstm,fit,mpsc] [--noises none,100]
[--region LAT_MIN,LAT_MAX,LON_MIN,LON_MAX] [--tasks K] [--model CARD] [--upper]``: per region the share of
tasks with a ghost, and each navigator's SR on the tasks with and without one (the selection set's tasks, or
the world protocol's held-out tasks, seed 0, as ``geomagnav reproduce --world`` flies them; ``--region``: one
box of one's own with the set's tasks and seed). A task's class reads the field map; no navigator does.
"""

from __future__ import annotations

import argparse

import numpy as np

from geomagnav.agents.registry import make_navigator, navigator_spec
from geomagnav.envs import NavConfig
from geomagnav.envs.identifiability import components_of, descents, ghosts
from geomagnav.envs.sensor import SENSORS
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec, Region
from geomagnav.field.world import world_regions
from geomagnav.paper.validation import VALIDATION_SEED, VALIDATION_TASKS, validation_regions
from geomagnav.paper.world import WORLD_SEED, WORLD_TASKS


def place_sets(which: str) -> tuple[list[tuple[str, Region]], int, int]:
    """(regions, tasks per region, seed) of the selection set, of all the training regions (the selection
    set's tasks and seed), of the world protocol's held-out set or of Table 2 (its 300 tasks of seed 0)."""
    if which == "selection":
        return list(validation_regions()), VALIDATION_TASKS, VALIDATION_SEED
    if which == "train":
        return list(world_regions("train")), VALIDATION_TASKS, VALIDATION_SEED
    if which == "table2":  # the paper's Table 2 tasks, first seed
        return [("the paper's region", Region())], 300, 0
    if which == "held-out":
        return list(world_regions("held_out")), WORLD_TASKS, WORLD_SEED
    raise ValueError(f"unknown task set {which!r}; choose selection, train, held-out or table2")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="selection", choices=("selection", "train", "held-out", "table2"))
    parser.add_argument("--sensor", default="strapdown", choices=tuple(SENSORS),
                        help="the reading the navigators fly with and the signature it compares (default strapdown)")
    parser.add_argument("--field", default=GridSpec.field)
    parser.add_argument("--external", default="none", help="external variation the navigators fly under")
    parser.add_argument("--agents", default="ppo-lstm,fit,mpsc", help="comma-separated navigators ('' for none)")
    parser.add_argument("--noises", default="none,100", help="comma-separated noises")
    parser.add_argument("--upper", action="store_true",
                        help="count ghosts on the sets' upper bound (geomagnav.envs.identifiability.SignatureSets)")
    parser.add_argument("--region", metavar="LAT_MIN,LAT_MAX,LON_MIN,LON_MAX",
                        help="fly this box instead of the set's regions (the set's task count and seed)")
    parser.add_argument("--tasks", type=int, help="tasks per region (default the set's)")
    parser.add_argument("--model", help="the card (path or shipped name) the learned agents fly (default their own)")
    args = parser.parse_args(argv)
    agents = [a for a in args.agents.split(",") if a]
    regions, n_tasks, seed = place_sets(args.set)
    if args.region:  # one box of the user's instead of the set's regions, the set's tasks and seed
        lat_min, lat_max, lon_min, lon_max = (float(v) for v in args.region.split(","))
        regions = [(args.region, Region(lat_min, lat_max, lon_min, lon_max))]
    if args.tasks:
        n_tasks = args.tasks
    pooled: dict[tuple[str, str, str], list[bool]] = {}
    counts = dict.fromkeys(CLASSES, 0)
    header = " | ".join(f"{a} {n}: SR without a ghost [clear / deceptive] / with one %" for a in agents
                        for n in args.noises.split(","))
    print(f"| region | tasks with a ghost % | deceptive % | median farthest km | {header} |")
    for name, region in regions:
        grid = FieldGrid.load(GridSpec(region=region, field=args.field))
        tasks = random_tasks(grid, n_tasks, seed=seed)
        base = NavConfig(grid=grid.spec, sensor=args.sensor, external=args.external)
        g = ghosts(grid, tasks, base, upper=args.upper, components=components_of(args.sensor))
        kinds = task_classes(g.ghost, descents(grid, tasks, base, components=components_of(args.sensor)).deceptive)
        for k in CLASSES:
            counts[k] += int((kinds == k).sum())
        cells = []
        for agent in agents:
            for noise in args.noises.split(","):
                learned = navigator_spec(agent).kind == "learned"  # mpsc+hard-iron is mpsc's kind
                nav = make_navigator(agent, args.model if learned else None, seed=seed, sensor=args.sensor,
                                     region=region)
                run = run_tasks(nav, tasks, base.replace(noise=noise), grid, seed=seed, progress=False)
                ok = np.array([e.success for e in run.episodes])
                for k in CLASSES:
                    pooled.setdefault((agent, noise, k), []).extend(ok[kinds == k].tolist())
                cells.append(_cell({k: ok[kinds == k] for k in CLASSES}))
        print(f"| {name} | {100 * g.ghost.mean():.0f} | {100 * np.mean(kinds == 'deceptive'):.0f} | "
              f"{np.median(g.farthest_km):.0f} | {' | '.join(cells)} |", flush=True)
    total = sum(counts.values())
    cells = [_cell({k: np.array(pooled[(a, n, k)], dtype=bool) for k in CLASSES}, digits=1)
             for a in agents for n in args.noises.split(",")]
    print(f"| **pooled** | {100 * counts['ghost'] / total:.1f} | {100 * counts['deceptive'] / total:.1f} | | "
          f"{' | '.join(cells)} |")


CLASSES = ("clear", "deceptive", "ghost")


def task_classes(ghost: np.ndarray, deceptive: np.ndarray) -> np.ndarray:
    """Each task's class: ``ghost`` where its signature set has one, else ``deceptive`` where its downhill rests
    away from the target, else ``clear``."""
    return np.where(ghost, "ghost", np.where(deceptive, "deceptive", "clear"))


def _cell(ok: dict[str, np.ndarray], digits: int = 0) -> str:
    """SR on the tasks without a ghost, [on the clear / the deceptive ones], / on those with one."""
    without = np.concatenate([ok["clear"], ok["deceptive"]])
    return (f"{_pct(without, digits)} [{_pct(ok['clear'], digits)} / {_pct(ok['deceptive'], digits)}] / "
            f"{_pct(ok['ghost'], digits)}")


def _pct(ok: np.ndarray, digits: int = 0) -> str:
    return f"{100 * ok.mean():.{digits}f} ({ok.size})" if ok.size else "— (0)"


if __name__ == "__main__":
    main()
